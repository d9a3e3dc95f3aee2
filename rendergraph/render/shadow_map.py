"""Shadow maps: the :class:`ShadowMap` resource and the pure functions that fit and render one.

A shadow map is the scene's depth seen from one shadow-casting light (see ``docs/shadows.md``).
It is **fitted to what the camera sees** by default (``fit="camera"``): the *receivers* are the
scene's triangles clipped to the camera's view frustum, and the *casters* are whatever lies
between them and the light; ``fit="scene"`` fits all of the geometry instead (the old rule,
which on a large ground spends every texel on ground the camera never sees).

* **directional** lights get an orthographic map whose box is the light-space bounds of the
  receivers, turned about the light's axis (in whole degrees) to the smallest bounding square
  (square texels), padded by :data:`EDGE_TEXELS` texels so a PCF kernel at its edge still
  reads the map, and reaching toward the light to the nearest caster over that square;
* **point** lights get one perspective frustum (no cube map) from the light toward the centre
  of the receivers' bounds, square, whose field of view encloses every receiver in front of
  the light (capped at :data:`MAX_POINT_FOV_DEG`), with its near plane in front of every
  caster inside it.  Geometry outside it casts nothing and receivers outside it are lit;
* **spot** lights get one perspective frustum along the spot's axis, square, whose field of
  view encloses every receiver in front of the light but is no wider than the cone (beyond it
  the spot sheds no light, and an occluder outside the cone cannot shade a receiver inside
  it), capped at :data:`MAX_POINT_FOV_DEG` like a point light's, with its near plane in front
  of every caster inside it.

``resolution=0`` (:data:`AUTO`) picks the texel count from the receivers' screen footprint
(:func:`auto_resolution`): about two texels per pixel, along each axis, of the light-facing
receivers the camera sees, so a small frame does not pay for a map it cannot resolve.

The stored depth is **light-space linear depth**: ``-z_light``, the distance along the light's
view axis in scene units (not NDC z), ``+inf`` where nothing was drawn.  It is the
perspective-correct interpolation of the vertices' ``-z_light`` (affine for the orthographic
case), so a receiver compares against it in the same units its biases are expressed in.

The light's view is ``look_at`` with ``up = +Y``; when the light looks along +-Y, ``look_at``
picks another axis, so a sun straight overhead needs no special case.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TYPE_CHECKING

import numpy as np
from numba import njit

from ..errors import ParameterError
from .parallel import for_blocks
from .raster import rasterize_depth
from .shadow_fit import (  # noqa: F401 - EDGE_TEXELS and the fits are part of this module's API
    AUTO,
    AUTO_MAX,
    AUTO_MIN,
    DEPTH_MARGIN,
    EDGE_TEXELS,
    FITS,
    MAX_POINT_FOV_DEG,
    auto_resolution,
    camera_receivers,
    directional_frame,
    fit_directional,
    fit_point,
    fit_spot,
)
from .transforms import transform_points

if TYPE_CHECKING:
    from ..scene.model import Light, Scene
    from numpy.typing import NDArray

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


def linear_depth_from_ndc(ndc_z: np.ndarray, projection: np.ndarray) -> np.ndarray:
    """Light-space linear depth ``-z`` from the rasterizer's float64 NDC z, ``(R, R) float32``.

    Exact inversion of the projection's z row (orthographic: affine; perspective:
    ``-z = P23 / (ndc + P22)``), in float64, which the rasterizer's precision study
    (docs/rasterizer.md) shows is within 1e-10 relative even at near/far = 1e-6: far below
    float32's resolution, so no per-pixel interpolation (and no barycentrics) is needed.
    ``+inf`` stays ``+inf``.
    """
    out = np.empty(ndc_z.shape, dtype=np.float32)
    for_blocks(_linear_depth, ndc_z.shape[0], ndc_z, float(projection[2, 2]), float(projection[2, 3]),
               bool(projection[3, 2] == 0.0), out, block=16)
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def _linear_depth(r0, r1, ndc, p22, p23, ortho, out):  # pragma: no cover - compiled
    w = ndc.shape[1]
    for i in range(r0, r1):
        for j in range(w):
            z = ndc[i, j]
            if z == np.inf:
                out[i, j] = np.inf
            elif ortho:  # ndc = p22 * z_view + p23
                out[i, j] = max((z - p23) / -p22, 0.0)
            else:  # ndc = (p22 * z_view + p23) / -z_view
                # Near-plane clipping can leave a hair of negative depth; nothing sits behind the light.
                out[i, j] = max(p23 / (z + p22), 0.0)


def render_shadow_map(scene: Scene, light: int = 0, *, resolution: int = AUTO, cull: str = "none",
                      fit: str = "camera") -> ShadowMap:
    """Rasterize ``scene`` from its ``light``-th shadow-casting light.

    Args:
        scene: the scene; every object casts (``scene.geometry()``).
        light: index among the shadow-casting lights (:func:`shadow_casters`).
        resolution: ``R``, texels per side, in ``[1, 65536]``, or :data:`AUTO` (0) for
            :func:`auto_resolution`.
        cull: ``"none"``, ``"back"`` or ``"front"``, seen from the light
            (:func:`rendergraph.render.raster.rasterize`).
        fit: ``"camera"``: the map covers the receivers in the camera's view frustum and the
            casters between them and the light; ``"scene"``: all of the geometry.

    Returns:
        :class:`ShadowMap` with ``(R, R)`` linear depth, ``+inf`` where empty.
    """
    if fit not in FITS:
        raise ParameterError(f"fit must be one of {', '.join(FITS)}, got {fit!r}", param="fit")
    if resolution != AUTO and not 1 <= resolution <= 65536:
        raise ParameterError(f"resolution must be 0 (auto) or in [1, 65536], got {resolution}", param="resolution")
    lt = shadow_light(scene, light)
    geo = scene.geometry()
    pts, casters = geo.positions, None
    if fit == "camera":
        seen = camera_receivers(scene)
        if len(seen):  # else the camera sees nothing: any map will do, so the scene's
            pts, casters = seen, (geo.positions, geo.faces)

    frame = directional_frame(lt.direction, pts) if lt.kind == "directional" else None

    def fitted(r: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        if lt.kind == "directional":
            return fit_directional(lt.direction, pts, r, casters, frame=frame)
        if lt.kind == "spot":
            return fit_spot(lt.position, lt.direction, lt.outer_angle, pts, casters)
        return fit_point(lt.position, pts, casters)

    if resolution == AUTO:
        view, proj = fitted(AUTO_MIN)  # the padding barely depends on R: fit once to measure
        vector = lt.direction if lt.kind == "directional" else lt.position
        resolution = auto_resolution(scene, view, proj, np.asarray(vector, dtype=np.float64), lt.kind)
    view, proj = fitted(resolution)
    light_view = transform_points(view, geo.positions)
    # Depth only, straight to float32 linear depth (the same values as linear_depth_from_ndc of
    # rasterize's NDC z, tested), with no full-size float64 buffer, face ids or barycentrics.
    depth = rasterize_depth(transform_points(proj, light_view[:, :3]), geo.faces, resolution, resolution, proj,
                            cull=cull)
    depth.flags.writeable = False  # ours alone: the resource may keep it without a copy
    return ShadowMap(depth=depth, view=view, projection=proj, kind=lt.kind, light_index=light)
