"""``tonemap``: linear HDR colour to display sRGB, 8 bits per channel.

The math lives in :mod:`rendergraph.render.tonemap`; this module only declares the pass."""

from __future__ import annotations

from dataclasses import dataclass


from ..buffers import COLOR, SRGB8
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render.tonemap import tonemap
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np


@register_pass("tonemap")
class TonemapPass(Pass):
    """Exposure, optional Reinhard compression, and the exact sRGB transfer to 8 bits.

    Cost: one pass over the pixels on every thread (per channel a table look-up and one
    comparison with a threshold).
    """

    color = Input(COLOR)
    image = Output(SRGB8, doc="display-ready sRGB")

    @dataclass(frozen=True)
    class Params:
        exposure: float = param(0.0, range=(-20.0, 20.0), doc="stops")
        operator: str = param("clip", choices=("clip", "reinhard"), doc="highlight handling")

    @classmethod
    def apron(cls, params, frame):  # noqa: ANN001, ANN206 - see Pass.apron
        # Per pixel.
        return 0

    def run(self, color) -> dict[str, np.ndarray]:
        return {"image": tonemap(color, exposure=self.params.exposure, operator=self.params.operator)}
