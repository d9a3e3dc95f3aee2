"""``outline``: the inverted hull -- back faces pushed out along smoothed normals, Perlin-noise thickness.

The math lives in :mod:`rendergraph.render.outline`; this module only declares the pass."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TYPE_CHECKING, ClassVar

import numpy as np

from ..buffers import COLOR, COLOR_RANGE, DEPTH, LINES, SCENE
from ..errors import ParameterError
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render.lines import compose_lines
from ..render.outline import HullParams, hull_kwargs, render_outline

if TYPE_CHECKING:
    from ..scene.model import Scene


@register_pass("outline")
class OutlinePass(Pass):
    """Inverted-hull outlines: back faces pushed out along smoothed normals, Perlin-varied thickness.

    Cost: the welding and noise once per scene and parameters (cached), one push per
    vertex, one rasterization of the hull (back faces only) and one depth interpolation.
    """

    #: Memory estimate (benchmarks/memory_estimate.py): the hull's raster state; measured up to 36 (at 2048x2048).
    working_bytes_per_pixel: ClassVar[float] = 48.0

    scene = Input(SCENE, reads=("geometry", "camera"), doc="geometry and camera")
    surface_depth = Input(DEPTH, optional=True, default="no surfaces: the whole hull shows",
                          doc="surface depth (G-buffer); hull pixels show where nearer than it")
    background = Input(COLOR, optional=True, default="background_color",
                       doc="colour image the lines are drawn over (e.g. toon shading)")
    mask = Output(LINES, doc="1 where the hull shows (after the depth test when depth is given)")
    depth = Output(DEPTH, doc="linear view depth of the hull's back faces; +inf where empty")
    color = Output(COLOR, doc="line colour where mask, else the background")


    @dataclass(frozen=True)
    class Params(HullParams):
        line_color: tuple[float, float, float] = param((0.0, 0.0, 0.0), range=COLOR_RANGE,
                                                       doc="outline colour, linear RGB")
        background_color: tuple[float, float, float] = param(
            (1.0, 1.0, 1.0), range=COLOR_RANGE, doc="linear RGB behind the lines without a background input")

    def run(self, scene: Scene, surface_depth, background) -> dict[str, Any]:
        p = self.params
        res = render_outline(scene, surface_depth=surface_depth, **hull_kwargs(p))
        out: dict[str, Any] = {}
        if "mask" in self.demanded:
            out["mask"] = res["mask"][..., None].astype(np.float32)
        if "depth" in self.demanded:
            out["depth"] = res["depth"]
        if "color" in self.demanded:
            if background is not None and background.shape[:2] != res["mask"].shape:
                raise ParameterError("background and camera resolutions differ", param="background")
            out["color"] = compose_lines(res["mask"], p.line_color, p.background_color if background is None
                                         else background)
        return out
