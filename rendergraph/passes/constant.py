"""``constant``: a buffer filled with one value -- a source for tests, masks and defaults."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..buffers import BufferSpec
from ..passdef import Output, Pass, param
from ..registry import register_pass


#: The buffer is float32: a larger fill would become inf.
_FLOAT32_MAX = float(np.finfo(np.float32).max)


def constant_image(width: int, height: int, value: float, channels: int = 1) -> np.ndarray:
    """``(height, width, channels) float32`` filled with ``value``."""
    return np.full((height, width, channels), value, dtype=np.float32)


@register_pass("constant")
class ConstantPass(Pass):
    """A ``float32x1`` scalar buffer of one value (e.g. AO = 1 everywhere)."""

    value = Output(BufferSpec("float32", 1, "scalar"), doc="the filled buffer")

    @dataclass(frozen=True)
    class Params:
        width: int = param(512, range=(1, 16384), doc="pixels")
        height: int = param(512, range=(1, 16384), doc="pixels")
        fill: float = param(0.0, range=(-_FLOAT32_MAX, _FLOAT32_MAX), doc="the value of every pixel")

    def output_frames(self, frames):  # noqa: ANN001, ANN201 - see Pass.output_frames
        return {"value": (self.params.height, self.params.width)}

    def run(self) -> dict[str, np.ndarray]:
        p = self.params
        return {"value": constant_image(p.width, p.height, p.fill)}
