"""``line_art``: the seed report's line-art style (section 6.1) in one pass.

Front faces are drawn in the background colour and the inverted hull of
:mod:`rendergraph.render.outline` in the line colour, so only the outlines show: a ring
round every silhouette and lines where one part passes in front of another, their
thickness varied smoothly by Perlin noise like a free-hand stroke.
"""

from __future__ import annotations

from typing import Any, TYPE_CHECKING


from .gbuffer import render_gbuffer
from .lines import compose_lines
from .outline import render_outline

if TYPE_CHECKING:
    from ..scene.model import Scene
    import numpy as np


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
