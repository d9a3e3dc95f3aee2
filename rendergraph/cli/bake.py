"""Bake a normal-map image from a mesh or scene: depth buffer -> ``depth_to_normal`` -> PNG.

The seed report's section 7 in one call.  The scene is rendered from its own camera (a bare
mesh file is framed automatically), only its linear depth is rasterized, and
:func:`rendergraph.render.depth_to_normal.depth_to_normal` turns that into view-space
normals, written as an 8-bit RGB image with the usual encoding ``rgb = 0.5 + 0.5 n``
(x right = red, y up = green, toward the eye = blue).  Empty pixels are black ``(0, 0, 0)``,
which no unit normal facing the eye encodes to (its blue is at least 128).

    from rendergraph.cli.bake import bake_normal_map
    bake_normal_map("builtin:teapot", "teapot_normals.png", 512)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from rendergraph.errors import ParameterError

__all__ = ["bake_normal_map", "encode_normal_map"]


def encode_normal_map(normal: NDArray) -> NDArray[np.uint8]:
    """``(H, W, 3)`` unit normals (0 where empty) -> ``(H, W, 3) uint8`` ``round(255 (0.5 + 0.5 n))``.

    Empty pixels are black.
    """
    n = np.asarray(normal, dtype=np.float64)
    covered = np.any(n != 0.0, axis=-1, keepdims=True)
    rgb = np.clip(np.round(255.0 * (0.5 + 0.5 * n)), 0, 255)
    return np.where(covered, rgb, 0).astype(np.uint8)


def _depth_preview(depth: NDArray) -> NDArray[np.uint8]:
    """The seed's depth map: near = white, far = dark, linear between the covered extremes; empty black."""
    d = depth[..., 0].astype(np.float64)
    covered = np.isfinite(d)
    out = np.zeros(d.shape, dtype=np.uint8)
    if covered.any():
        lo, hi = float(d[covered].min()), float(d[covered].max())
        span = hi - lo if hi > lo else 1.0
        out[covered] = np.round(255.0 - 223.0 * (d[covered] - lo) / span).astype(np.uint8)
    return out


def bake_normal_map(scene_source: str | Path, out_png: str | Path, resolution: int | tuple[int, int] | None = None,
                    *, mode: str = "one_sided", depth_png: str | Path | None = None) -> dict[str, NDArray]:
    """Render ``scene_source``'s depth, reconstruct normals from it and write them as a PNG.

    Args:
        scene_source: anything :func:`rendergraph.scene.load_scene` reads: a scene ``.json``, a
            mesh file (``.obj``, ``.ply``, ``.stl``, ``.off``), ``.gltf``/``.glb`` or ``builtin:NAME``.
        out_png: where to write the normal map (directories are created).
        resolution: image width in pixels (the height keeps the camera's aspect ratio), or
            ``(width, height)``; ``None`` keeps the scene's resolution.  Each in [1, 16384].
        mode: ``depth_to_normal`` mode: ``"central"``, ``"one_sided"`` or ``"sobel"``.
        depth_png: also write the depth map (near white, far dark) here.

    Returns:
        ``{"depth": (H, W, 1) float32, "normal": (H, W, 3) float32 view space, "image": (H, W, 3) uint8}``.

    Raises:
        SceneError: the scene cannot be loaded.
        ParameterError: a bad resolution or mode.
    """
    from rendergraph.imageio import write_png
    from rendergraph.render.depth_to_normal import MODES, depth_to_normal
    from rendergraph.render.gbuffer import render_gbuffer
    from rendergraph.scene import load_scene

    if mode not in MODES:
        raise ParameterError(f"mode must be one of {', '.join(MODES)}, got {mode!r}", param="mode")
    scene = load_scene(scene_source)
    cam = scene.camera
    if resolution is not None:
        if isinstance(resolution, (int, np.integer)) and not isinstance(resolution, bool):
            width = int(resolution)
            height = max(1, round(width * cam.height / cam.width))
        elif isinstance(resolution, (tuple, list)) and len(resolution) == 2:
            width, height = (int(v) for v in resolution)
        else:
            raise ParameterError(f"resolution must be a width or (width, height), got {resolution!r}",
                                 param="resolution")
        if not (1 <= width <= 16384 and 1 <= height <= 16384):
            raise ParameterError(f"resolution must be in [1, 16384] per side, got {width}x{height}",
                                 param="resolution")
        scene = scene.with_resolution(width, height)
    depth = render_gbuffer(scene, outputs=["depth"])["depth"]
    normal = depth_to_normal(depth, scene.camera.projection_matrix(), mode=mode)
    image = encode_normal_map(normal)
    write_png(out_png, image)
    if depth_png is not None:
        write_png(depth_png, _depth_preview(depth))
    return {"depth": depth, "normal": normal, "image": image}
