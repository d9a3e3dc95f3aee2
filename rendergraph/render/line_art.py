"""``line_art``: the seed report's line-art style (section 6.1) in one pass.

Front faces are drawn in the background colour and the inverted hull of
:mod:`rendergraph.render.outline` in the line colour, so only the outlines show: a ring
round every silhouette and lines where one part passes in front of another, their
thickness varied smoothly by Perlin noise like a free-hand stroke.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..buffers import COLOR, DEPTH
from .lines import compose_lines
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..scene.model import Scene
from .gbuffer import render_gbuffer
from .outline import HullParams, hull_kwargs, render_outline
from ..passes.scene import SCENE


def render_line_art(scene: Scene, *, surface_depth: np.ndarray | None = None,
                    line_color: tuple[float, float, float] = (0.0, 0.0, 0.0),
                    background: tuple[float, float, float] = (1.0, 1.0, 1.0), **hull: Any) -> np.ndarray:
    """Line art of ``scene`` from its camera.

    Args:
        scene: the scene.
        surface_depth: optional ``(H, W, 1)`` linear view depth of the front faces (a
            G-buffer's ``depth``); rendered here when ``None``.
        line_color, background: linear RGB of the lines and of everything else (front faces
            and empty pixels alike).
        hull: the inverted-hull parameters of :func:`rendergraph.render.outline.render_outline`
            (``thickness``, ``units``, ``noise_amount``, ``noise_scale``, ``seed``).

    Returns:
        ``(H, W, 3) float32`` linear colour: ``line_color`` where the hull is nearer than
        the front faces (or there is no surface), ``background`` elsewhere.
    """
    if surface_depth is None:
        surface_depth = render_gbuffer(scene, outputs=("depth",))["depth"]
    mask = render_outline(scene, surface_depth=surface_depth, **hull)["mask"]
    return compose_lines(mask, line_color, background)


@register_pass("line_art")
class LineArtPass(Pass):
    """Line art: front faces in the background colour, the Perlin-varied inverted hull in the line colour.

    Cost: the outline pass's (one hull rasterization), plus one depth-only G-buffer
    rasterization when no ``depth`` is connected.
    """

    scene = Input(SCENE, doc="geometry and camera")
    depth = Input(DEPTH, optional=True, default="rendered here (front faces)",
                  doc="surface depth from a G-buffer of the same scene")
    color = Output(COLOR, doc="lines over the background colour")

    source_modules = ("rendergraph.render.outline", "rendergraph.render.gbuffer", "rendergraph.render.lines",
                      "rendergraph.render.raster.rasterize", "rendergraph.render.raster.kernels", "rendergraph.render.raster.clip",
                      "rendergraph.render.raster.gather")

    @dataclass(frozen=True)
    class Params(HullParams):
        line_color: tuple[float, float, float] = param((0.0, 0.0, 0.0), range=(0.0, None),
                                                       doc="line colour, linear RGB")
        background_color: tuple[float, float, float] = param((1.0, 1.0, 1.0), range=(0.0, None),
                                                             doc="colour of the front faces and the background, "
                                                                 "linear RGB")

    def run(self, scene: Scene, depth) -> dict[str, Any]:
        p = self.params
        return {"color": render_line_art(scene, surface_depth=depth, line_color=p.line_color,
                                         background=p.background_color, **hull_kwargs(p))}
