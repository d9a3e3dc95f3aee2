"""Default viewpoints and lights for scenes that bring none (a bare glTF file, say)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from rendergraph.errors import SceneError
from rendergraph.scene.limits import MIN_LENGTH
from rendergraph.scene.model import Camera, Light

__all__ = ["frame_bounds", "default_lights", "orbit_camera", "DEFAULT_SUN_DIRECTION"]

#: The sun of default scenes: from the upper left and slightly in front (travel direction).
DEFAULT_SUN_DIRECTION = (0.55, -1.0, -0.15)


def frame_bounds(bounds: ArrayLike, *, width: int = 512, height: int = 512, fov_y_deg: float = 40.0,
                 azimuth_deg: float = 25.0, elevation_deg: float = 22.0, fill: float = 0.65) -> Camera:
    """A three-quarter-view camera that sees all of ``bounds``.

    Args:
        bounds: ``(2, 3)`` world-space ``[min, max]`` corners.
        width, height: resolution.
        fov_y_deg: vertical field of view.
        azimuth_deg: degrees round the +Y axis from +Z (the front) towards +X.
        elevation_deg: degrees above the horizontal.
        fill: how much of the narrower image half-extent the bounding sphere covers, in (0, 1].

    Returns:
        A camera aimed at the centre of ``bounds`` with near/far planes enclosing it.
    """
    b = np.asarray(bounds, dtype=np.float64).reshape(2, 3)
    centre = b.mean(axis=0)
    radius = float(np.linalg.norm(b[1] - b[0])) / 2.0
    if not radius > 0.0:  # a single point (or nothing): frame a small sphere round it
        radius = max(1e-6 * float(np.abs(centre).max()), 1e-6)
    if 2.0 * radius < MIN_LENGTH:
        raise SceneError(f"the scene is only {2 * radius:.3g} across, smaller than {MIN_LENGTH:.0e}, the smallest "
                         "length the renderer handles", hint="scale it up (a transform's scale, or in the file)")
    half_y = math.radians(fov_y_deg) / 2.0
    half_x = math.atan(math.tan(half_y) * width / height)
    distance = max(radius / (fill * math.tan(min(half_x, half_y))), radius * 1.05)
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    offset = np.array([math.sin(a) * math.cos(e), math.sin(e), math.cos(a) * math.cos(e)])
    near = max(distance - 1.5 * radius, distance * 1e-3)
    far = distance + 1.5 * radius
    return Camera(centre + distance * offset, centre, (0.0, 1.0, 0.0), fov_y_deg, near, far, width, height)


def default_lights() -> tuple[Light, ...]:
    """A dim white ambient light and a shadow-casting sun (:data:`DEFAULT_SUN_DIRECTION`)."""
    return (Light("ambient", intensity=0.2, name="ambient"),
            Light("directional", direction=DEFAULT_SUN_DIRECTION, casts_shadows=True, name="sun"))


def orbit_camera(camera: Camera, azimuth_deg: float = 0.0, elevation_deg: float = 0.0) -> Camera:
    """``camera`` moved on the sphere about its target (a turntable step).

    Args:
        camera: the camera to move; its target, distance to the target, field of view,
            clip planes and resolution are kept.
        azimuth_deg: degrees round the vertical (+Y) axis through the target, from +Z towards
            +X (as :func:`frame_bounds`); ``up`` turns with the camera.
        elevation_deg: degrees added to the camera's elevation above the target's horizontal
            plane; the result must stay strictly between -90 and 90.

    Raises:
        SceneError: the elevation leaves (-90, 90), or the camera looks straight down or up
            and an elevation change is asked (its azimuth is undefined).
    """
    if azimuth_deg == 0.0 and elevation_deg == 0.0:
        return camera
    d = camera.position - camera.target
    dist = float(np.linalg.norm(d))
    horizontal = math.hypot(float(d[0]), float(d[2]))
    if elevation_deg != 0.0:
        if horizontal <= 1e-12 * dist:
            raise SceneError("the camera looks straight down (or up) at its target, so it has no elevation to "
                             "change", param="elevation_deg", hint="move the camera off the vertical axis")
        elevation = math.degrees(math.atan2(float(d[1]), horizontal)) + float(elevation_deg)
        if not -90.0 < elevation < 90.0:
            raise SceneError(f"the camera's elevation would be {elevation:g} degrees, outside (-90, 90)",
                             param="elevation_deg", hint="use a smaller elevation_deg")
        e = math.radians(elevation)
        d = np.array([d[0] / horizontal * math.cos(e), math.sin(e), d[2] / horizontal * math.cos(e)]) * dist
    a = math.radians(float(azimuth_deg))
    c, s = math.cos(a), math.sin(a)
    turn = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return Camera(camera.target + turn @ d, camera.target, turn @ camera.up, camera.fov_y_deg, camera.near,
                  camera.far, camera.width, camera.height)
