"""Shadow maps: the :class:`ShadowMap` resource and the pure functions that fit and render one.

A shadow map is the scene's depth seen from one shadow-casting light (see ``docs/shadows.md``):

* **directional** lights get an orthographic map whose box is the tight light-space AABB of
  every vertex of ``scene.geometry()``, turned about the light's axis (in whole degrees) to
  the smallest bounding square (square texels), and padded by
  :data:`EDGE_TEXELS` texels so a PCF kernel at the edge of the scene still reads the map;
* **point** lights get one perspective frustum (no cube map) from the light toward the
  centre of the scene's bounds, square, whose field of view encloses every vertex in front of
  the light, capped at :data:`MAX_POINT_FOV_DEG`.  Geometry outside it casts nothing and
  receivers outside it are lit;
* **spot** lights get one perspective frustum along the spot's axis, square, whose field of
  view encloses every vertex in front of the light but is no wider than the cone (beyond it
  the spot sheds no light, and an occluder outside the cone cannot shade a receiver inside
  it), capped at :data:`MAX_POINT_FOV_DEG` like a point light's.

The stored depth is **light-space linear depth**: ``-z_light``, the distance along the light's
view axis in scene units (not NDC z), ``+inf`` where nothing was drawn.  It is the
perspective-correct interpolation of the vertices' ``-z_light`` (affine for the orthographic
case), so a receiver compares against it in the same units its biases are expressed in.

The light's view is ``look_at`` with ``up = +Y``; when the light looks along +-Y, ``look_at``
picks another axis, so a sun straight overhead needs no special case.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, TYPE_CHECKING

import numpy as np
from numba import njit, prange

from ..errors import ParameterError
from .raster import rasterize
from .transforms import look_at, orthographic, perspective, transform_points

if TYPE_CHECKING:
    from ..scene.model import Light, Scene
    from numpy.typing import NDArray

#: Padding of a directional map's box on each side, in texels: the widest PCF kernel
#: (:data:`rendergraph.render.shadow.MAX_PCF`) centred on a receiver at the very edge of the
#: scene then reads only texels of the map.
EDGE_TEXELS = 5
#: Widest field of view of a point light's single frustum, in degrees (``tan(75) = 3.7``: wider
#: frusta spend almost every texel on the periphery).
MAX_POINT_FOV_DEG = 150.0
#: Depth padding of a directional box: this fraction of its largest extent on each end.
DEPTH_MARGIN = 0.01

KINDS = ("directional", "point", "spot")


@dataclass(frozen=True, eq=False)
class ShadowMap:
    """The depth of a scene seen from one light.

    Attributes:
        depth: ``(R, R) float32`` light-space linear depth ``-z_light`` of the nearest surface
            through each texel centre, in scene units; ``+inf`` where nothing was drawn.
            Row 0 is the top of the light's image (screen convention, y down).
        view: ``(4, 4) float64`` world-to-light-view matrix (rigid; the light looks down -Z).
        projection: ``(4, 4) float64`` light-view-to-clip matrix: orthographic for
            ``"directional"``, perspective (``w = -z_light``) for ``"point"`` and ``"spot"``.
        kind: ``"directional"``, ``"point"`` or ``"spot"``: the light's kind.
        light_index: index of the light among the scene's shadow-casting lights, which is
            also its channel in phong's ``visibility`` input.
    """

    depth: NDArray[np.float32]
    view: NDArray[np.float64]
    projection: NDArray[np.float64]
    kind: str
    light_index: int = 0

    def __post_init__(self) -> None:
        depth = np.asarray(self.depth)
        if depth.ndim != 2 or depth.shape[0] != depth.shape[1] or depth.shape[0] < 1:
            raise ValueError(f"shadow map depth must be (R, R), got shape {depth.shape}")
        lowest = depth.min()  # one pass: min propagates NaN, and -inf is the only value below every float
        if np.isnan(lowest) or np.isneginf(lowest):
            raise ValueError("shadow map depth must not hold NaN or -inf")
        if self.kind not in KINDS:
            raise ValueError(f"shadow map kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        for name in ("view", "projection"):
            m = np.asarray(getattr(self, name), dtype=np.float64)
            if m.shape != (4, 4) or not np.isfinite(m).all():
                raise ValueError(f"shadow map {name} must be a finite (4, 4) matrix")
            m = np.array(m)
            m.flags.writeable = False
            object.__setattr__(self, name, m)
        if depth.flags.writeable or depth.dtype != np.float32 or not depth.flags.c_contiguous:
            # A writeable array is copied so the caller's stays theirs (as the scene model does).
            depth = np.array(depth, dtype=np.float32, order="C")
            depth.flags.writeable = False
        object.__setattr__(self, "depth", depth)
        object.__setattr__(self, "light_index", int(self.light_index))

    @property
    def resolution(self) -> int:
        """``R``, texels per side."""
        return int(self.depth.shape[0])

    @property
    def nbytes(self) -> int:
        """Bytes held (for the memory cache's accounting)."""
        return int(self.depth.nbytes + self.view.nbytes + self.projection.nbytes)

    @property
    def tan_half(self) -> float:
        """Point maps: ``tan(fov / 2)``; directional maps: the half-width of the box in scene units.

        Either way one texel spans ``2 * tan_half / R`` world units, times the receiver's
        light depth for a point map.
        """
        return 1.0 / float(self.projection[0, 0])

    def texel_size(self, light_depth: float | NDArray[np.float64] = 1.0) -> Any:
        """World size of one texel: constant for a directional map, ``∝ light_depth`` for a point map."""
        base = 2.0 * self.tan_half / self.resolution
        return base if self.kind == "directional" else base * np.asarray(light_depth, dtype=np.float64)

    @property
    def light_vector(self) -> NDArray[np.float64]:
        """``(3,) float64`` world space: the direction the light travels (directional maps) or
        the light's position (point maps), read back from :attr:`view`."""
        rot = self.view[:3, :3]
        if self.kind == "directional":
            return -rot[2].copy()  # the light looks down its -Z axis
        return -rot.T @ self.view[:3, 3]

    # -- serialization (disk cache and EXR dumps) ---------------------------------------------

    def to_payload(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """``({"depth": (R, R) float32}, meta)``; the matrices go into ``meta`` as exact floats.

        JSON writes a float64 as its shortest round-tripping repr, so the matrices survive the
        disk cache and EXR dumps (whose channels are float32) bit for bit.
        """
        meta = {"format": "rendergraph.shadow_map/1", "view": self.view.tolist(),
                "projection": self.projection.tolist(), "kind": self.kind, "light_index": self.light_index}
        return {"depth": np.ascontiguousarray(self.depth)}, meta

    @classmethod
    def from_payload(cls, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> ShadowMap:
        """Inverse of :meth:`to_payload`."""
        depth = np.asarray(arrays["depth"], dtype=np.float32)
        if depth.ndim == 3 and depth.shape[2] == 1:
            depth = depth[..., 0]
        return cls(depth=depth, view=np.asarray(meta["view"], dtype=np.float64),
                   projection=np.asarray(meta["projection"], dtype=np.float64), kind=str(meta["kind"]),
                   light_index=int(meta["light_index"]))

    def __repr__(self) -> str:
        return f"ShadowMap({self.kind}, light {self.light_index}, {self.resolution}x{self.resolution})"


def shadow_casters(scene: Scene) -> list[tuple[int, Light]]:
    """``[(index in scene.lights, light), ...]`` of the lights that cast shadows, in scene order.

    Position ``k`` in this list is channel ``k`` of phong's ``visibility`` input.
    """
    return [(i, light) for i, light in enumerate(scene.lights) if light.casts_shadows]


def shadow_light(scene: Scene, index: int) -> Light:
    """The ``index``-th shadow-casting light of ``scene``.

    Raises:
        ParameterError: there is no such light (the message says how many there are).
    """
    casters = shadow_casters(scene)
    if not 0 <= index < len(casters):
        hint = ("set \"casts_shadows\": true on a directional, point or spot light" if not casters else
                f"use 0..{len(casters) - 1}")
        raise ParameterError(f"light {index} does not exist: the scene has {len(casters)} shadow-casting "
                             f"light(s)", param="light", hint=hint)
    return casters[index][1]


def _scale(points: NDArray[np.float64]) -> float:
    """A length for floors and margins: the largest absolute coordinate, 1 for an empty set."""
    s = float(np.abs(points).max()) if points.size else 0.0
    return s if s > 0.0 else 1.0


def _hull_candidates(xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """Drop points strictly inside the octagon of the 8 extreme points (Akl-Toussaint): what is
    left contains the 2-D convex hull, which alone decides a rotated bounding box."""
    dirs = np.array([[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0], [-1, -1], [0, -1], [1, -1]], dtype=np.float64)
    octagon = xy[np.argmax(xy @ dirs.T, axis=0)]  # counter-clockwise
    keep = np.zeros(len(xy), dtype=bool)
    for a, b in zip(octagon, np.roll(octagon, -1, axis=0)):
        e = b - a
        if not (e != 0.0).any():
            continue  # two directions share an extreme point
        keep |= (e[0] * (xy[:, 1] - a[1]) - e[1] * (xy[:, 0] - a[0])) <= 0.0
    return xy[keep | (len(xy) <= 8)]


def _best_rotation(xy: NDArray[np.float64]) -> float:
    """The angle (radians, whole degrees in [0, 90)) that turns ``(N, 2)`` points into the
    smallest axis-aligned bounding square."""
    pts = _hull_candidates(xy)
    ang = np.radians(np.arange(90.0))
    c, s = np.cos(ang), np.sin(ang)
    xr, yr = pts @ np.stack([c, s]), pts @ np.stack([-s, c])
    side = np.maximum(xr.max(axis=0) - xr.min(axis=0), yr.max(axis=0) - yr.min(axis=0))
    return float(ang[int(np.argmin(side))])


def fit_directional(direction: NDArray[np.float64], positions: NDArray[np.float64], resolution: int
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """View and orthographic projection of a sun's map, fitted to ``positions``.

    Args:
        direction: ``(3,)`` world-space direction the light travels (need not be unit).
        positions: ``(V, 3)`` world-space points to enclose (may be empty).
        resolution: ``R``, used to pad the box by :data:`EDGE_TEXELS` texels.

    Returns:
        ``(view, projection)``, each ``(4, 4) float64``.  The box is square in x, y (square
        texels); depths run from ``margin`` to ``extent_z + margin`` with
        ``margin = DEPTH_MARGIN * max extent``, so every point has NDC z strictly inside
        ``(-1, 1)``.
    """
    d = np.asarray(direction, dtype=np.float64)
    pts = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        pts = np.zeros((1, 3))
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    rot = look_at(centre - d / np.linalg.norm(d), centre, (0.0, 1.0, 0.0))
    # Turn the map about the light's axis so the scene's outline fills the square best.
    a = _best_rotation(transform_points(rot, pts)[:, :2])
    spin = np.eye(4)
    spin[:2, :2] = [[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]]
    rot = spin @ rot
    q = transform_points(rot, pts)[:, :3]
    lo, hi = q.min(axis=0), q.max(axis=0)
    half = 0.5 * float(max(hi[0] - lo[0], hi[1] - lo[1]))
    extent = max(2.0 * half, float(hi[2] - lo[2]))
    if not extent > 1e-12 * _scale(pts):
        extent = 1e-6 * _scale(pts)  # a single point (or nothing): any small box will do
    half = max(half, 0.5 * extent * 1e-3)  # a scene seen edge-on (a plane along the light) stays 2-D
    # Exactly EDGE_TEXELS empty texels on each side (tiny maps just double the box).
    half *= resolution / (resolution - 2.0 * EDGE_TEXELS) if resolution > 4 * EDGE_TEXELS else 2.0
    margin = DEPTH_MARGIN * extent
    eye_shift = np.eye(4)
    eye_shift[:3, 3] = [-0.5 * (lo[0] + hi[0]), -0.5 * (lo[1] + hi[1]), -(hi[2] + margin)]
    view = eye_shift @ rot
    proj = orthographic(-half, half, -half, half, 0.0, float(hi[2] - lo[2]) + 2.0 * margin)
    return view, proj


def fit_point(position: NDArray[np.float64], positions: NDArray[np.float64]
              ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """View and perspective projection of a point light's single frustum.

    Args:
        position: ``(3,)`` the light's world position.
        positions: ``(V, 3)`` world-space points to enclose (may be empty).

    Returns:
        ``(view, projection)``, each ``(4, 4) float64``.  The frustum looks from the light at
        the centre of the points' bounds (straight down, -Y, when the light sits on it), is
        square, and its half-angle is the smallest that contains every point in front of the
        light, times 1.001, capped at ``MAX_POINT_FOV_DEG / 2``.  ``far`` is 1.01 times the
        deepest point; ``near`` half the shallowest, or ``1e-4 * far`` when some point lies
        beside or behind the light (its triangles are clipped there).
    """
    lp = np.asarray(position, dtype=np.float64)
    pts = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    scale = _scale(pts - lp) if len(pts) else 1.0
    if len(pts) == 0:
        pts = (lp + np.array([0.0, -1.0, 0.0]))[None]
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    axis = centre - lp
    if not np.linalg.norm(axis) > 1e-9 * scale:
        axis = np.array([0.0, -1.0, 0.0])
    view = look_at(lp, lp + axis, (0.0, 1.0, 0.0))
    q = transform_points(view, pts)[:, :3]
    depth = -q[:, 2]
    front = depth > 1e-9 * scale
    t_max = math.tan(math.radians(MAX_POINT_FOV_DEG / 2.0))
    if front.any():
        lateral = np.maximum(np.abs(q[front, 0]), np.abs(q[front, 1])) / depth[front]
        t = min(max(float(lateral.max()) * 1.001, 1e-6), t_max)
        far = 1.01 * float(depth[front].max())
    else:
        t, far = t_max, scale
    near = 0.5 * float(depth.min()) if front.all() else 1e-4 * far
    near = min(max(near, 1e-6 * far), 0.5 * far)
    proj = perspective(math.degrees(2.0 * math.atan(t)), 1.0, near, far)
    return view, proj


def fit_spot(position: NDArray[np.float64], direction: NDArray[np.float64], outer_angle: float,
             positions: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """View and perspective projection of a spot light's frustum, along its axis.

    Args:
        position: ``(3,)`` the light's world position.
        direction: ``(3,)`` world-space direction the light travels (the cone's axis).
        outer_angle: the cone's half-angle in degrees, in ``(0, 90]``.
        positions: ``(V, 3)`` world-space points to enclose (may be empty).

    Returns:
        ``(view, projection)``, each ``(4, 4) float64``.  The frustum looks from the light
        along ``direction``, is square, and its half-angle is the smallest that contains every
        point in front of the light, times 1.001, but at most ``outer_angle`` (the square then
        contains the cone) and ``MAX_POINT_FOV_DEG / 2``.  ``near`` and ``far`` as
        :func:`fit_point`.
    """
    lp = np.asarray(position, dtype=np.float64)
    pts = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    scale = _scale(pts - lp) if len(pts) else 1.0
    view = look_at(lp, lp + np.asarray(direction, dtype=np.float64), (0.0, 1.0, 0.0))
    q = transform_points(view, pts)[:, :3]
    depth = -q[:, 2]
    front = depth > 1e-9 * scale
    t_max = math.tan(math.radians(min(outer_angle, MAX_POINT_FOV_DEG / 2.0)))
    if front.any():
        lateral = np.maximum(np.abs(q[front, 0]), np.abs(q[front, 1])) / depth[front]
        t = min(max(float(lateral.max()) * 1.001, 1e-6), t_max)
        far = 1.01 * float(depth[front].max())
    else:
        t, far = t_max, scale
    near = 0.5 * float(depth.min()) if len(pts) and front.all() else 1e-4 * far
    near = min(max(near, 1e-6 * far), 0.5 * far)
    proj = perspective(math.degrees(2.0 * math.atan(t)), 1.0, near, far)
    return view, proj


def linear_depth_from_ndc(ndc_z: np.ndarray, projection: np.ndarray) -> np.ndarray:
    """Light-space linear depth ``-z`` from the rasterizer's float64 NDC z, ``(R, R) float32``.

    Exact inversion of the projection's z row (orthographic: affine; perspective:
    ``-z = P23 / (ndc + P22)``), in float64, which the rasterizer's precision study
    (docs/rasterizer.md) shows is within 1e-10 relative even at near/far = 1e-6: far below
    float32's resolution, so no per-pixel interpolation (and no barycentrics) is needed.
    ``+inf`` stays ``+inf``.
    """
    out = np.empty(ndc_z.shape, dtype=np.float32)
    _linear_depth(ndc_z, float(projection[2, 2]), float(projection[2, 3]), bool(projection[3, 2] == 0.0), out)
    return out


@njit(cache=True, parallel=True)
def _linear_depth(ndc, p22, p23, ortho, out):  # pragma: no cover - compiled
    h, w = ndc.shape
    for i in prange(h):
        for j in range(w):
            z = ndc[i, j]
            if z == np.inf:
                out[i, j] = np.inf
            elif ortho:  # ndc = p22 * z_view + p23
                out[i, j] = max((z - p23) / -p22, 0.0)
            else:  # ndc = (p22 * z_view + p23) / -z_view
                # Near-plane clipping can leave a hair of negative depth; nothing sits behind the light.
                out[i, j] = max(p23 / (z + p22), 0.0)


def render_shadow_map(scene: Scene, light: int = 0, *, resolution: int = 2048, cull: str = "none") -> ShadowMap:
    """Rasterize ``scene`` from its ``light``-th shadow-casting light.

    Args:
        scene: the scene; every object casts (``scene.geometry()``).
        light: index among the shadow-casting lights (:func:`shadow_casters`).
        resolution: ``R``, texels per side, in ``[1, 65536]``.
        cull: ``"none"``, ``"back"`` or ``"front"``, seen from the light
            (:func:`rendergraph.render.raster.rasterize`).

    Returns:
        :class:`ShadowMap` with ``(R, R)`` linear depth, ``+inf`` where empty.
    """
    lt = shadow_light(scene, light)
    geo = scene.geometry()
    if lt.kind == "directional":
        view, proj = fit_directional(lt.direction, geo.positions, resolution)
    elif lt.kind == "spot":
        view, proj = fit_spot(lt.position, lt.direction, lt.outer_angle, geo.positions)
    else:
        view, proj = fit_point(lt.position, geo.positions)
    light_view = transform_points(view, geo.positions)
    frags = rasterize(transform_points(proj, light_view[:, :3]), geo.faces, resolution, resolution, cull=cull,
                      barycentrics=False)
    depth = linear_depth_from_ndc(frags.ndc_z, proj)
    depth.flags.writeable = False  # ours alone: the resource may keep it without a copy
    return ShadowMap(depth=depth, view=view, projection=proj, kind=lt.kind, light_index=light)
