"""``wireframe``: every triangle edge of the scene, Bresenham lines with hidden-line removal.

The pure function :func:`render_wireframe` does the work (the line machinery lives in
:mod:`rendergraph.render.lines`); :class:`WireframePass` adapts it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..buffers import COLOR, DEPTH
from ..errors import ParameterError
from .lines import LINES, compose_lines, dilate, draw_packed, project_edges, scene_topology, to_clip
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..scene.model import Scene
from ..passes.scene import SCENE


def render_wireframe(scene: Scene, *, depth: np.ndarray | None = None, tolerance: float = 0.01, width: int = 1,
                     shape: str = "square") -> np.ndarray:
    """The scene's triangle edges as a line mask, seen from its camera.

    Args:
        scene: the scene; its camera sets view, projection and resolution.
        depth: optional ``(H, W, 1)`` linear view depth of the surfaces (the G-buffer's
            ``depth``, ``+inf`` where empty); line pixels farther than
            ``depth * (1 + tolerance)`` are hidden.  ``None`` draws every edge.
        tolerance: relative depth tolerance of the hidden-line test (fraction of the depth);
            it absorbs the up-to-0.7-pixel offset between a line pixel and the pixel centre
            where the depth was sampled, which grows with the surface's slope.
        width: line width in pixels (:func:`rendergraph.render.lines.dilate`), applied after the
            hidden-line test.
        shape: ``"square"`` or ``"disk"`` line footprint.

    Returns:
        ``(H, W) bool`` line mask.  Each undirected edge is drawn once, also where faces
        are split at seams (coincident vertices are welded per object); edges are clipped
        against the near and far planes in clip space before the divide.
    """
    cam = scene.camera
    h, w = cam.height, cam.width
    if depth is not None and depth.shape[:2] != (h, w):
        raise ParameterError(f"depth is {depth.shape[1]}x{depth.shape[0]} but the camera renders {w}x{h}",
                             param="depth", hint="feed the depth of a G-buffer rendered from the same scene")
    geo = scene.geometry()
    mask = np.zeros((h, w), dtype=bool)
    if geo.n_faces == 0:
        return mask
    edges = scene_topology(scene)["edges"]
    clip, view_depth = to_clip(geo.positions, cam.view_matrix(), cam.projection_matrix())
    seg, attr, keep = project_edges(clip, view_depth, edges, w, h)
    mask = draw_packed(seg, w, h, attr=attr, keep=keep, depth=depth, tolerance=tolerance)
    return dilate(mask, width, shape) if width > 1 else mask


@register_pass("wireframe")
class WireframePass(Pass):
    """Triangle edges as Bresenham lines (each edge once), optionally hidden behind surfaces.

    Cost: edge deduplication once per scene (cached), one projection per vertex and one
    numba loop over the visible pixels of the segments; no Python loop over edges.
    """

    scene = Input(SCENE, doc="geometry and camera")
    depth = Input(DEPTH, optional=True, default="no hidden-line removal",
                  doc="surface depth (G-buffer) for hidden-line removal")
    background = Input(COLOR, optional=True, default="background_color",
                       doc="colour image the lines are drawn over")
    lines = Output(LINES, doc="1 on line pixels, else 0")
    color = Output(COLOR, doc="lines over the background")

    source_modules = ("rendergraph.render.lines",)

    @dataclass(frozen=True)
    class Params:
        line_color: tuple[float, float, float] = param((0.0, 0.0, 0.0), range=(0.0, None),
                                                       doc="line colour, linear RGB")
        background_color: tuple[float, float, float] = param(
            (1.0, 1.0, 1.0), range=(0.0, None), doc="linear RGB behind the lines without a background input")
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
