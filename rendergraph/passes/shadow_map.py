"""``shadow_map``: the scene's depth seen from one shadow-casting light (a ``shadow_map`` resource).

The math lives in :mod:`rendergraph.render.shadow_map` (:func:`~rendergraph.render.shadow_map.render_shadow_map`
and the projection fits); this module is the pass that adapts it to the graph.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TYPE_CHECKING

from ..buffers import SCENE, SHADOW_MAP
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render.shadow_map import render_shadow_map

if TYPE_CHECKING:
    from ..scene.model import Scene


@register_pass("shadow_map")
class ShadowMapPass(Pass):
    """Light-space linear depth of every object, from the ``light``-th shadow-casting light.

    Directional lights: orthographic, fitted to the light-space bounds of the scene; point
    lights: one perspective frustum toward the scene's centre enclosing it (fov at most 150
    degrees; no cube map); spot lights: one perspective frustum along the spot's axis, no
    wider than its cone.  Cost: one rasterization at ``resolution x resolution`` (numba).
    """

    scene = Input(SCENE, doc="the geometry that casts shadows and the light")
    map = Output(SHADOW_MAP, doc="depth (R, R) float32, +inf where empty, with the light's view and projection")


    @dataclass(frozen=True)
    class Params:
        light: int = param(0, range=(0, 255), doc="index among the scene's shadow-casting lights (phong's channel)")
        resolution: int = param(2048, range=(64, 8192), doc="texels per side of the square map")
        # Every triangle casts, whatever its winding: single-sided geometry (a ground plane,
        # a card, an open mesh) would cast nothing from its culled side.
        cull: str = param("none", choices=("none", "back", "front"),
                          doc="faces not drawn into the map, seen from the light")

    def run(self, scene: Scene) -> dict[str, Any]:
        p = self.params
        return {"map": render_shadow_map(scene, p.light, resolution=p.resolution, cull=p.cull)}
