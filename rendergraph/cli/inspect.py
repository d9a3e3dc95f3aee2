"""Per-channel statistics of an EXR image and their text table, for ``rendergraph inspect``.

Pure functions: :func:`channel_stats` takes an :class:`~rendergraph.exr.ExrImage` (from
:func:`~rendergraph.exr.read_exr`), :func:`format_stats` returns the text to print, and
:func:`format_file` the whole report of a (possibly multi-part) file: its layers, per part,
then each part's statistics and attributes.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import numpy as np

from ..cryptomatte import decode_matte, find_layers
from ..errors import ExrError, RenderGraphError
from ..exr import ExrImage
from ..stats import ChannelStats, stats_of

__all__ = ["ChannelStats", "channel_stats", "format_file", "format_stats", "layers", "matte_of"]


def channel_stats(image: ExrImage) -> list[ChannelStats]:
    """One :class:`ChannelStats` per channel of ``image``, in the image's channel order."""
    return [stats_of(name, array) for name, array in image.channels.items()]


def format_stats(stats: Sequence[ChannelStats], path: str | os.PathLike[str],
                 header: Mapping[str, object]) -> str:
    """A readable table of ``stats``, then the custom header attributes, one per line.

    Example::

        render.exr: 480x640 (H x W), 2 channels
        channel  dtype    min      max  mean     nan  +inf  -inf
        depth.Z  float32  1.00017  9.5  5.25017  0    12    0
        id       int32    -1       7    2.99997  0    0     0
        header:
          camera = 'persp'
          spp = 16
    """
    shapes = sorted({s.shape for s in stats})
    size = ", ".join(f"{h}x{w}" for h, w in shapes) if shapes else "no pixels"
    lines = [f"{os.fspath(path)}: {size} (H x W), {len(stats)} channel{'s' if len(stats) != 1 else ''}"]
    rows = [["channel", "dtype", "min", "max", "mean", "nan", "+inf", "-inf"]]
    for s in stats:
        rows.append([s.name, str(s.dtype), _number(s.min, s.dtype), _number(s.max, s.dtype),
                     _number(s.mean, None), str(s.nan), str(s.posinf), str(s.neginf)])
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines += ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows]
    if header:
        lines.append("header:")
        lines += [f"  {key} = {_attribute(value)}" for key, value in sorted(header.items())]
    else:
        lines.append("header: (no custom attributes)")
    return "\n".join(lines)


def _number(value: float | None, dtype: np.dtype | None) -> str:
    if value is None:
        return "-"
    if dtype is not None and dtype.kind in "ui":
        return str(int(value))
    return f"{value:.6g}"


def _attribute(value: object) -> str:
    if isinstance(value, str):
        return repr(value) if len(value) <= 200 else repr(value[:200]) + f"... ({len(value)} characters)"
    if isinstance(value, float):
        return f"{value:.9g}"
    return repr(value)


def layers(image: ExrImage) -> dict[str, list[str]]:
    """``{layer: [channel suffixes]}``: channels grouped by the name before their last dot
    (``gb.normal.X`` is channel ``X`` of layer ``gb.normal``; a bare ``R`` is in layer ``""``)."""
    out: dict[str, list[str]] = {}
    for name in image.channels:
        layer, _, suffix = name.rpartition(".")
        out.setdefault(layer, []).append(suffix)
    return out


def format_file(parts: Sequence[ExrImage], path: str | os.PathLike[str]) -> str:
    """The report ``rendergraph inspect`` prints: for a multi-part file first the list of every
    part's layers, then per part the :func:`format_stats` table, its standard camera
    attributes and its Cryptomatte layers (with their manifests' names)."""
    lines = []
    if len(parts) > 1:
        lines.append(f"{os.fspath(path)}: {len(parts)} parts")
        for part in parts:
            lines.append(f"part '{part.name}' ({part.shape[0]}x{part.shape[1]}):")
            lines += [f"  {layer or '(top level)'}: {' '.join(chans)}" for layer, chans in layers(part).items()]
        lines.append("")
    for i, part in enumerate(parts):
        where = f"{os.fspath(path)} part '{part.name}'" if len(parts) > 1 else os.fspath(path)
        lines.append(format_stats(channel_stats(part), where, part.header))
        standard = {k: v for k, v in part.attributes.items() if not k.startswith("cryptomatte/")}
        if standard:
            lines.append("attributes:")
            lines += [f"  {key} = {_standard(value)}" for key, value in sorted(standard.items())]
        try:
            found = find_layers(part.attributes, file=os.fspath(path))
        except ExrError as exc:  # a report of a damaged file still shows what can be shown
            lines.append(f"cryptomatte: {exc.message}")
            found = {}
        for typename, names in found.items():
            shown = ", ".join(list(names)[:20]) + (f", ... ({len(names)} names)" if len(names) > 20 else "")
            lines.append(f"cryptomatte: {typename} ({len(names)} names: {shown})")
        if i + 1 < len(parts):
            lines.append("")
    return "\n".join(lines)


def _standard(value: object) -> str:
    a = np.asarray(value) if isinstance(value, np.ndarray) else None
    if a is not None and a.ndim == 2:
        return "[" + "; ".join(" ".join(f"{x:.6g}" for x in row) for row in a) + "]"
    if a is not None:
        return "(" + ", ".join(f"{x:.6g}" for x in a.ravel()) + ")"
    return _attribute(value)


def matte_of(parts: Sequence[ExrImage], name: str, path: str | os.PathLike[str]) -> np.ndarray:
    """``(H, W) uint8`` picture of the Cryptomatte matte of ``name``: its coverage times 255,
    from the first part whose Cryptomatte manifest lists the name."""
    known = []
    for part in parts:
        for typename, names in find_layers(part.attributes, file=os.fspath(path)).items():
            known += list(names)
            if name in names:
                try:
                    cover = decode_matte(part.channels, typename, name)
                except KeyError:
                    raise ExrError(f"its header names Cryptomatte layer '{typename}', but the file has no "
                                   f"'{typename}00' channels", file=os.fspath(path),
                                   hint="the file was edited; write it again") from None
                if not np.isfinite(cover).all():
                    raise ExrError(f"the coverage channels of Cryptomatte layer '{typename}' hold NaN or "
                                   "infinite values", file=os.fspath(path), hint="the file was edited; write it again")
                return np.round(np.clip(cover, 0.0, 1.0) * 255.0).astype(np.uint8)
    raise RenderGraphError(f"no Cryptomatte layer of {os.fspath(path)} lists '{name}'",
                           hint=f"its names are: {', '.join(known)}" if known else
                           "the file has no Cryptomatte layer; dump a cryptomatte node")
