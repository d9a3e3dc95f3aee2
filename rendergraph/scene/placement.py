"""Model-to-world matrices from translate / rotate / scale, the way scene files write them.

All matrices are ``(4, 4) float64`` acting on column vectors (``p_world = M @ p_object``),
as in :mod:`rendergraph.render.transforms`.

Order, fixed and documented once (``docs/scenes.md``):

* ``M = T @ R @ S``: an object is **scaled first, then rotated, then translated**.
* ``rotate = [rx, ry, rz]`` are degrees about the **fixed world axes X, then Y, then Z**:
  ``R = Rz(rz) @ Ry(ry) @ Rx(rx)``.  Each rotation is right-handed (counter-clockwise looking
  down the axis towards the origin), so ``Ry(90)`` turns +X into -Z.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["translation", "rotation_x", "rotation_y", "rotation_z", "rotation_xyz", "scaling", "compose"]


def translation(offset: ArrayLike) -> NDArray[np.float64]:
    """``(4, 4)`` translation by ``offset`` ``(3,)``."""
    m = np.eye(4)
    m[:3, 3] = np.asarray(offset, dtype=np.float64)
    return m


def _axis_rotation(deg: float, a: int, b: int) -> NDArray[np.float64]:
    # Exact for multiples of 90 degrees, so composed test matrices compare with ==.
    r = math.radians(deg)
    c, s = (round(math.cos(r)), round(math.sin(r))) if deg % 90 == 0 else (math.cos(r), math.sin(r))
    m = np.eye(4)
    m[a, a], m[a, b], m[b, a], m[b, b] = c, -s, s, c
    return m


def rotation_x(deg: float) -> NDArray[np.float64]:
    """Right-handed rotation by ``deg`` degrees about +X (+Y turns towards +Z)."""
    return _axis_rotation(deg, 1, 2)


def rotation_y(deg: float) -> NDArray[np.float64]:
    """Right-handed rotation by ``deg`` degrees about +Y (+Z turns towards +X)."""
    return _axis_rotation(deg, 2, 0)


def rotation_z(deg: float) -> NDArray[np.float64]:
    """Right-handed rotation by ``deg`` degrees about +Z (+X turns towards +Y)."""
    return _axis_rotation(deg, 0, 1)


def rotation_xyz(degrees: ArrayLike) -> NDArray[np.float64]:
    """``Rz @ Ry @ Rx``: rotate about world X, then world Y, then world Z (degrees, ``(3,)``)."""
    rx, ry, rz = (float(d) for d in np.asarray(degrees, dtype=np.float64))
    return rotation_z(rz) @ rotation_y(ry) @ rotation_x(rx)


def scaling(factors: ArrayLike) -> NDArray[np.float64]:
    """``(4, 4)`` scale by a scalar or ``(3,)`` per-axis factors."""
    f = np.broadcast_to(np.asarray(factors, dtype=np.float64), (3,))
    return np.diag([f[0], f[1], f[2], 1.0])


def compose(translate: ArrayLike = (0.0, 0.0, 0.0), rotate: ArrayLike = (0.0, 0.0, 0.0),
            scale: ArrayLike = 1.0) -> NDArray[np.float64]:
    """``T @ R @ S``: scale, then rotate (XYZ Euler degrees), then translate."""
    return translation(translate) @ rotation_xyz(rotate) @ scaling(scale)
