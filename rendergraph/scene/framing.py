"""Default viewpoints and lights for scenes that bring none (a bare glTF file, say)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from rendergraph.errors import SceneError
from rendergraph.scene.limits import MIN_LENGTH
from rendergraph.scene.model import Camera, Light

__all__ = ["DEFAULT_FILL", "DEFAULT_SUN_DIRECTION", "default_lights", "default_rig_description", "fit_camera",
           "frame_bounds", "orbit_camera"]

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
    """The **default rig**: a dim white ambient light and a shadow-casting sun
    (:data:`DEFAULT_SUN_DIRECTION`), fixed in world space.

    Model files, which bring no lights (mesh files; glTF, whose ``KHR_lights_punctual`` is not
    read), are lit by it; a scene file gets it with ``"lights": "default"``.
    """
    return (Light("ambient", intensity=0.2, name="ambient"),
            Light("directional", direction=DEFAULT_SUN_DIRECTION, casts_shadows=True, name="sun"))


def default_rig_description() -> str:
    """The default rig in words, for messages: what :func:`default_lights` returns."""
    ambient, sun = default_lights()
    d = ", ".join(f"{v:g}" for v in DEFAULT_SUN_DIRECTION)
    return f"ambient {ambient.intensity:g} and a shadow-casting sun of {sun.intensity:g} travelling [{d}]"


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


#: The share of the frame a staged model fills by default (:func:`fit_camera`): its projected
#: bounds span 80% of the image's width or height, whichever is tighter.
DEFAULT_FILL = 0.8


def _view_basis(azimuth_deg: float, elevation_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(toward_camera, right, up)`` unit vectors of a camera at ``azimuth``/``elevation``
    about its target (azimuth round +Y from +Z toward +X, as :func:`frame_bounds`)."""
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    back = np.array([math.sin(a) * math.cos(e), math.sin(e), math.cos(a) * math.cos(e)])
    right = np.array([math.cos(a), 0.0, -math.sin(a)])  # horizontal: cross(forward, +Y) normalised
    up = np.cross(right, -back)
    return back, right, up


def fit_camera(points: ArrayLike, *, width: int = 512, height: int = 512, fov_y_deg: float = 40.0,
               azimuth_deg: float = 25.0, elevation_deg: float = 22.0, fill: float = DEFAULT_FILL,
               orbits_deg: ArrayLike = (0.0,), extra_points: ArrayLike | None = None) -> Camera:
    """A camera that frames ``points`` so their projection fills ``fill`` of the image.

    For one view (``orbits_deg`` of one angle, the default) the projected bounds of the points
    are **centred** and span ``fill`` of the image's width or of its height, whichever is the
    tighter (the other axis spans less): the distance is the smallest at which every point
    lies within ``fill`` of the half-frame from the centre, solved exactly per point
    (``D >= |x| / t + z``), and the target is moved sideways until the projection is centred
    (perspective makes that a few fixed-point steps; they stop within 1e-4 of the frame).

    For a turntable (several ``orbits_deg``: the camera turned that far round +Y through the
    target, as :func:`orbit_camera` turns it frame by frame) the target is the centre of the
    points' bounds, the orbit's axis, and the distance is the smallest at which every frame
    keeps every point within ``fill`` of the half-frame: the widest frame reaches it.

    Args:
        points: ``(N, 3)`` world-space points to frame (a model's vertices).
        width, height: resolution.
        fov_y_deg: vertical field of view.
        azimuth_deg, elevation_deg: the view direction from the target (elevation strictly
            within (-90, 90)).
        fill: in (0, 1].
        orbits_deg: the turntable's angles to fit over.
        extra_points: ``(M, 3)`` points the clip planes must also enclose but the framing
            ignores (a ground under the model).

    Returns:
        The camera at orbit 0, ``up`` = +Y, near and far enclosing ``points`` and
        ``extra_points`` in every view.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not 0.0 < fill <= 1.0:
        raise SceneError(f"fill must be in (0, 1], got {fill:g}", hint="e.g. 0.8: the model spans 80% of the frame")
    if not -90.0 < elevation_deg < 90.0:
        raise SceneError(f"elevation must be strictly between -90 and 90 degrees, got {elevation_deg:g}",
                         hint="e.g. 22: a little above the horizon")
    lo, hi = p.min(axis=0), p.max(axis=0)
    extent = float(np.linalg.norm(hi - lo))
    if extent < MIN_LENGTH:
        raise SceneError(f"the model is only {extent:.3g} across, smaller than {MIN_LENGTH:.0e}, the smallest "
                         "length the renderer handles", hint="scale it up (a transform's scale, or in the file)")
    half_y = math.radians(fov_y_deg) / 2.0
    tan_y = math.tan(half_y)
    tan_x = tan_y * width / height
    orbits = [float(o) for o in np.atleast_1d(np.asarray(orbits_deg, dtype=np.float64))]
    views = [_view_basis(azimuth_deg + o, elevation_deg) for o in orbits]
    target = (lo + hi) / 2.0
    margin = 0.02 * extent  # nothing at the eye (a model along the axis)
    # Per view, a point's constraint |x| <= fill tan (D - z) is two linear ones,
    # (p - t) . (b +- r / (fill tan)) <= D, so the distance needs only the points' support
    # h(v) = max p . v in those directions (and in +-b for the clip planes): one pass over
    # the points for all views, whatever the target.
    dirs = np.array([v for back, right, up in views
                     for v in (back + right / (fill * tan_x), back - right / (fill * tan_x),
                               back + up / (fill * tan_y), back - up / (fill * tan_y), back, -back)])
    support = _support(p, dirs)

    def distance(t: np.ndarray) -> float:
        need = support - dirs @ t
        need[4::6] += margin
        need[5::6] = -np.inf  # -b bounds the far plane, not the distance
        return float(need.max())

    dist = distance(target)
    if len(views) == 1:
        back, right, up = views[0]
        pb, pr, pu = p @ back, p @ right, p @ up  # once: each step below is three 1-D passes
        for _ in range(32):
            depth = dist - (pb - target @ back)
            nx, ny = (pr - target @ right) / (depth * tan_x), (pu - target @ up) / (depth * tan_y)
            cx, cy = (nx.max() + nx.min()) / 2.0, (ny.max() + ny.min()) / 2.0
            if max(abs(cx), abs(cy)) < 1e-4:
                break
            target = target + right * (cx * dist * tan_x) + up * (cy * dist * tan_y)
            dist = distance(target)
    dist = max(dist, 1e-3 * extent)
    offsets = dirs[4::6] @ target  # b . t per view
    nearest = float(np.min(dist - (support[4::6] - offsets)))
    farthest = float(np.max(dist + support[5::6] + offsets))  # dist - min (p - t) . b
    if extra_points is not None:
        extra = np.asarray(extra_points, dtype=np.float64).reshape(-1, 3)
        farthest = max(farthest, float(np.max(dist - (extra @ dirs[4::6].T - offsets))))
    near = max(0.05 * nearest, 1e-4 * dist)
    far = max(1.05 * farthest, 2.0 * near)
    back = views[0][0]
    return Camera(target + dist * back, target, (0.0, 1.0, 0.0), fov_y_deg, near, far, width, height)


def _support(points: np.ndarray, directions: np.ndarray, chunk: int = 1 << 14) -> np.ndarray:
    """``max_i points[i] . directions[j]`` for every direction ``j``, ``(K,)``; in chunks, so a
    million points and a 36-frame orbit's 216 directions need a few MB at a time."""
    out = np.full(len(directions), -np.inf)
    for start in range(0, len(points), chunk):
        np.maximum(out, (points[start:start + chunk] @ directions.T).max(axis=0), out=out)
    return out
