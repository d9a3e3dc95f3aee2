"""``wireframe``: every triangle edge of the scene, Bresenham lines with hidden-line removal.

The math lives in :mod:`rendergraph.render.wireframe`; this module only declares the pass."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TYPE_CHECKING, ClassVar

import numpy as np

from ..buffers import COLOR, COLOR_RANGE, DEPTH, LINES, SCENE
from ..errors import ParameterError
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render.lines import compose_lines
from ..render.wireframe import render_wireframe

if TYPE_CHECKING:
    from ..scene.model import Scene


@register_pass("wireframe")
class WireframePass(Pass):
    """Triangle edges as Bresenham lines (each edge once), optionally hidden behind surfaces.

    Cost: edge deduplication once per scene (cached), one projection per vertex and one
    numba loop over the visible pixels of the segments; no Python loop over edges.
    """

    #: Memory estimate (benchmarks/memory_estimate.py): line coverage temporaries; measured up to 2.5.
    working_bytes_per_pixel: ClassVar[float] = 8.0

    scene = Input(SCENE, reads=("geometry", "camera"), doc="geometry and camera")
    depth = Input(DEPTH, optional=True, default="no hidden-line removal",
                  doc="surface depth (G-buffer) for hidden-line removal")
    background = Input(COLOR, optional=True, default="background_color",
                       doc="colour image the lines are drawn over")
    lines = Output(LINES, doc="1 on line pixels, else 0")
    color = Output(COLOR, doc="lines over the background")


    @dataclass(frozen=True)
    class Params:
        line_color: tuple[float, float, float] = param((0.0, 0.0, 0.0), range=COLOR_RANGE,
                                                       doc="line colour, linear RGB")
        background_color: tuple[float, float, float] = param(
            (1.0, 1.0, 1.0), range=COLOR_RANGE, doc="linear RGB behind the lines without a background input")
        width: int = param(1, range=(1, 8), doc="line width in pixels")
        footprint: str = param("square", choices=("square", "disk"), doc="shape of a line pixel when width > 1")
        depth_tolerance: float = param(0.01, range=(0.0, 1.0),
                                       doc="hidden-line depth tolerance, fraction of the view depth")

    def run(self, scene: Scene, depth, background) -> dict[str, Any]:
        p = self.params
        mask = render_wireframe(scene, depth=depth, tolerance=p.depth_tolerance, width=p.width, shape=p.footprint)
        out: dict[str, Any] = {}
        if "lines" in self.demanded:
            out["lines"] = mask[..., None].astype(np.float32)
        if "color" in self.demanded:
            if background is not None and background.shape[:2] != mask.shape:
                raise ParameterError(f"background is {background.shape[1]}x{background.shape[0]} but the camera "
                                     f"renders {mask.shape[1]}x{mask.shape[0]}", param="background")
            out["color"] = compose_lines(mask, p.line_color, p.background_color if background is None else background)
        return out
