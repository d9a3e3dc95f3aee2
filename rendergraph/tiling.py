"""Rendering a frame in screen tiles, so its memory is bounded by a tile's, not the frame's.

A supersampled frame holds every buffer at ``factor**2`` times the display's pixels until
a resolve filters them down: at supersample 16 and 512 x 512 that is 8192 x 8192 samples
per buffer, gigabytes for a G-buffer.  When the up-front estimate (:mod:`rendergraph.estimate`)
says a run will not fit its budget, the executor renders the part of the graph from the
windowed source (the ``scene`` node) up to and including the resolves once per screen tile,
each over the tile and the *apron* its passes read around it, keeps the tile's part of each
resolved (display-size) output, assembles them, and runs the nodes after the resolves once
on the assembled buffers.  This module knows nothing of rendering; it works from what the
passes declare:

* a source pass names the parameter that renders only a window of its frame
  (``windows_frame = "window"``: the scene's camera then renders pixels ``(x0, y0, w, h)``
  of the whole image, each exactly as in the whole image);
* a resolving pass names its factor parameter (``resolves_supersample``), as the plan
  warnings already use;
* every pass between them says how far it reads around a pixel
  (:meth:`Pass.apron <rendergraph.passdef.Pass.apron>`; ``None``: it cannot say, and the run is
  not tiled).

**Why tiles come out identical.**  A pass whose output at a pixel depends only on its inputs
within ``r`` pixels (and on the pixel's image coordinates) computes, on a window, the crop of
the whole image's output everywhere except within ``r`` of a window edge that is not an
image edge.  Along a chain of passes those margins add up, so the window is the tile grown
by the largest sum of aprons on any path from the source to a resolve (rounded up to a
whole number of samples per display pixel, so windows stay aligned with the resolve's
blocks), and clipped to the image.  The tile's pixels are then exact, and so is the
assembled frame: tiled and untiled runs give the same bits (``tests/test_tiling.py``).
Since they do, the assembled outputs are cached under the untiled keys.  What is not a frame
buffer (a shadow map fitted to the whole view: it reads the scene's ``camera`` part, which
leaves out the window) keys alike in every tile, and the executor rendering the tiles keeps
it from one tile to the next, so it is rendered once per run.

**When the run is not tiled** (:class:`TileRegion` cannot be formed; the reason is kept in the
run's ``tiling`` record and, when the frame does not fit either, appended to the memory
estimate's refusal): no source can render a window; nothing resolves the samples; a node
between them declares no apron; a node between them reads a buffer not rendered per tile;
an output of a node between them is read after the resolve, requested, or dumped.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .buffers import BufferSpec
from .graph import PortRef

if TYPE_CHECKING:
    from .compile import Plan

__all__ = ["TileRegion", "Tile", "TilingRecord", "find_region", "tile_grid", "assemble"]

Window = tuple[int, int, int, int]


@dataclass(frozen=True)
class TileRegion:
    """The part of a plan rendered per tile.

    Attributes:
        source: the windowed source node; ``param``: its window parameter.
        nodes: the nodes run per tile (the resolves included), in schedule order.
        resolves: the resolving nodes, whose outputs are assembled.
        outputs: the resolves' outputs to assemble.
        factor: samples per display pixel along each axis (the resolves' factor).
        apron: samples the window reaches beyond a tile, a multiple of ``factor``.
        frame: ``(H, W)`` of the source's whole frame, in samples.
    """

    source: str
    param: str
    nodes: tuple[str, ...]
    resolves: tuple[str, ...]
    outputs: tuple[PortRef, ...]
    factor: int
    apron: int
    frame: tuple[int, int]


@dataclass(frozen=True)
class Tile:
    """One screen tile: ``keep`` the display pixels it gives ``(x0, y0, w, h)``, ``window`` the
    samples it renders (``keep`` times the factor, grown by the apron, clipped to the image),
    ``crop`` where ``keep`` lies in the window's resolved output ``(x0, y0)``."""

    keep: Window
    window: Window
    crop: tuple[int, int]


@dataclass
class TilingRecord:
    """How a run was (or was not) tiled, for its result and report.

    Attributes:
        tiled: whether the run was rendered in tiles.
        reason: why it was not (or ``""``), or why it was.
        tiles: how many tiles; ``tile_size``: their side in display pixels; ``apron``: in samples.
        estimate_bytes: the untiled estimate; ``tile_estimate_bytes``: one tile's.
    """

    tiled: bool = False
    reason: str = ""
    tiles: int = 0
    tile_size: int = 0
    apron: int = 0
    estimate_bytes: int = 0
    tile_estimate_bytes: int = 0
    region: TileRegion | None = field(default=None, repr=False)
    grid: list[Tile] = field(default_factory=list, repr=False)

    def to_json(self) -> dict[str, Any]:
        return {"tiled": self.tiled, "reason": self.reason, "tiles": self.tiles, "tile_size": self.tile_size,
                "apron": self.apron, "estimate_bytes": self.estimate_bytes,
                "tile_estimate_bytes": self.tile_estimate_bytes}


def find_region(plan: Plan, instances: Mapping[str, Any], wanted: Iterable[PortRef] = ()) -> TileRegion | str:
    """The part of ``plan`` that can be rendered per tile, or the reason there is none.

    Args:
        plan: the plan after data pruning.
        instances: node id -> pass instance (the source's gives its frame).
        wanted: outputs observers asked for (dumps): none of them may be rendered per tile.
    """
    by_id = {n.id: n for n in plan.order}
    sources = [n for n in plan.order if getattr(n.pass_cls, "windows_frame", None)]
    if not sources:
        return "no source node can render a window of its frame"
    if len(sources) > 1:
        return f"{len(sources)} source nodes render frames ({', '.join(n.id for n in sources)}); tiles take one"
    src = sources[0]
    param = src.pass_cls.windows_frame
    if getattr(src.params, param) != src.pass_cls.param_info[param].default:
        return f"node '{src.id}' already renders a window of its frame ({param}={getattr(src.params, param)})"
    consumers = plan.consumers()
    resolves = [n.id for n in plan.order if getattr(n.pass_cls, "resolves_supersample", None)]
    if not resolves:
        return "no node resolves the samples to display pixels (tiles are assembled after a resolve)"
    # Downstream of the source, stopping at the resolves; and upstream of the resolves.
    below: set[str] = set()
    stack = [src.id]
    while stack:
        for c in consumers.get(stack.pop(), ()):
            if c not in below:
                below.add(c)
                if c not in resolves:
                    stack.append(c)
    above: set[str] = set()
    stack = [r for r in resolves if r in below]
    if not stack:
        return f"no resolve node is downstream of '{src.id}'"
    while stack:
        nid = stack.pop()
        if nid not in above:
            above.add(nid)
            stack.extend(ref.node for ref in by_id[nid].inputs.values())
    region = [n for n in plan.order if n.id in below and n.id in above]
    ids = {n.id for n in region}
    resolving = [n for n in region if n.id in resolves]
    factors = {getattr(n.params, n.pass_cls.resolves_supersample) for n in resolving}
    if len(factors) > 1:
        return f"the resolves resolve by different factors ({sorted(factors)})"
    factor = int(factors.pop())
    frames = instances[src.id].output_frames({})
    frame = next((frames[p] for p in sorted(src.demanded) if frames.get(p) is not None), None)
    if frame is None:
        return f"the frame of '{src.id}' is not known before the run"
    aprons: dict[str, int] = {}
    for n in region:
        a = n.pass_cls.apron(n.params, tuple(frame))
        if a is None:
            return (f"node '{n.id}' ({n.pass_cls.name}) runs between '{src.id}' and the resolve, and its pass "
                    "declares no apron (it may read any pixel of the frame)")
        aprons[n.id] = int(a)
        for port, ref in n.inputs.items():
            if ref.node != src.id and ref.node not in ids:
                return (f"node '{n.id}' ({n.pass_cls.name}) reads '{ref}', which is not rendered per tile "
                        f"(only '{src.id}' and what follows it are)")
    wanted = set(wanted) | set(plan.requested)
    outputs: list[PortRef] = []
    for n in region:
        for port in sorted(n.demanded):
            ref = PortRef(n.id, port)
            if n.id in resolves:
                if not isinstance(n.output_specs[port], BufferSpec):
                    return f"output '{ref}' of the resolve is not a buffer, so its tiles cannot be assembled"
                outputs.append(ref)
                continue
            if ref in wanted:
                return f"output '{ref}' is rendered per tile but is requested or dumped at full size"
            outside = [c for c in consumers.get(n.id, ()) if c not in ids
                       and any(r == ref for r in by_id[c].inputs.values())]
            if outside:
                return f"output '{ref}' is rendered per tile but node '{outside[0]}' reads it after the resolve"
    # The window's reach: the largest sum of aprons on a path from the source to a resolve.
    need: dict[str, int] = {}
    for n in reversed(region):
        need[n.id] = max((need[c] + aprons[c] for c in consumers.get(n.id, ()) if c in ids), default=0)
    reach = max(need[n.id] + aprons[n.id] for n in region if any(r.node == src.id for r in n.inputs.values()))
    apron = -(-reach // factor) * factor
    if frame[0] % factor or frame[1] % factor:
        return f"the frame {frame[1]}x{frame[0]} of '{src.id}' is not a multiple of the resolve's factor {factor}"
    return TileRegion(src.id, src.pass_cls.windows_frame, tuple(n.id for n in region),
                      tuple(n.id for n in resolving), tuple(outputs), factor, apron, frame)


def tile_grid(frame: tuple[int, int], factor: int, apron: int, tile: int) -> list[Tile]:
    """The tiles of a ``frame = (H, W)`` sample frame, ``tile`` display pixels square (the last
    row and column smaller), row by row.

    Each tile's window is its samples grown by ``apron`` samples on every side and clipped
    to the frame; ``apron`` and the frame are multiples of ``factor``, so windows are too.
    """
    hd, wd = frame[0] // factor, frame[1] // factor
    tile = max(1, int(tile))
    out = []
    for y in range(0, hd, tile):
        for x in range(0, wd, tile):
            w, h = min(tile, wd - x), min(tile, hd - y)
            x0, y0 = max(0, x * factor - apron), max(0, y * factor - apron)
            x1, y1 = min(frame[1], (x + w) * factor + apron), min(frame[0], (y + h) * factor + apron)
            out.append(Tile((x, y, w, h), (x0, y0, x1 - x0, y1 - y0), ((x * factor - x0) // factor,
                                                                       (y * factor - y0) // factor)))
    return out


def tiles_for(frame: tuple[int, int], factor: int, apron: int, fits: Callable[[Window], bool],
              tile: int | None = None, smallest: int = 8) -> tuple[int, list[Tile]] | None:
    """``(side, tiles)`` with the largest square tile side whose biggest window ``fits``, halving
    from the whole display frame down to ``smallest`` display pixels, or ``None`` if none does.
    With ``tile`` given, that side (its fit is not asked)."""
    hd, wd = frame[0] // factor, frame[1] // factor
    if tile is not None:
        grid = tile_grid(frame, factor, apron, tile)
        fits(max(grid, key=lambda t: t.window[2] * t.window[3]).window)  # for the record only
        return tile, grid
    side = max(hd, wd)
    while True:
        grid = tile_grid(frame, factor, apron, side)
        biggest = max(grid, key=lambda t: t.window[2] * t.window[3])
        if fits(biggest.window):
            return side, grid
        if side <= smallest:
            return None
        side = max(smallest, math.ceil(side / 2))


def assemble(region: TileRegion, tiles: list[Tile], run_tile: Callable[[Window], Mapping[PortRef, Any]],
             progress: Callable[[float], None] | None = None) -> dict[PortRef, np.ndarray]:
    """Render every tile (``run_tile(window)`` -> the resolves' outputs over that window) and
    paste each tile's kept pixels into display-size buffers."""
    hd, wd = region.frame[0] // region.factor, region.frame[1] // region.factor
    out: dict[PortRef, np.ndarray] = {}
    for i, t in enumerate(tiles):
        got = run_tile(t.window)
        cx, cy = t.crop
        x, y, w, h = t.keep
        for ref in region.outputs:
            part = np.asarray(got[ref])
            if ref not in out:
                out[ref] = np.empty((hd, wd) + part.shape[2:], dtype=part.dtype)
            out[ref][y:y + h, x:x + w] = part[cy:cy + h, cx:cx + w]
        if progress is not None:
            progress((i + 1) / len(tiles))
    return out
