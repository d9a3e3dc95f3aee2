"""``composite``: combine two linear colour images, optionally through a mask.

The math lives in :mod:`rendergraph.render.composite`; this module only declares the pass."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..buffers import COLOR, COLOR_RANGE, COVERAGE
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render.composite import MODES, composite


@register_pass("composite")
class CompositePass(Pass):
    """Over, multiply, screen or masked mix of two colour images (straight alpha from a mask).

    Cost: one fused pass over the pixels (numba, rows split across threads).
    """

    a = Input(COLOR, optional=True, default="the constant `a_color`", doc="foreground / blend colour")
    b = Input(COLOR, doc="base image")
    mask = Input(COVERAGE, optional=True, default="1 everywhere", doc="coverage of a, [0, 1] (mask, lines, ...)")
    color = Output(COLOR, doc="composited linear colour")

    @dataclass(frozen=True)
    class Params:
        mode: str = param("over", choices=MODES, doc="over: a over b; multiply; screen; mix: mask picks b over a")
        opacity: float = param(1.0, range=(0.0, 1.0), doc="multiplies the mask (unitless)")
        a_color: tuple[float, float, float] = param((0.0, 0.0, 0.0), range=COLOR_RANGE,
                                                  doc="linear RGB used as a when a is not connected")

    def run(self, a, b, mask) -> dict[str, Any]:
        p = self.params
        return {"color": composite(p.a_color if a is None else a, b, mask=mask, mode=p.mode, opacity=p.opacity)}
