"""A third-party pass: sepia-tone a linear colour buffer."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rendergraph import BufferSpec, Input, Output, Pass, param
from rendergraph.buffers import COLOR

# Rows map (r, g, b) to sepia (r', g', b'); the classic Microsoft coefficients.
_SEPIA = np.array([[0.393, 0.769, 0.189], [0.349, 0.686, 0.168], [0.272, 0.534, 0.131]], dtype=np.float32)


def sepia(color: np.ndarray, amount: float) -> np.ndarray:
    """``(H, W, 3) float32`` linear colour -> the same, blended ``amount`` of the way to sepia."""
    toned = color @ _SEPIA.T
    return ((1.0 - amount) * color + amount * toned).astype(np.float32)


class SepiaPass(Pass):
    """Sepia toning of a linear colour buffer."""

    color = Input(COLOR)
    out = Output(BufferSpec("float32", 3, "color"))

    @dataclass(frozen=True)
    class Params:
        amount: float = param(1.0, range=(0.0, 1.0), doc="0 = unchanged, 1 = full sepia")

    def run(self, color):
        return {"out": sepia(color, self.params.amount)}
