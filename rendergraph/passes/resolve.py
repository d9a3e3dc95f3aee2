"""``resolve``: filter a supersampled colour buffer down to the display resolution.

The math lives in :mod:`rendergraph.render.resolve`; this module only declares the pass."""

from __future__ import annotations

from dataclasses import dataclass


from ..buffers import COLOR
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render.resolve import resolve
from typing import TYPE_CHECKING, ClassVar

if TYPE_CHECKING:
    import numpy as np


@register_pass("resolve")
class ResolvePass(Pass):
    """Anti-aliasing resolve: box or tent filter from a supersampled colour buffer.

    Render with the scene node's ``supersample`` set to the same factor; shade at the high
    resolution, then resolve. Passes that must stay crisp (halftone dots, hard lines) are
    resolved after shading like everything else, so their edges are filtered once.
    Cost: linear in input pixels (taps per axis: ``factor`` for box, ``2 * factor`` for tent).
    """

    color = Input(COLOR)
    out = Output(COLOR, doc="resolved linear colour")
    #: Brings the scene node's supersampled buffers back to the camera's size, by the factor
    #: in this parameter (the scene node checks that one stands before every requested image).
    resolves_supersample: ClassVar[str] = "factor"

    @dataclass(frozen=True)
    class Params:
        factor: int = param(2, choices=(1, 2, 4, 8, 16), doc="samples per pixel along each axis")
        filter: str = param("box", choices=("box", "tent"), doc="reconstruction filter")

    @classmethod
    def apron(cls, params, frame):  # noqa: ANN001, ANN206 - see Pass.apron
        # In input samples: the box reads its own block; the tent half a block beyond it on
        # each side (render.resolve.filter_weights), edge-clamped only at the image border.
        return 0 if params.filter == "box" or params.factor == 1 else params.factor // 2

    def working_bytes(self, frame, known=None):  # noqa: ANN001, ANN201 - see Pass.working_bytes
        # A float64 copy of the input (and, for tent, its padded copy): up to 48 bytes per
        # *input* pixel, factor**2 of them per output pixel; measured 35 for box.
        k = self.params.factor
        return 0 if frame is None else frame[0] * frame[1] * k * k * 48

    def output_frames(self, frames):  # noqa: ANN001, ANN201 - see Pass.output_frames
        f, k = frames.get("color"), self.params.factor
        return {"out": None if f is None else (f[0] // k, f[1] // k)}

    def run(self, color) -> dict[str, np.ndarray]:
        return {"out": resolve(color, self.params.factor, self.params.filter)}
