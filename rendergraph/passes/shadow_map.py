"""``shadow_map``: the scene's depth seen from one shadow-casting light (a ``shadow_map`` resource).

The math lives in :mod:`rendergraph.render.shadow_map` (:func:`~rendergraph.render.shadow_map.render_shadow_map`
and the projection fits); this module is the pass that adapts it to the graph.
"""

from __future__ import annotations

from dataclasses import dataclass
from collections.abc import Mapping
from typing import Any, TYPE_CHECKING, ClassVar

from ..buffers import SCENE, SHADOW_MAP
from ..errors import ParameterError
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render.shadow_map import AUTO, FITS, render_shadow_map
from ..scene.parts import shadow_channel, shadow_light_parts

MIN_RESOLUTION = 64  # smallest explicit map: below it the 5-texel edge padding eats the map

if TYPE_CHECKING:
    from ..scene.model import Scene


@register_pass("shadow_map")
class ShadowMapPass(Pass):
    """Light-space linear depth of every object, seen from one shadow-casting light.

    ``light`` names the light (``"sun"``), or gives its index among the shadow-casting lights
    (``0``, the default: the first).  A light that casts no shadows -- or an index past the
    scene's shadow casters -- prunes this node and what needs its map; the lighting pass then
    treats the missing visibility as lit.  The key covers the geometry, that light's pose
    (``light_pose:NAME``; every light's pose for an index) and, with ``fit="camera"`` (the
    default), the camera; not the light's colour.

    Fitted to what the camera sees (``fit="camera"``): the receivers inside the camera's view
    frustum and the casters between them and the light; ``fit="scene"`` covers all of the
    geometry.  Directional lights: orthographic; point lights: one perspective frustum (fov at
    most 150 degrees; no cube map); spot lights: one perspective frustum along the spot's axis,
    no wider than its cone.  ``resolution`` 0 (the default) picks about two texels per pixel,
    along each axis, of the light-facing receivers the camera sees.  Cost: clipping the
    triangles to the two frusta (numba) and one rasterization at ``resolution x resolution``.
    """

    #: Memory estimate (benchmarks/memory_estimate.py): per texel of the map: the light-space raster's depth and triangle buffers; measured 8.
    working_bytes_per_pixel: ClassVar[float] = 12.0

    scene = Input(SCENE, reads=("geometry", "light_poses"),
                  doc="the geometry that casts shadows and the light's pose (its colour is not read)")
    map = Output(SHADOW_MAP, doc="depth (R, R) float32, +inf where empty, with the light's view and projection")


    @dataclass(frozen=True)
    class Params:
        light: int | str = param(0, range=(0, 255),
                                 doc="the light's name, or its index among the shadow-casting lights (phong's "
                                     "channel); a light that casts no shadows prunes this node")
        # One number, with 0 for "auto": a sweep, table or plot over resolutions keeps a single
        # numeric axis (`--vary sun_map.resolution=0,1024,2048`).
        resolution: int = param(AUTO, range=(0, 8192),
                                doc="texels per side of the square map; 0 = auto (about two texels per pixel, "
                                    "along each axis, of the receivers the camera sees)")
        fit: str = param("camera", choices=FITS,
                         doc="camera: the receivers in view and their casters; scene: all of the geometry")
        # Every triangle casts, whatever its winding: single-sided geometry (a ground plane,
        # a card, an open mesh) would cast nothing from its culled side.
        cull: str = param("none", choices=("none", "back", "front"),
                          doc="faces not drawn into the map, seen from the light")

    @classmethod
    def apron(cls, params, frame):  # noqa: ANN001, ANN206 - see Pass.apron
        # Not a frame buffer: fitted to the camera's whole view (its pose, projection and full
        # resolution), never to its window, so every tile gets the same map.
        return 0

    def parts_read(self, port: str) -> frozenset[str]:
        # The geometry and this light's pose; the camera too when the map is fitted to the
        # view rather than to the whole scene, or sized from what the view sees (auto).
        parts = {"geometry", *shadow_light_parts(self.params.light)}
        if self.params.fit != "scene" or self.params.resolution == AUTO:
            parts.add("camera")
        return frozenset(parts)

    def prune_reason(self, known: Mapping[str, Any]) -> str | None:
        scene = known.get("scene")
        if scene is None:
            return None
        channel, why = shadow_channel(scene, self.params.light)
        return why if channel is None else None

    def output_frames(self, frames: Any) -> dict[str, tuple[int, int]]:
        r = self.params.resolution
        return {"map": (r, r)}

    def run(self, scene: Scene) -> dict[str, Any]:
        p = self.params
        if 0 < p.resolution < MIN_RESOLUTION:
            raise ParameterError(f"resolution must be 0 (auto) or {MIN_RESOLUTION}..8192, got {p.resolution}",
                                 node=self.node_id, param="resolution", hint="use 0 for auto, or at least 64")
        channel, why = shadow_channel(scene, p.light)
        if channel is None:
            raise ParameterError(f"no shadow map to render: {why}", param="light",
                                 hint="set \"casts_shadows\": true on the light (fed by a scene node, this node "
                                      "is pruned instead)")
        return {"map": render_shadow_map(scene, channel, resolution=p.resolution, cull=p.cull, fit=p.fit)}
