"""``shadow``: deferred shadow-map visibility of one light for every G-buffer pixel.

The math lives in :mod:`rendergraph.render.shadow`; this module only declares the pass."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TYPE_CHECKING

from ..buffers import MASK, NORMAL_VIEW, POSITION_VIEW, SCENE, SHADOW_MAP, VISIBILITY
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render.shadow import PCF_SIZES, shadow_visibility

if TYPE_CHECKING:
    from ..render.shadow_map import ShadowMap
    from ..scene.model import Scene


@register_pass("shadow")
class ShadowPass(Pass):
    """Shadow-map visibility of one light per G-buffer pixel (hard or PCF), biases in texels.

    Swap it for ``raytraced_shadow`` (the ground truth, same output) by renaming the pass,
    dropping the ``shadow_map`` input and these parameters, and giving ``raytraced_shadow`` the
    ``light`` the map was made for.  Cost: one pass over the pixels (numba, rows split across
    threads), ``pcf**2`` texel reads each.
    """

    scene = Input(SCENE, reads=("camera",), doc="the camera that made the G-buffer")
    shadow_map = Input(SHADOW_MAP, doc="the light's depth map (shadow_map pass)")
    position = Input(POSITION_VIEW)
    normal = Input(NORMAL_VIEW)
    mask = Input(MASK, optional=True, default="pixels with a zero normal are empty", doc="1 where covered")
    visibility = Output(VISIBILITY, doc="1 = lit, 0 = shadowed; 1 where empty or outside the light's frustum")


    @dataclass(frozen=True)
    class Params:
        bias: float = param(1.0, range=(0.0, 1000.0), doc="constant depth bias, in shadow-map texels")
        slope_bias: float = param(1.0, range=(0.0, 1000.0), doc="depth bias per unit tan(theta), in texels")
        normal_offset: float = param(0.0, range=(0.0, 1000.0),
                                     doc="move receivers along their normal first, in texels")
        pcf: int = param(3, choices=PCF_SIZES, doc="PCF kernel side in texels (1 = hard shadow)")
        receiver_plane: bool = param(True, doc="compare texels with the receiver's tangent plane along their ray")

    @classmethod
    def apron(cls, params, frame):  # noqa: ANN001, ANN206 - see Pass.apron
        # Per pixel: each pixel looks up the shadow map at its own surface point.
        return 0

    def run(self, scene: Scene, shadow_map: ShadowMap, position, normal, mask) -> dict[str, Any]:
        p = self.params
        vis = shadow_visibility(position, normal, shadow_map, scene.camera.view_matrix(), mask=mask, bias=p.bias,
                                slope_bias=p.slope_bias, normal_offset=p.normal_offset, pcf=p.pcf,
                                receiver_plane=p.receiver_plane)
        return {"visibility": vis}
