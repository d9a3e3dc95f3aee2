"""Camera and projection matrices, with rendergraph's space conventions in one place.

Conventions (see ``docs/conventions.md``):

* **World space** is right-handed with +Y up.  Units are whatever the scene uses.
* **View space** puts the camera at the origin looking down **-Z**, +X right, +Y up
  (OpenGL).  *Linear depth* is the positive distance along the view axis, ``-z_view``.
* **Clip space** is OpenGL's: ``(x, y, z, w)`` with visible points satisfying
  ``-w <= x, y, z <= w``.  For a perspective projection ``w = -z_view``; the near plane is
  ``z + w = 0``.  Triangles are clipped against it in homogeneous coordinates, before the
  divide, so points behind the camera are never projected.
* **NDC** is clip / w, in ``[-1, 1]^3``; NDC z is affine in screen space for perspective and
  orthographic projections alike, which is why the depth test uses it.
* **Screen space** has its origin at the image's top-left corner, x to the right and y down,
  in pixels; pixel ``(row i, col j)`` has its centre at ``(j + 0.5, i + 0.5)``.

All matrices are ``(4, 4) float64`` acting on column vectors: ``p_clip = P @ V @ M @ p``.
"""

from __future__ import annotations

import math

import numpy as np
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray


def _unit(v: NDArray[np.float64], what: str) -> NDArray[np.float64]:
    n = float(np.linalg.norm(v))
    if not math.isfinite(n) or n == 0.0:
        raise ValueError(f"{what} must be a finite non-zero vector, got {v.tolist()}")
    return v / n


def look_at(eye: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 1.0, 0.0)) -> NDArray[np.float64]:
    """World-to-view matrix of a camera at ``eye`` looking at ``target``.

    Args:
        eye, target: ``(3,)`` world-space points, distinct.
        up: ``(3,)`` approximate up direction; it must not be parallel to the view
            direction.  When it nearly is, another axis is chosen so the matrix stays
            orthonormal (a light looking straight down with ``up = +Y`` still works).

    Returns:
        ``(4, 4) float64`` rigid transform; the camera looks down its -Z axis.
    """
    eye = np.asarray(eye, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    forward = _unit(target - eye, "look_at: target - eye")
    up_v = _unit(np.asarray(up, dtype=np.float64), "look_at: up")
    right = np.cross(forward, up_v)
    if np.linalg.norm(right) < 1e-6:
        # up is parallel to the view direction: take the world axis least aligned with it.
        fallback = np.eye(3)[int(np.argmin(np.abs(forward)))]
        right = np.cross(forward, fallback)
    right = right / np.linalg.norm(right)
    true_up = np.cross(right, forward)
    m = np.eye(4)
    m[0, :3] = right
    m[1, :3] = true_up
    m[2, :3] = -forward
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fov_y_deg: float, aspect: float, near: float, far: float) -> NDArray[np.float64]:
    """OpenGL perspective projection.

    Args:
        fov_y_deg: vertical field of view in degrees, in (0, 180).
        aspect: width / height, > 0.
        near, far: positive distances with ``0 < near < far``.

    Returns:
        ``(4, 4) float64``; maps view depth ``near`` to NDC z = -1 and ``far`` to +1, and
        sets ``w = -z_view``.
    """
    if not 0.0 < fov_y_deg < 180.0:
        raise ValueError(f"fov_y_deg must be in (0, 180), got {fov_y_deg}")
    if not (aspect > 0 and 0 < near < far and math.isfinite(far)):
        raise ValueError(f"need aspect > 0 and 0 < near < far < inf, got aspect={aspect}, near={near}, far={far}")
    f = 1.0 / math.tan(math.radians(fov_y_deg) / 2.0)
    m = np.zeros((4, 4))
    m[0, 0] = f / aspect
    m[1, 1] = f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def orthographic(left: float, right: float, bottom: float, top: float, near: float, far: float) -> NDArray[np.float64]:
    """OpenGL orthographic projection of the view-space box ``[l, r] x [b, t] x [-far, -near]``.

    ``near`` may be zero or negative (a directional light's box can start behind its
    nominal position); ``w`` is always 1.
    """
    if not (right > left and top > bottom and far > near):
        raise ValueError(f"degenerate orthographic box: l={left} r={right} b={bottom} t={top} n={near} f={far}")
    m = np.eye(4)
    m[0, 0] = 2.0 / (right - left)
    m[1, 1] = 2.0 / (top - bottom)
    m[2, 2] = -2.0 / (far - near)
    m[0, 3] = -(right + left) / (right - left)
    m[1, 3] = -(top + bottom) / (top - bottom)
    m[2, 3] = -(far + near) / (far - near)
    return m


def transform_points(m: ArrayLike, points: ArrayLike) -> NDArray[np.float64]:
    """Apply a ``(4, 4)`` matrix to ``(N, 3)`` points; returns ``(N, 4)`` homogeneous coordinates."""
    p = np.asarray(points, dtype=np.float64)
    return p @ np.asarray(m, dtype=np.float64)[:, :3].T + np.asarray(m, dtype=np.float64)[:, 3]


def transform_normals(m: ArrayLike, normals: ArrayLike) -> NDArray[np.float64]:
    """Transform ``(N, 3)`` normals by the inverse transpose of ``m``'s 3x3 part and renormalize.

    Zero-length input normals stay zero rather than becoming NaN.
    """
    a = np.asarray(m, dtype=np.float64)[:3, :3]
    n = np.asarray(normals, dtype=np.float64) @ np.linalg.inv(a)  # == (inv(a).T @ n.T).T
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def ndc_to_screen(ndc_xy: ArrayLike, width: int, height: int) -> NDArray[np.float64]:
    """Map ``(..., 2)`` NDC x, y to screen pixels (origin top-left, y down)."""
    q = np.asarray(ndc_xy, dtype=np.float64)
    x = (q[..., 0] + 1.0) * 0.5 * width
    y = (1.0 - q[..., 1]) * 0.5 * height
    return np.stack([x, y], axis=-1)
