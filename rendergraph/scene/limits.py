"""The numeric range a scene must stay inside, and the checks that name what left it.

The renderer is scale-invariant inside a range of lengths: the shipped graphs give the same
image for a scene scaled by any factor from 1e-34 to 3e15 (measured with the limits lifted by
``benchmarks/scale_range.py``; ``tests/hostile/test_ranges.py`` renders the teapot scaled to
the ends of the allowed range).
Outside it, values stop fitting what the pipeline holds, and the failure would otherwise
surface far from its cause ("zero area" after an overflow, "not a finite non-zero vector",
"clip has vertices with non-finite coordinates").  So these are checked on load:

* **vertex coordinates**, in object and in world space, lie within :data:`MAX_COORDINATE`;
* the **camera's** position, target and far plane lie within :data:`MAX_CAMERA_COORDINATE`
  (framing a scene puts the camera a few scene radii away), its near plane is at least
  :data:`MIN_LENGTH`;
* a **mesh** is at least :data:`MIN_LENGTH` across (when it is not a single point);
* a **transform** does not flatten an object: its 3x3 part's singular values are within
  :data:`MAX_CONDITION` of each other (a relative test, so a uniform scale of 1e-6 is fine).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["MAX_COORDINATE", "MAX_CAMERA_COORDINATE", "MIN_LENGTH", "MAX_CONDITION", "coordinate_problem",
           "flattening_problem"]

#: Largest coordinate magnitude of a vertex.  The float64 rasterizer holds 1.8e308 and the
#: float32 G-buffer 3.4e38, but not everything computed from a coordinate: edge functions and
#: face normals multiply two coordinates, squared lengths square them (float32 squares overflow
#: past 1.8e19), and a scene-relative epsilon added to a coordinate vanishes once the
#: coordinate's own rounding step exceeds it.  Measured, the shipped graphs give identical
#: images for the teapot-on-a-plane scene scaled up to 3e15 (vertices out to 9e16) and go
#: wrong scaled by 1e16 (vertices at 3e17: shadow visibility flips), so vertices are held to
#: 1e15, two orders inside: in kilometres, a billion kilometres; in millimetres, the distance
#: to the Sun a million times over.
MAX_COORDINATE = 1e15
#: Camera position, target and far plane: a framed camera stands several scene radii off
#: (about 5 for :func:`~rendergraph.scene.framing.frame_bounds`), inside the measured range.
MAX_CAMERA_COORDINATE = 100 * MAX_COORDINATE
#: Smallest near plane and smallest mesh extent.  The G-buffer stores view-space positions and
#: depths as float32, whose normal range ends at 1.2e-38; measured, the scene scaled by 1e-34
#: still renders exactly and scaled by 1e-38 fails (its shadow map is empty), so lengths are
#: held to 1e-30, four orders inside.
MIN_LENGTH = 1e-30
#: Largest ratio of a transform's largest to smallest singular value: beyond it the inverse
#: transpose that carries normals loses more than ~1e-4 to rounding (ratio x 2.2e-16).
MAX_CONDITION = 1e12


def coordinate_problem(points: ArrayLike, limit: float = MAX_COORDINATE) -> str | None:
    """Why ``points`` ``(N, 3)`` are not safe coordinates, or ``None``.

    The text says how many points (and which first) lie beyond ``limit``; non-finite values
    are reported as such.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if p.size == 0:
        return None
    bad_finite = ~np.isfinite(p).all(axis=1)
    if bad_finite.any():
        first = int(np.argmax(bad_finite))
        return f"{int(bad_finite.sum())} of {len(p)} have NaN or Inf coordinates (first: {first} = {p[first].tolist()})"
    big = (np.abs(p) > limit).any(axis=1)
    if big.any():
        first = int(np.argmax(big))
        return (f"{int(big.sum())} of {len(p)} have coordinates beyond +-{limit:.0e}, the largest the renderer "
                f"handles exactly (first: {first} = {p[first].tolist()})")
    return None


def flattening_problem(matrix: ArrayLike) -> str | None:
    """Why the 3x3 part of ``matrix`` flattens what it transforms, or ``None`` when it does not."""
    m = np.asarray(matrix, dtype=np.float64)[:3, :3]
    if not np.isfinite(m).all():
        return "is not finite"
    s: NDArray[np.float64] = np.linalg.svd(m, compute_uv=False)
    if s[0] == 0.0:
        return "is singular (all zero: a scale of zero?)"
    if s[-1] * MAX_CONDITION < s[0]:
        return (f"is singular: it flattens the object (its scale ranges from {s[0]:.3g} down to {s[-1]:.3g}, more "
                f"than {MAX_CONDITION:.0e} times smaller; a zero scale on one axis?)")
    return None

#: Largest radiance component (light colour x intensity). Shading sums lights times albedo
#: times AO in float64 and stores float32: 1e30 leaves eight orders of magnitude of headroom
#: below float32's 3.4e38 for many lights and an exposure of +20 stops.
MAX_RADIANCE = 1e30
