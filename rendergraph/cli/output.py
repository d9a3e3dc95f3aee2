"""Writing a requested output to an image file (``rendergraph run -o``)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..buffers import BufferSpec, TypeSpec
from ..dump import encode_port
from ..errors import RenderGraphError
from ..exr import write_exr
from ..graph import Graph, PortRef
from ..imageio import write_png
from ..preview import display_image
from ..registry import get_pass

#: Meanings written as top-level ``R, G, B(, A)`` in an EXR that holds one image, so a
#: viewer shows it without channel mapping.
COLOUR_SEMANTICS = ("color", "albedo", "specular")


def linear_source(graph: Graph, ref: PortRef | str) -> PortRef | None:
    """For an 8-bit sRGB output, the linear colour it was encoded from: the producing node's
    single ``color`` input (the tonemap's); ``None`` when the output is not sRGB or the
    producer has no single such input."""
    ref = PortRef.parse(ref)
    node = graph.nodes.get(ref.node)
    if node is None:
        return None
    try:
        cls = get_pass(node.pass_name)
    except Exception:  # noqa: BLE001 - an unknown pass is reported by the compiler, not here
        return None
    out = cls.outputs.get(ref.port)
    if out is None or not isinstance(out.spec, BufferSpec) or out.spec.semantic != "srgb":
        return None
    colour_inputs = [name for name, inp in cls.inputs.items()
                     if isinstance(inp.spec, BufferSpec) and inp.spec.semantic == "color" and name in node.inputs]
    return node.inputs[colour_inputs[0]] if len(colour_inputs) == 1 else None


def exr_companions(graph: Graph, requested: Sequence[PortRef | str]) -> list[PortRef]:
    """Extra outputs to request so ``-o x.exr`` of the first requested output can be written
    (the linear colour behind an sRGB output); empty when none is needed."""
    if not requested:
        return []
    src = linear_source(graph, requested[0])
    return [src] if src is not None else []


def save_output(value: Any, spec: TypeSpec, path: str | Path, *, exposure: float = 0.0, where: str = "",
                linear: tuple[Any, TypeSpec, str] | None = None) -> None:
    """Write a buffer to ``path``.

    * ``.exr``: one image, float32.  Colour (``color``, ``albedo``, ``specular``) as top-level
      ``R, G, B(, A)``; any other buffer as ``<semantic>.<suffix>`` (``depth.Z``), ids as
      floats holding the exact integers.  An 8-bit sRGB output is written as the linear
      colour it came from, given as ``linear = (value, spec, "node.port")``; without it the
      call refuses, never writing 8-bit colour to an EXR.  The ``rendergraph/ports`` header
      records the port (named after its meaning: ``color``, ``depth`` ...) with its type, so
      the ``exr`` pass reads it back exactly.
    * ``.png``: the buffer's picture (:func:`rendergraph.preview.display_image`): ``uint8``
      sRGB buffers as they are; linear colour encoded to sRGB with ``exposure`` stops;
      normals as RGB, AO and masks over ``[0, 1]``, ids as distinct colours, other buffers
      (depth, positions...) normalised to their finite values.
    """
    p = Path(path)
    if not isinstance(spec, BufferSpec):
        raise RenderGraphError(f"{where or 'the output'} is a {spec.describe()}, not an image", file=str(p),
                               hint="request an image output with --output NODE.PORT")
    if p.suffix.lower() == ".exr":
        note = {}
        if spec.semantic == "srgb":
            if linear is None:
                raise RenderGraphError(
                    f"{where or 'the output'} is 8-bit display sRGB, and an EXR holds linear float colour",
                    file=str(p), hint="request the linear colour it was encoded from with --output NODE.PORT "
                                      "(e.g. lit.color), or write a .png")
            value, spec, source = linear
            note = {"linear_of": where, "source": source}
        _write_single_exr(p, value, spec, note)
        return
    if p.suffix.lower() != ".png":
        raise RenderGraphError(f"cannot write {p.suffix or 'a file without extension'}", file=str(p),
                               hint="use .png or .exr")
    img = display_image(value, spec, exposure=exposure)
    write_png(p, img)


def _write_single_exr(path: Path, value: np.ndarray, spec: BufferSpec, note: dict[str, str]) -> None:
    port = spec.semantic
    layer = encode_port("", port, spec, value, precision="float", where=f"output '{port}'")
    assert layer is not None
    channels = layer.channels
    if spec.semantic in COLOUR_SEMANTICS and spec.channels in (3, 4):
        channels = {name.removeprefix(f"{port}."): array for name, array in channels.items()}
        layer.info["channels"] = list(channels)
    header = {"ports": json.dumps({port: layer.info}, sort_keys=True), **note}
    write_exr(path, channels, header=header, half=[])
