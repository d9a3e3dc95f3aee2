"""Analytic meshes: plane, box, sphere, cylinder, cone, disk; and the registry the loader uses.

Each function returns :class:`MeshArrays` in object space, Y up, centred on the origin (the
plane and disk lie in ``y = 0`` facing +Y), with exact unit normals, uv in ``[0, 1]`` and
counter-clockwise faces seen from outside.  Curved surfaces are smooth-shaded; the box and
the caps are flat.  Pole and apex vertices are duplicated per segment (so uv has no
singular seam) and triangles that collapse there are not emitted.

:data:`PRIMITIVES` also lists the Bezier teapot (:mod:`rendergraph.scene.teapot`), which
stands on ``y = 0`` instead of being centred.
"""

from __future__ import annotations

import math
from collections.abc import Callable
import numpy as np
from numpy.typing import ArrayLike, NDArray

from rendergraph.errors import SceneError
from rendergraph.scene.mesharrays import MeshArrays
from rendergraph.scene.teapot import teapot_mesh

__all__ = ["MeshArrays", "PRIMITIVES", "plane", "box", "sphere", "cylinder", "cone", "disk", "make_primitive"]


def _grid_faces(rows: int, cols: int, offset: int = 0) -> NDArray[np.int64]:
    """Two triangles per cell of a ``(rows+1) x (cols+1)`` vertex grid, row-major."""
    idx = np.arange((rows + 1) * (cols + 1)).reshape(rows + 1, cols + 1) + offset
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    return np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])


def _finish(pos: NDArray[np.float64], faces: NDArray[np.int64], normals: NDArray[np.float64],
            uv: NDArray[np.float64]) -> MeshArrays:
    """Drop collapsed triangles and orient the rest to agree with the analytic normals."""
    p0 = pos[faces[:, 0]]
    cross = np.cross(pos[faces[:, 1]] - p0, pos[faces[:, 2]] - p0)
    scale = float(np.max(np.abs(pos))) or 1.0
    keep = np.linalg.norm(cross, axis=1) > 1e-12 * scale * scale
    faces, cross = faces[keep], cross[keep]
    corner_normals = normals[faces].sum(axis=1)
    flip = np.einsum("ij,ij->i", cross, corner_normals) < 0
    faces[flip] = faces[flip][:, [0, 2, 1]]
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    return MeshArrays(pos.astype(np.float64), faces.astype(np.int32), normals, uv.astype(np.float64))


def _merge(parts: list[MeshArrays]) -> MeshArrays:
    offsets = np.cumsum([0] + [len(p.positions) for p in parts[:-1]])
    return MeshArrays(np.concatenate([p.positions for p in parts]),
                      np.concatenate([p.faces + o for p, o in zip(parts, offsets)]).astype(np.int32),
                      np.concatenate([p.normals for p in parts]),
                      np.concatenate([p.uv for p in parts]))  # type: ignore[misc]


def _size(value: ArrayLike, n: int, what: str) -> NDArray[np.float64]:
    try:
        s = np.broadcast_to(np.asarray(value, dtype=np.float64), (n,)).copy()
    except (TypeError, ValueError):
        shape = "a number" if n == 1 else f"a number or {n} numbers"
        raise SceneError(f"{what} must be {shape}, got {value!r}") from None
    if not (np.isfinite(s).all() and (s > 0).all()):
        got = s.tolist() if np.ndim(value) else float(s[0])
        raise SceneError(f"{what} must be positive, got {got:g}" if isinstance(got, float) else
                         f"{what} must be positive, got {got}")
    return s


#: Most triangles one primitive may have: the finest teapot's (resolution 256) 4.2 million.  A
#: plane or sphere whose counts each pass (up to 4096) could otherwise ask for 33 million,
#: gigabytes of arrays and minutes of tessellation.
MAX_TRIANGLES = 1 << 22


def _budget(triangles: int, what: str) -> None:
    if triangles > MAX_TRIANGLES:
        raise SceneError(f"{what} would have {triangles:,} triangles, more than the {MAX_TRIANGLES:,} a primitive may "
                         "have", hint="use fewer subdivisions (or a mesh file)")


def _count(value: int, least: int, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not least <= value <= 4096:
        raise SceneError(f"{what} must be an integer in [{least}, 4096], got {value!r}")
    return int(value)


def plane(size: ArrayLike = 10.0, subdivisions: int = 1) -> MeshArrays:
    """A ``size[0] x size[1]`` rectangle in ``y = 0`` facing +Y (x across, z deep).

    uv: u grows with +x, v with -z (a texture reads upright looking down from +Y, -Z up).
    """
    w, d = _size(size, 2, "plane size")
    n = _count(subdivisions, 1, "plane subdivisions")
    _budget(2 * n * n, f"a plane of {n} subdivisions")
    t = np.linspace(0.0, 1.0, n + 1)
    v_grid, u_grid = np.meshgrid(t, t, indexing="ij")  # rows along v, columns along u
    pos = np.stack([(u_grid - 0.5) * w, np.zeros_like(u_grid), (0.5 - v_grid) * d], -1).reshape(-1, 3)
    normals = np.tile([0.0, 1.0, 0.0], (len(pos), 1))
    uv = np.stack([u_grid, v_grid], -1).reshape(-1, 2)
    return _finish(pos, _grid_faces(n, n), normals, uv)


def box(size: ArrayLike = 1.0) -> MeshArrays:
    """An axis-aligned box ``size`` ``(3,)`` (or a cube), flat-shaded, uv ``[0, 1]`` per face."""
    half = _size(size, 3, "box size") / 2.0
    parts = []
    for axis in range(3):
        for sign in (1.0, -1.0):
            a, b = [k for k in range(3) if k != axis]
            s = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float64)
            pos = np.zeros((4, 3))
            pos[:, axis] = sign * half[axis]
            pos[:, a] = (s[:, 0] * 2 - 1) * half[a]
            pos[:, b] = (s[:, 1] * 2 - 1) * half[b]
            normal = np.zeros(3)
            normal[axis] = sign
            parts.append(_finish(pos, np.array([[0, 1, 2], [0, 2, 3]]), np.tile(normal, (4, 1)), s))
    return _merge(parts)


def _revolve(profile: Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], ...]], rings: int,
             segments: int) -> MeshArrays:
    """Surface of revolution about +Y from ``profile(t) -> (radius, y, normal_r, normal_y)``.

    ``t`` runs over ``[0, 1]`` in ``rings`` steps (v = t) and the angle over a full turn in
    ``segments`` steps (u); the seam column is duplicated so uv is continuous.
    """
    t = np.linspace(0.0, 1.0, rings + 1)
    phi = np.linspace(0.0, 2.0 * math.pi, segments + 1)
    r, y, nr, ny = profile(t)
    cos, sin = np.cos(phi)[None, :], np.sin(phi)[None, :]
    pos = np.stack([r[:, None] * cos, np.broadcast_to(y[:, None], (rings + 1, segments + 1)), -r[:, None] * sin], -1)
    nrm = np.stack([nr[:, None] * cos, np.broadcast_to(ny[:, None], (rings + 1, segments + 1)), -nr[:, None] * sin],
                   -1)
    u, v = np.meshgrid(phi / (2.0 * math.pi), t)
    return _finish(pos.reshape(-1, 3), _grid_faces(rings, segments), nrm.reshape(-1, 3),
                   np.stack([u, v], -1).reshape(-1, 2))


def sphere(radius: float = 1.0, segments: int = 32, rings: int = 16) -> MeshArrays:
    """A UV sphere: ``segments`` around the Y axis, ``rings`` from the south to the north pole."""
    (rad,) = _size(radius, 1, "sphere radius")
    n_seg, n_ring = _count(segments, 3, "sphere segments"), _count(rings, 2, "sphere rings")
    _budget(2 * n_seg * n_ring, f"a sphere of {n_seg} segments and {n_ring} rings")

    def profile(t: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        theta = (t - 0.5) * math.pi  # latitude
        c, s = np.cos(theta), np.sin(theta)
        c[[0, -1]] = 0.0  # exact poles
        return rad * c, rad * s, c, s

    return _revolve(profile, n_ring, n_seg)


def disk(radius: float = 0.5, segments: int = 32, *, y: float = 0.0, facing: float = 1.0) -> MeshArrays:
    """A disc of ``radius`` in the plane ``y`` facing ``+Y`` (``facing=-1``: facing -Y).

    uv maps the disc into the unit square (centre at ``(0.5, 0.5)``).
    """
    (rad,) = _size(radius, 1, "disk radius")
    n_seg = _count(segments, 3, "disk segments")
    phi = np.linspace(0.0, 2.0 * math.pi, n_seg, endpoint=False)
    rim = np.stack([rad * np.cos(phi), np.full(n_seg, y), -rad * np.sin(phi)], -1)
    pos = np.concatenate([[[0.0, y, 0.0]], rim])
    uv = np.concatenate([[[0.5, 0.5]], np.stack([0.5 + 0.5 * np.cos(phi), 0.5 + 0.5 * np.sin(phi)], -1)])
    ring = np.arange(1, n_seg + 1)
    faces = np.stack([np.zeros(n_seg, dtype=np.int64), ring, np.roll(ring, -1)], -1)
    normals = np.tile([0.0, float(np.sign(facing)), 0.0], (len(pos), 1))
    return _finish(pos, faces, normals, uv)


def cylinder(radius: float = 0.5, height: float = 1.0, segments: int = 32, caps: bool = True) -> MeshArrays:
    """An upright cylinder from ``y = -height/2`` to ``+height/2``; flat caps unless ``caps=False``."""
    (rad,) = _size(radius, 1, "cylinder radius")
    (h,) = _size(height, 1, "cylinder height")
    n_seg = _count(segments, 3, "cylinder segments")

    def profile(t: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        return np.full_like(t, rad), (t - 0.5) * h, np.ones_like(t), np.zeros_like(t)

    parts = [_revolve(profile, 1, n_seg)]
    if caps:
        parts += [disk(rad, n_seg, y=h / 2, facing=1.0), disk(rad, n_seg, y=-h / 2, facing=-1.0)]
    return _merge(parts)


def cone(radius: float = 0.5, height: float = 1.0, segments: int = 32, cap: bool = True) -> MeshArrays:
    """An upright cone, base ``y = -height/2`` of ``radius``, apex at ``y = +height/2``."""
    (rad,) = _size(radius, 1, "cone radius")
    (h,) = _size(height, 1, "cone height")
    n_seg = _count(segments, 3, "cone segments")
    slant = math.hypot(rad, h)

    def profile(t: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        # The side's normal is the same along a generator line, apex included.
        return rad * (1.0 - t), (t - 0.5) * h, np.full_like(t, h / slant), np.full_like(t, rad / slant)

    parts = [_revolve(profile, 1, n_seg)]
    if cap:
        parts.append(disk(rad, n_seg, y=-h / 2, facing=-1.0))
    return _merge(parts)


#: name -> (builder, parameter names it accepts); the scene loader checks keys against these.
#: ``"teapot"`` is the Bezier teapot (``resolution`` = patch subdivisions).
PRIMITIVES: dict[str, tuple[Callable[..., MeshArrays], tuple[str, ...]]] = {
    "plane": (plane, ("size", "subdivisions")),
    "box": (box, ("size",)),
    "sphere": (sphere, ("radius", "segments", "rings")),
    "cylinder": (cylinder, ("radius", "height", "segments", "caps")),
    "cone": (cone, ("radius", "height", "segments", "cap")),
    "disk": (disk, ("radius", "segments")),
    "teapot": (teapot_mesh, ("resolution",)),
}


def make_primitive(kind: str, **params: object) -> MeshArrays:
    """Build primitive ``kind`` (a key of :data:`PRIMITIVES`) with ``params``."""
    builder, _ = PRIMITIVES[kind]
    return builder(**params)
