"""The triangle scan converter every raster pass shares.

``rasterize(clip, faces, width, height, cull=...)`` turns a clip-space triangle list into
per-pixel :class:`Fragments` (nearest face id, perspective-correct barycentrics, NDC
depth, optional overdraw); ``rasterize_depth`` keeps only the nearest linear depth (shadow
maps); ``interpolate`` gathers any per-vertex attribute through the fragments.
See ``docs/rasterizer.md``.
"""

from __future__ import annotations

from .kernels import SUBPIXEL_BITS
from .rasterize import MAX_SIZE, Fragments, interpolate, rasterize, rasterize_depth

__all__ = ["Fragments", "MAX_SIZE", "SUBPIXEL_BITS", "interpolate", "rasterize", "rasterize_depth"]
