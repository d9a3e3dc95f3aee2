"""Tiny synthetic passes for the framework tests (registered as ``toy_*``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rendergraph import BufferSpec, Input, Output, Pass, param, register_pass

SCALAR = BufferSpec("float32", 1, "scalar")
ANY1 = BufferSpec("float32", 1, "any", "any")

#: node id -> number of times run() executed, for recompute tests.
CALLS: dict[str, int] = {}


def _count(node_id: str) -> None:
    CALLS[node_id] = CALLS.get(node_id, 0) + 1


@register_pass("toy_source")
class ToySource(Pass):
    """A ramp image; ``value`` offsets it."""

    out = Output(SCALAR)

    @dataclass(frozen=True)
    class Params:
        width: int = param(8, range=(1, 4096))
        height: int = param(6, range=(1, 4096))
        value: float = param(0.0)

    def run(self):
        _count(self.node_id)
        p = self.params
        ramp = np.arange(p.width * p.height, dtype=np.float32).reshape(p.height, p.width, 1)
        return {"out": ramp + np.float32(p.value)}


@register_pass("toy_add")
class ToyAdd(Pass):
    """a + k * b (b optional: 0 when unconnected)."""

    a = Input(ANY1)
    b = Input(ANY1, optional=True, default="0")
    out = Output(SCALAR)

    @dataclass(frozen=True)
    class Params:
        k: float = param(1.0, range=(-100.0, 100.0), doc="weight of b")

    def run(self, a, b):
        _count(self.node_id)
        return {"out": a + (0.0 if b is None else self.params.k * b)}


@register_pass("toy_split")
class ToySplit(Pass):
    """Two outputs; records which ones were demanded."""

    src = Input(ANY1)
    low = Output(SCALAR)
    high = Output(SCALAR)
    last_demanded: frozenset[str] = frozenset()

    def run(self, src):
        _count(self.node_id)
        type(self).last_demanded = self.demanded
        out = {}
        if "low" in self.demanded:
            out["low"] = np.minimum(src, 10.0).astype(np.float32)
        if "high" in self.demanded:
            out["high"] = np.maximum(src, 10.0).astype(np.float32)
        return out


@register_pass("toy_color")
class ToyColor(Pass):
    """A float32x3 normal/view buffer from a scalar (for type-mismatch tests)."""

    src = Input(ANY1)
    normal = Output(BufferSpec("float32", 3, "normal", "view"))
    depth = Output(BufferSpec("float32", 1, "depth", "view", allow_inf=True))
    half = Output(BufferSpec("float16", 1, "scalar"))

    def run(self, src):
        n = np.zeros(src.shape[:2] + (3,), np.float32)
        n[..., 2] = 1.0
        d = src.copy()
        d[0, 0, 0] = np.inf
        return {"normal": n, "depth": d, "half": src.astype(np.float16)}


@register_pass("toy_needs_world")
class ToyNeedsWorld(Pass):
    """Wants world-space normals."""

    normal = Input(BufferSpec("float32", 3, "normal", "world"))
    out = Output(SCALAR)

    def run(self, normal):
        return {"out": normal[..., :1].copy()}


@register_pass("toy_nan")
class ToyNan(Pass):
    """Returns a NaN (the executor must refuse it)."""

    src = Input(ANY1)
    out = Output(SCALAR)

    def run(self, src):
        out = src.copy()
        out[0, 0, 0] = np.nan
        return {"out": out}


@register_pass("toy_fail")
class ToyFail(Pass):
    """Raises inside run()."""

    src = Input(ANY1)
    out = Output(SCALAR)

    def run(self, src):
        raise ZeroDivisionError("boom")


def chain_graph(n: int = 3, **source_params):
    """source -> add_1 -> ... -> add_n, requesting the last output."""
    from rendergraph import Graph

    g = Graph("chain")
    prev = g.add("src", "toy_source", **source_params)
    for i in range(1, n + 1):
        prev = g.add(f"add{i}", "toy_add", {"a": prev.out, "b": "src.out"})
    g.request(prev.out)
    return g


@register_pass("toy_finite")
class ToyFinite(Pass):
    """Replaces +inf by 0 in any scalar buffer (accepts depth)."""

    src = Input(BufferSpec("float32", 1, "any", "any", allow_inf=True))
    out = Output(SCALAR)

    def run(self, src):
        return {"out": np.where(np.isinf(src), np.float32(0), src).astype(np.float32)}
