"""``halftone``: a G-buffer printed as dots on a rotated screen, larger where it is darker.

The math lives in :mod:`rendergraph.render.halftone`; this module only declares the pass."""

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
from ..render.halftone import halftone
from ..render.toon import DEFAULT_SHADES, DEFAULT_THRESHOLDS, check_band_params

if TYPE_CHECKING:
    from ..scene.model import Scene


@register_pass("halftone")
class HalftonePass(Pass):
    """Halftone: ink dots on a rotated screen, sized so a cell's inked area is its darkness.

    Cost: one fused pass over the pixels (numba, rows split across threads), linear in
    pixels x lights; plus, once per (cell, angle, antialias) in a process, a ~10 ms
    calibration of the radius table.
    """

    scene = Input(SCENE, reads=("lights", "camera", "window"), doc="lights, camera and its window")
    position = Input(POSITION_VIEW)
    normal = Input(NORMAL_VIEW)
    albedo = Input(ALBEDO, doc="ink base colour")
    mask = Input(MASK, optional=True, default="every pixel covered", doc="paper where 0")
    ao = Input(AO, optional=True, default="1 (unoccluded)", doc="ambient occlusion, scales the ambient lighting")
    visibility = Input(VISIBILITY_ANY, optional=True, default="1 (fully lit)",
                       doc="channel k: visibility of the k-th shadow-casting light")
    color = Output(COLOR, doc="linear colour: ink dots on paper")


    @dataclass(frozen=True)
    class Params:
        cell: float = param(8.0, range=(1.0, 512.0), doc="screen cell side in pixels (one dot per cell)")
        angle: float = param(45.0, range=(-360.0, 360.0), doc="screen angle in degrees, counter-clockwise")
        antialias: bool = param(True, doc="ramp the dot edges over one pixel, radius compensated to keep the tone")
        white: float = param(1.0, range=(0.0, None), open_range=True,
                             doc="lighting value (luminance of irradiance) printed as bare paper")
        thresholds: tuple[float, ...] = param(DEFAULT_THRESHOLDS, range=(0.0, 1.0),
                                              doc="n-1 increasing band edges of the ink colour on the tone "
                                                  "(unitless); an edge goes to the band above")
        shades: tuple[float, ...] = param(DEFAULT_SHADES, range=COLOR_RANGE,
                                          doc="n ink values multiplying the albedo (unitless), dark to bright")
        background: tuple[float, float, float] = param((1.0, 1.0, 1.0), range=COLOR_RANGE,
                                                       doc="paper colour, linear RGB, between dots and where mask is 0")

        def __post_init__(self) -> None:
            check_band_params(self, "halftone")

    @classmethod
    def apron(cls, params, frame):  # noqa: ANN001, ANN206 - see Pass.apron
        # Per pixel: the dot screen is placed by the pixel's image coordinates (the camera's
        # window origin), so a tile's dots are the whole image's.
        return 0

    def run(self, scene: Scene, position, normal, albedo, mask, ao, visibility) -> dict[str, Any]:
        p = self.params
        color = halftone(position, normal, albedo, scene.lights, scene.camera.view_matrix(), mask=mask, ao=ao,
                         visibility=visibility, cell=p.cell, angle=p.angle, antialias=p.antialias,
                         thresholds=p.thresholds, shades=p.shades, white=p.white, background=p.background,
                         origin=scene.camera.frame[:2])
        return {"color": color}
