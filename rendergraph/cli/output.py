"""Writing a requested output to an image file (``rendergraph run -o``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..buffers import BufferSpec, TypeSpec
from ..errors import RenderGraphError


def save_output(value: Any, spec: TypeSpec, path: str | Path, *, exposure: float = 0.0, where: str = "") -> None:
    """Write a buffer to ``path``.

    * ``.exr``: the buffer's channels as they are (linear colour stays linear).
    * ``.png``: ``uint8`` sRGB buffers as they are; linear ``color`` / ``albedo`` buffers are
      encoded to sRGB with ``exposure`` stops; other float buffers (depth, AO, normals...)
      are written as a normalized preview of their finite values.
    """
    from ..dump import buffer_channels
    from ..exr import write_exr
    from ..imageio import encode_srgb8, preview_channel, write_png

    p = Path(path)
    if not isinstance(spec, BufferSpec):
        raise RenderGraphError(f"{where or 'the output'} is a {spec.describe()}, not an image", file=str(p),
                               hint="request an image output with --output NODE.PORT")
    if p.suffix.lower() == ".exr":
        write_exr(p, buffer_channels("image" if spec.semantic in ("color", "srgb") else spec.semantic, spec, value),
                  half=[] if spec.dtype != "float16" else list(spec.channel_names(spec.semantic)))
        return
    if p.suffix.lower() != ".png":
        raise RenderGraphError(f"cannot write {p.suffix or 'a file without extension'}", file=str(p),
                               hint="use .png or .exr")
    if value.dtype == np.uint8:
        img = value
    elif spec.semantic in ("color", "albedo", "specular") and value.shape[2] in (3, 4):
        img = encode_srgb8(value, exposure)
    elif value.shape[2] == 3 and spec.semantic in ("normal",):
        img = np.round(np.clip(value * 0.5 + 0.5, 0.0, 1.0) * 255.0).astype(np.uint8)
    else:
        img = np.stack([preview_channel(value[..., c].astype(np.float64)) for c in range(min(value.shape[2], 3))],
                       axis=-1)
        if img.shape[2] == 2:
            img = np.concatenate([img, np.zeros_like(img[..., :1])], axis=-1)
    write_png(p, img)
