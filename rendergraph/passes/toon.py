"""``toon``: cel shading of a G-buffer -- each light's ``N.L`` quantized to a few flat bands.

The math lives in :mod:`rendergraph.render.toon`; this module only declares the pass."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TYPE_CHECKING

from ..buffers import (
    ALBEDO,
    AO,
    COLOR,
    COLOR_RANGE,
    MASK,
    NORMAL_VIEW,
    POSITION_VIEW,
    SCENE,
    VISIBILITY_ANY,
)
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render.toon import (
    DEFAULT_SHADES,
    DEFAULT_THRESHOLDS,
    check_band_params,
    shade_toon,
)

if TYPE_CHECKING:
    from ..scene.model import Scene


@register_pass("toon")
class ToonPass(Pass):
    """Cel shading: each light's ``N.L`` (times its visibility) quantized to flat bands.

    Cost: one fused pass over the pixels (numba, rows split across threads), linear in
    pixels x lights x bands.
    """

    scene = Input(SCENE, reads=("lights", "camera"), doc="lights and camera")
    position = Input(POSITION_VIEW)
    normal = Input(NORMAL_VIEW)
    albedo = Input(ALBEDO, doc="base colour; also reflects the ambient light")
    mask = Input(MASK, optional=True, default="every pixel covered", doc="background where 0")
    ao = Input(AO, optional=True, default="1 (no AO term)", doc="ambient occlusion, banded like N.L")
    visibility = Input(VISIBILITY_ANY, optional=True, default="1 (fully lit)",
                       doc="channel k: visibility of the k-th shadow-casting light")
    color = Output(COLOR, doc="linear radiance, flat bands")


    @dataclass(frozen=True)
    class Params:
        thresholds: tuple[float, ...] = param(DEFAULT_THRESHOLDS, range=(0.0, 1.0),
                                              doc="n-1 increasing band edges on max(N.L,0)*visibility "
                                                  "(unitless); a value on an edge goes to the band above")
        shades: tuple[float, ...] = param(DEFAULT_SHADES, range=COLOR_RANGE,
                                          doc="n band values multiplying albedo*radiance (unitless), dark to bright")
        quantize_ao: bool = param(True, doc="band the AO with the same table before it scales the ambient term")
        background: tuple[float, float, float] = param((0.0, 0.0, 0.0), range=COLOR_RANGE,
                                                       doc="linear RGB where mask is 0")

        def __post_init__(self) -> None:
            check_band_params(self, "toon")

    @classmethod
    def apron(cls, params, frame):  # noqa: ANN001, ANN206 - see Pass.apron
        # Per pixel: banded shading reads the pixel's own G-buffer texels.
        return 0

    def run(self, scene: Scene, position, normal, albedo, mask, ao, visibility) -> dict[str, Any]:
        p = self.params
        color = shade_toon(position, normal, albedo, scene.lights, scene.camera.view_matrix(), mask=mask, ao=ao,
                           visibility=visibility, thresholds=p.thresholds, shades=p.shades,
                           quantize_ao=p.quantize_ao, background=p.background)
        return {"color": color}
