"""``wireframe``: every triangle edge of the scene, Bresenham lines with hidden-line removal.

The pure function :func:`render_wireframe` does the work (the line machinery lives in
:mod:`rendergraph.render.lines`); :class:`WireframePass` adapts it.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from .lines import (
    dilate,
    draw_packed,
    project_edges,
    scene_topology,
    to_clip,
)
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..scene.model import Scene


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
