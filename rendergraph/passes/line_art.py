"""``line_art``: the seed report's line-art style (section 6.1) in one pass.

The math lives in :mod:`rendergraph.render.line_art`; this module only declares the pass."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TYPE_CHECKING, ClassVar

from ..buffers import COLOR, COLOR_RANGE, DEPTH, SCENE
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render.line_art import render_line_art
from ..render.outline import HullParams, hull_kwargs

if TYPE_CHECKING:
    from ..scene.model import Scene


@register_pass("line_art")
class LineArtPass(Pass):
    """Line art: front faces in the background colour, the Perlin-varied inverted hull in the line colour.

    Cost: the outline pass's (one hull rasterization), plus one depth-only G-buffer
    rasterization when no ``depth`` is connected.
    """

    #: Memory estimate (benchmarks/memory_estimate.py): its own depth raster and edge buffers; measured up to 30.
    working_bytes_per_pixel: ClassVar[float] = 40.0

    scene = Input(SCENE, reads=("geometry", "camera"), doc="geometry and camera")
    depth = Input(DEPTH, optional=True, default="rendered here (front faces)",
                  doc="surface depth from a G-buffer of the same scene")
    color = Output(COLOR, doc="lines over the background colour")


    @dataclass(frozen=True)
    class Params(HullParams):
        line_color: tuple[float, float, float] = param((0.0, 0.0, 0.0), range=COLOR_RANGE,
                                                       doc="line colour, linear RGB")
        background_color: tuple[float, float, float] = param((1.0, 1.0, 1.0), range=COLOR_RANGE,
                                                             doc="colour of the front faces and the background, "
                                                                 "linear RGB")

    def run(self, scene: Scene, depth) -> dict[str, Any]:
        p = self.params
        return {"color": render_line_art(scene, surface_depth=depth, line_color=p.line_color,
                                         background=p.background_color, **hull_kwargs(p))}
