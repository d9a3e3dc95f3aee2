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
from ..render.shadow_map import render_shadow_map
from ..scene.parts import shadow_channel, shadow_light_parts

if TYPE_CHECKING:
    from ..scene.model import Scene


@register_pass("shadow_map")
class ShadowMapPass(Pass):
    """Light-space linear depth of every object, seen from one shadow-casting light.

    ``light`` names the light (``"sun"``), or gives its index among the shadow-casting lights
    (``0``, the default: the first).  A light that casts no shadows -- or an index past the
    scene's shadow casters -- prunes this node and what needs its map; the lighting pass then
    treats the missing visibility as lit.  The key covers the geometry and that light's pose
    (``light_pose:NAME``; every light's pose for an index), not its colour or the camera.

    Directional lights: orthographic, fitted to the light-space bounds of the scene; point
    lights: one perspective frustum toward the scene's centre enclosing it (fov at most 150
    degrees; no cube map); spot lights: one perspective frustum along the spot's axis, no
    wider than its cone.  Cost: one rasterization at ``resolution x resolution`` (numba).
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
        resolution: int = param(2048, range=(64, 8192), doc="texels per side of the square map")
        # Every triangle casts, whatever its winding: single-sided geometry (a ground plane,
        # a card, an open mesh) would cast nothing from its culled side.
        cull: str = param("none", choices=("none", "back", "front"),
                          doc="faces not drawn into the map, seen from the light")

    def parts_read(self, port: str) -> frozenset[str]:
        # The geometry and this light's pose; the camera too when the map is fitted to the
        # view rather than to the whole scene.
        parts = {"geometry", *shadow_light_parts(self.params.light)}
        if getattr(self.params, "fit", "scene") != "scene":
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
        channel, why = shadow_channel(scene, p.light)
        if channel is None:
            raise ParameterError(f"no shadow map to render: {why}", param="light",
                                 hint="set \"casts_shadows\": true on the light (fed by a scene node, this node "
                                      "is pruned instead)")
        return {"map": render_shadow_map(scene, channel, resolution=p.resolution, cull=p.cull)}
