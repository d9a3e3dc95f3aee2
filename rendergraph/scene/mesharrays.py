"""Raw mesh arrays: what the mesh builders (primitives, the teapot) return before a mesh is placed."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["MeshArrays"]


class MeshArrays(NamedTuple):
    """Raw mesh arrays.

    Attributes:
        positions: ``(V, 3) float64`` object space.
        faces: ``(F, 3) int32`` counter-clockwise seen from outside.
        normals: ``(V, 3) float64`` unit.
        uv: ``(V, 2) float64`` or ``None``.
    """

    positions: NDArray[np.float64]
    faces: NDArray[np.int32]
    normals: NDArray[np.float64]
    uv: NDArray[np.float64] | None
