"""The Utah teapot, tessellated from Newell's Bezier patches (the ``teapot`` primitive).

Each of the 32 bicubic patches (:mod:`rendergraph.scene._teapot_data`) is evaluated on an
``(n + 1) x (n + 1)`` grid of its parameters ``(u, v)``.  Normals are analytic, the
normalized cross product of the two partial derivatives.  Patches 20-23 (the lid knob) and
28-31 (the bottom) collapse their ``u = 0`` edge to one point, where ``dS/dv`` vanishes; there
``dS/dv ~ u * d2S/dudv``, so the limit normal is along ``dS/du x d2S/dudv`` -- the axis of the
teapot, exactly, since both vectors are horizontal.  Triangles that collapse at those poles
are not emitted.  uv is each patch's own ``(v, u)`` in ``[0, 1]^2``.

The data is Z-up; the mesh is turned Y-up (``(x, y, z) -> (x, z, -y)``), spout towards +X,
handle towards -X, standing on ``y = 0``: bounds x ``[-3, 3.434]``, y ``[0, 3.15]``,
z ``[-2, 2]``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from rendergraph.errors import SceneError
from rendergraph.memo import MEMO
from rendergraph.scene._teapot_data import PATCHES, VERTICES
from rendergraph.scene.mesharrays import MeshArrays

__all__ = ["teapot_mesh", "DEFAULT_RESOLUTION"]

#: Patch subdivisions per side by default: 16256 triangles, 9248 vertices.
DEFAULT_RESOLUTION = 16

# Z-up to Y-up: a proper rotation of -90 degrees about X.
_Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _bernstein(t: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Cubic Bernstein basis and its derivative at ``t`` ``(n,)``; each ``(n, 4)``."""
    s = 1.0 - t
    basis = np.stack([s**3, 3 * t * s * s, 3 * t * t * s, t**3], -1)
    deriv = np.stack([-3 * s * s, 3 * s * s - 6 * t * s, 6 * t * s - 3 * t * t, 3 * t * t], -1)
    return basis, deriv


def _unit(v: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(length > 0, length, 1.0), length[..., 0]


def _tessellate(n: int) -> MeshArrays:
    control = (np.asarray(VERTICES) @ _Z_UP_TO_Y_UP.T)[np.asarray(PATCHES)].reshape(-1, 4, 4, 3)
    t = np.linspace(0.0, 1.0, n + 1)
    b, db = _bernstein(t)
    # (patch, u, v, xyz); P[i, j] has i along u and j along v.
    s = np.einsum("ui,vj,pijc->puvc", b, b, control)
    s_u = np.einsum("ui,vj,pijc->puvc", db, b, control)
    s_v = np.einsum("ui,vj,pijc->puvc", b, db, control)
    # dS/dv x dS/du points out of the teapot for every patch of this data set.
    normal, length = _unit(np.cross(s_v, s_u))
    scale = float(np.abs(control).max())
    pole = length < 1e-9 * scale * scale
    if pole.any():
        s_uv = np.einsum("ui,vj,pijc->puvc", db, db, control)
        # At u -> 0 (the only collapsed edges in the data), dS/dv ~ u * d2S/dudv with u > 0.
        limit, limit_len = _unit(np.cross(s_uv, s_u))
        if (limit_len[pole] < 1e-9 * scale * scale).any():
            raise AssertionError("teapot: a normal is undefined even in the limit")  # data error, not user error
        normal[pole] = limit[pole]

    n_patches = control.shape[0]
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, bb, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    # Counter-clockwise about dS/dv x dS/du: (u, v) -> (u, v+1) -> (u+1, v+1).
    cell = np.concatenate([np.stack([a, d, c], -1).reshape(-1, 3), np.stack([a, c, bb], -1).reshape(-1, 3)])
    faces = (cell[None] + (np.arange(n_patches) * (n + 1) ** 2)[:, None, None]).reshape(-1, 3)
    pos = s.reshape(-1, 3)
    p0 = pos[faces[:, 0]]
    twice_area = np.linalg.norm(np.cross(pos[faces[:, 1]] - p0, pos[faces[:, 2]] - p0), axis=1)
    faces = faces[twice_area > 1e-12 * scale * scale]

    uu, vv = np.meshgrid(t, t, indexing="ij")
    uv = np.tile(np.stack([vv, uu], -1).reshape(-1, 2), (n_patches, 1))
    arrays = [pos, faces.astype(np.int32), normal.reshape(-1, 3), uv]
    for arr in arrays:
        arr.flags.writeable = False
    return MeshArrays(*arrays)


def teapot_mesh(resolution: int = DEFAULT_RESOLUTION) -> MeshArrays:
    """The Y-up Utah teapot as triangles.

    Args:
        resolution: subdivisions per patch side, 1..256; the mesh has
            ``32 * (resolution + 1)**2`` vertices and, for ``resolution >= 2``,
            ``64 * resolution**2 - 8 * resolution`` triangles (the eight patches with a
            collapsed edge lose one triangle per cell along it): 16256 at the default 16.

    Returns:
        :class:`MeshArrays` in object space with unit analytic normals and per-patch uv.
        The arrays are read-only and shared between calls: each resolution is tessellated once
        and kept in the process memo (kind ``"teapot"``; the patch data is a constant, so the
        resolution identifies the mesh).
    """
    if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)) or not 1 <= resolution <= 256:
        raise SceneError(f"teapot resolution must be an integer in [1, 256], got {resolution!r}",
                         hint=f"the default is {DEFAULT_RESOLUTION}")
    n = int(resolution)
    return MEMO.get_or_build("teapot", n, lambda: _tessellate(n))
