"""``outline``: the inverted hull -- back faces pushed out along smoothed normals, Perlin-noise thickness.

Method (seed report 6.1 and 6.2):

1. **Weld** vertices that share an object-space position within an object
   (:func:`rendergraph.render.lines.scene_topology`) and give every weld class one **smoothed
   normal**, the normalized sum of its vertices' normals (:func:`smooth_normals`).  Every
   copy of a split vertex then moves to the same place, so the hull stays closed at hard
   edges: a flat-shaded cube of half-size h pushed by d gives the cube of half-size
   ``h + d / sqrt(3)``, not six separated faces (its flat faces move by ``d / sqrt(3)``).
2. **Thickness** per weld class: ``thickness * (1 + noise_amount * clip(2 n, -1, 1))``,
   ``n`` the ``perlin-noise`` package's value at the class's **object-space** position
   divided by ``noise_scale`` (:func:`perlin_noise`), so the variation is glued to the
   surface and does not swim when the camera or the object moves.  In ``"pixels"`` units
   the thickness is converted per vertex to world units with the pixel footprint at the
   vertex's view depth, ``2 w / (P[1, 1] H)``.
3. **Rasterize** the pushed hull with :func:`rendergraph.render.raster.rasterize` and
   ``cull="front"`` (only back faces), giving a coverage mask and the hull's linear depth.
   Composited by a depth test against the surfaces (hull shows where its depth is less
   than the surface depth, or where there is no surface), the hull appears as a ring
   round the silhouette and as lines where a part passes in front of another.

:func:`render_outline` is the whole method; :class:`OutlinePass` adapts it, and the
``line_art`` pass reuses it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, TYPE_CHECKING

import numpy as np
from numba import njit

from ..errors import ParameterError
from ..memo import MEMO
from ..passdef import param
from .lines import object_positions, scene_topology, to_clip
from .parallel import for_blocks
from .raster import rasterize
from .raster.gather import interpolate_fast

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray
    from ..scene.model import Scene

UNITS = ("world", "pixels")

#: Lattice coordinates must stay within +-2**20 so three of them pack into one int64 key.
_KEY_BITS = 21
_KEY_HALF = 1 << (_KEY_BITS - 1)
#: The period the lattice repeats with beyond that (a cell and its +1 corner still pack).
_WRAP = float(1 << (_KEY_BITS - 2))
#: The package's corner order: itertools.product((floor, floor + 1), repeat=3).
_CORNERS = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=np.int64)


# ---------------------------------------------------------------------------- Perlin noise


@njit(cache=True, inline="always")
def _fade(t):  # pragma: no cover - compiled
    # perlin_noise.tools.fade, same operations in the same order; numba's math.pow is libm
    # pow like CPython's (numpy's np.power is not: it differs in the last bit for ~5% of
    # inputs), so the noise matches the package bit for bit.
    return 6 * math.pow(t, 5.0) - 15 * math.pow(t, 4.0) + 10 * math.pow(t, 3.0)


@njit(cache=True, nogil=True, error_model="numpy")
def _perlin_kernel(r0, r1, q, base, corners, corner_of, grad, out):  # pragma: no cover - compiled
    for i in range(r0, r1):
        # Per axis the 8 corners take only two distances (to floor and floor + 1), so the
        # package's 24 fades per point reduce to these 6, with the same values.
        fx0 = _fade(1.0 - abs(q[i, 0] - base[i, 0]))
        fx1 = _fade(1.0 - abs(q[i, 0] - (base[i, 0] + 1)))
        fy0 = _fade(1.0 - abs(q[i, 1] - base[i, 1]))
        fy1 = _fade(1.0 - abs(q[i, 1] - (base[i, 1] + 1)))
        fz0 = _fade(1.0 - abs(q[i, 2] - base[i, 2]))
        fz1 = _fade(1.0 - abs(q[i, 2] - (base[i, 2] + 1)))
        total = 0.0
        for o in range(8):
            c0, c1, c2 = corners[o, 0], corners[o, 1], corners[o, 2]
            d0 = q[i, 0] - (base[i, 0] + c0)
            d1 = q[i, 1] - (base[i, 1] + c1)
            d2 = q[i, 2] - (base[i, 2] + c2)
            g = corner_of[i, o]
            # reduce(mul, weights) and sum([g_k d_k]) in the package's order.
            weight = (fx1 if c0 else fx0) * (fy1 if c1 else fy0) * (fz1 if c2 else fz0)
            dot = 0.0 + grad[g, 0] * d0 + grad[g, 1] * d1 + grad[g, 2] * d2
            total += weight * dot
        out[i] = total


def _pack(c: NDArray[np.int64]) -> NDArray[np.int64]:
    return (((c[..., 0] + _KEY_HALF) << (2 * _KEY_BITS)) | ((c[..., 1] + _KEY_HALF) << _KEY_BITS)
            | (c[..., 2] + _KEY_HALF))


def _sorted_unique(keys: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Sorted unique keys and the inverse map (np.unique is much slower in numpy 2.4)."""
    order = np.argsort(keys, kind="stable")
    s = keys[order]
    first = np.concatenate([[True], s[1:] != s[:-1]])
    inverse = np.empty(len(keys), dtype=np.int64)
    inverse[order] = np.cumsum(first) - 1
    return s[first], inverse


def perlin_noise(points: ArrayLike, *, seed: int, octaves: float = 1.0) -> NDArray[np.float64]:
    """``PerlinNoise(octaves, seed)(p)`` of the ``perlin-noise`` package for many points at once.

    Args:
        points: ``(N, 3) float64`` noise-space coordinates.
        seed: the package's seed, ``>= 1`` (it treats 0 as "pick one at random").
        octaves: the package's frequency multiplier.

    Returns:
        ``(N,) float64``, equal bit for bit to calling the package point by point (tested)
        wherever the lattice coordinates ``floor(points * octaves)`` lie within ``+-(2**20 - 1)``;
        beyond, the lattice repeats every ``2**19`` cells (any finite point gives finite noise).
        Values lie in about ``[-0.75, 0.75]`` (standard deviation about 0.19).

    The package evaluates a point in pure Python (about 0.2 ms), far too slow for 10**5
    vertices.  The noise is a weighted sum over the 8 lattice corners round the point, of
    a gradient per corner that the package draws from Python's ``random`` seeded by the
    corner; only the gradients need the package, once per distinct corner (about 20 us
    each, using the package's own ``RandVec``); the sums run in a numba kernel.
    """
    try:
        from perlin_noise.rand_vec import RandVec
        from perlin_noise.tools import hasher
    except ImportError:  # pragma: no cover - it is a dependency, but say how to fix it
        raise ImportError("the outline's thickness noise needs the perlin-noise package: "
                          "pip install perlin-noise") from None

    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 1:
        raise ParameterError(f"perlin noise seed must be an integer >= 1, got {seed!r}", param="seed")
    q = np.asarray(points, dtype=np.float64).reshape(-1, 3) * float(octaves)
    out = np.zeros(len(q))
    if len(q) == 0:
        return out
    base = np.floor(q)
    if not np.isfinite(base).all():
        raise ParameterError("noise coordinates must be finite", param="noise_scale",
                             hint="use a larger noise_scale")
    far = np.abs(base) >= _KEY_HALF - 1
    if far.any():
        # Three lattice coordinates pack into one int64 key, 21 bits each.  Far out (a small
        # noise_scale, or a large object) the lattice repeats every _WRAP cells, as Perlin
        # lattices commonly do; the fractional part, and so the noise's smoothness, is kept.
        wrapped = np.mod(base, _WRAP)
        q = np.where(far, wrapped + (q - base), q)
        base = np.where(far, wrapped, base)
    base = base.astype(np.int64)
    cells, cell_of = _sorted_unique(_pack(base))
    # Corners of the distinct cells, and the distinct corners among them.
    low = (1 << _KEY_BITS) - 1
    cell_xyz = np.stack([(cells >> (2 * _KEY_BITS)) - _KEY_HALF, ((cells >> _KEY_BITS) & low) - _KEY_HALF,
                         (cells & low) - _KEY_HALF], axis=1)
    corner_xyz = cell_xyz[:, None, :] + _CORNERS[None]  # (C, 8, 3)
    corner_keys, corner_of = _sorted_unique(_pack(corner_xyz).ravel())
    first = np.zeros(len(corner_keys), dtype=np.int64)
    first[corner_of] = np.arange(corner_of.size)
    coords = corner_xyz.reshape(-1, 3)[first].tolist()
    s = int(seed)
    grad = np.array([RandVec(tuple(c), s * hasher(tuple(c))).vec for c in coords], dtype=np.float64).reshape(-1, 3)
    corner_of = np.ascontiguousarray(corner_of.reshape(-1, 8)[cell_of])  # (N, 8) gradient row per point, corner
    for_blocks(_perlin_kernel, q.shape[0], np.ascontiguousarray(q), base, _CORNERS, corner_of, grad, out, block=4096)
    return out


# ---------------------------------------------------------------------------- the hull


def smooth_normals(normals: ArrayLike, faces: ArrayLike, positions: ArrayLike, inverse: ArrayLike,
                   n_classes: int) -> NDArray[np.float64]:
    """One normal per weld class: the normalized sum of its vertices' normals.

    Args:
        normals: ``(V, 3)`` unit vertex normals (any space, the same as ``positions``).
        faces: ``(F, 3)`` vertex indices.
        positions: ``(V, 3)`` vertex positions.
        inverse: ``(V,)`` weld class of each vertex, in ``[0, n_classes)``.
        n_classes: number of weld classes.

    Returns:
        ``(n_classes, 3) float64``, unit length, or zero for a class whose normals cancel
        and whose faces' area-weighted normals cancel too (then the vertex is not pushed).
        Where the vertex normals cancel (e.g. a pole whose copies carry opposite normals),
        the area-weighted normals of the class's faces are used instead.
    """
    inv = np.asarray(inverse, dtype=np.int64)
    nrm = np.asarray(normals, dtype=np.float64)
    acc = np.stack([np.bincount(inv, weights=nrm[:, k], minlength=n_classes) for k in range(3)], axis=1)
    length = np.linalg.norm(acc, axis=1)
    weak = length < 1e-6 * np.maximum(np.bincount(inv, minlength=n_classes), 1)
    if weak.any():
        f = inv[np.asarray(faces, dtype=np.int64)]
        p = np.asarray(positions, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]
        fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])  # length = 2 * area
        face_acc = np.stack([np.bincount(f.ravel(), weights=np.repeat(fn[:, k], 3), minlength=n_classes)
                             for k in range(3)], axis=1)
        acc[weak] = face_acc[weak]
        length = np.linalg.norm(acc, axis=1)
    return np.divide(acc, length[:, None], out=np.zeros_like(acc), where=length[:, None] > 0.0)


def thickness_factor(scene: Scene, *, noise_amount: float, noise_scale: float, seed: int) -> NDArray[np.float64]:
    """``(U,) float64`` thickness multiplier per weld class of ``scene.geometry()``.

    ``1 + noise_amount * clip(2 n, -1, 1)`` with ``n = perlin_noise(p_object / noise_scale)``
    at the class's object-space position, so it lies in ``[1 - noise_amount, 1 + noise_amount]``
    and depends only on the mesh, never on the camera.  The noise is kept in the process memo
    (kind ``"outline_noise"``) per (geometry, scale, seed).
    """
    geo = scene.geometry()
    topo = scene_topology(scene)
    n_classes = len(topo["representative"])
    if noise_amount == 0.0:
        return np.ones(n_classes)

    def build() -> NDArray[np.float64]:
        noise = perlin_noise(object_positions(scene)[topo["representative"]] / float(noise_scale), seed=int(seed))
        noise.flags.writeable = False
        return noise

    noise = MEMO.get_or_build("outline_noise", (geo.content_key(), float(noise_scale), int(seed)), build)
    return 1.0 + float(noise_amount) * np.clip(2.0 * noise, -1.0, 1.0)


def _hull_base(scene: Scene) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """World positions, smoothed normals and welded faces of the weld classes (in the process
    memo, kind ``"hull"``, per geometry)."""
    geo = scene.geometry()

    def build() -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
        topo = scene_topology(scene)
        inv, rep = topo["inverse"], topo["representative"]
        base = (geo.positions[rep], smooth_normals(geo.normals, geo.faces, geo.positions, inv, len(rep)),
                inv[np.asarray(geo.faces, dtype=np.int64)])
        for a in base:
            a.flags.writeable = False
        return base

    return MEMO.get_or_build("hull", geo.content_key(), build)


def inverted_hull(scene: Scene, *, thickness: float, units: str = "pixels", noise_amount: float = 0.0,
                  noise_scale: float = 1.0, seed: int = 1) -> tuple[NDArray[np.float64], NDArray[np.int64],
                                                                     NDArray[np.float64]]:
    """The scene's meshes pushed out along smoothed normals.

    Args:
        scene: the scene (its camera matters only for ``units="pixels"``).
        thickness: push distance, in world units or pixels (``units``), ``>= 0``.
        units: ``"world"`` or ``"pixels"``; pixels convert per vertex with the pixel
            footprint ``2 w / (P[1, 1] H)`` at the vertex's clip ``w`` (its view depth),
            which makes a silhouette ring about ``thickness`` pixels wide (more exactly
            ``thickness / cos(a)`` for a sphere seen under half-angle ``a``).
        noise_amount: relative thickness variation in ``[0, 1]`` (:func:`thickness_factor`).
        noise_scale: noise feature size in object-space units, ``> 0``.
        seed: Perlin seed, ``>= 1``.

    Returns:
        ``positions``: ``(U, 3) float64`` world-space hull vertices, one per weld class;
        ``faces``: ``(F, 3) int64`` the scene's faces in weld-class indices (same winding);
        ``offset``: ``(U,) float64`` the world-space push distance of each class.
    """
    if units not in UNITS:
        raise ParameterError(f"units must be one of {', '.join(UNITS)}, got {units!r}", param="units")
    if not thickness >= 0.0:
        raise ParameterError(f"thickness must be >= 0, got {thickness!r}", param="thickness")
    base, normal, faces = _hull_base(scene)
    offset = thickness * thickness_factor(scene, noise_amount=noise_amount, noise_scale=noise_scale, seed=seed)
    if units == "pixels":
        cam = scene.camera
        proj = cam.projection_matrix()
        w = to_clip(base, cam.view_matrix(), proj)[0][:, 3]
        # Vertices behind the eye (w <= 0) are clipped away anyway; the floor keeps them finite.
        offset = offset * (2.0 * np.maximum(w, 0.0) / (proj[1, 1] * cam.height))
    return base + offset[:, None] * normal, faces, offset


def render_outline(scene: Scene, *, thickness: float, units: str = "pixels", noise_amount: float = 0.0,
                   noise_scale: float = 1.0, seed: int = 1,
                   surface_depth: np.ndarray | None = None) -> dict[str, NDArray[Any]]:
    """Rasterize the inverted hull from the scene's camera.

    Args:
        scene, thickness, units, noise_amount, noise_scale, seed: see :func:`inverted_hull`.
        surface_depth: optional ``(H, W, 1)`` linear view depth of the surfaces (G-buffer
            ``depth``, ``+inf`` where empty).

    Returns:
        ``mask``: ``(H, W) bool`` hull coverage, and where ``surface_depth`` is given only
        where the hull is nearer than the surface (``hull depth < surface depth``: the
        visible lines); ``depth``: ``(H, W, 1) float32`` the hull's linear view depth
        (back faces only), ``+inf`` where the hull is empty, for compositing downstream.
    """
    cam = scene.camera
    h, w = cam.height, cam.width
    if surface_depth is not None and surface_depth.shape[:2] != (h, w):
        raise ParameterError(f"surface depth is {surface_depth.shape[1]}x{surface_depth.shape[0]} but the camera "
                             f"renders {w}x{h}", param="surface_depth",
                             hint="feed the depth of a G-buffer of the same scene")
    if scene.geometry().n_faces == 0:
        return {"mask": np.zeros((h, w), dtype=bool), "depth": np.full((h, w, 1), np.inf, dtype=np.float32)}
    pos, faces, _ = inverted_hull(scene, thickness=thickness, units=units, noise_amount=noise_amount,
                                  noise_scale=noise_scale, seed=seed)
    clip, view_depth = to_clip(pos, cam.view_matrix(), cam.projection_matrix())
    frags = rasterize(clip, faces, w, h, cull="front")
    covered = frags.face_id >= 0
    z = interpolate_fast(view_depth[:, None], faces, frags.face_id, frags.bary, fill=0.0)
    # Covered pixels are in front of the near plane; the floor guards the last float32 ulp.
    depth = np.where(covered[..., None], np.maximum(z, np.finfo(np.float32).tiny), np.float32(np.inf))
    mask = covered if surface_depth is None else covered & (depth[..., 0] < surface_depth[..., 0])
    return {"mask": mask, "depth": depth.astype(np.float32)}


@dataclass(frozen=True)
class HullParams:
    """Parameters of the inverted hull, shared by ``outline`` and ``line_art``."""

    thickness: float = param(2.0, range=(0.0, 1e6), doc="outline thickness, in `units` (world units or pixels)")
    units: str = param("pixels", choices=UNITS, doc="unit of thickness: world-space units or pixels on screen")
    noise_amount: float = param(0.5, range=(0.0, 1.0),
                                doc="relative thickness variation by Perlin noise (0 = uniform)")
    noise_scale: float = param(1.0, range=(1e-6, 1e6), doc="noise feature size, object-space units")
    seed: int = param(1, range=(1, 2**31 - 1), doc="Perlin noise seed")


def hull_kwargs(p: HullParams) -> dict[str, Any]:
    """The :func:`render_outline` keyword arguments of a params instance."""
    return {"thickness": p.thickness, "units": p.units, "noise_amount": p.noise_amount,
            "noise_scale": p.noise_scale, "seed": p.seed}
