"""``stack_visibility``: per-light visibility buffers side by side, one channel per light, for phong.

Phong's ``visibility`` input is ``float32xK``: channel ``k`` is the visibility of the ``k``-th
shadow-casting light.  ``shadow`` and ``raytraced_shadow`` make one ``float32x1`` buffer per
light; this pass stacks ``v0 .. v{K-1}`` in order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..buffers import VISIBILITY, BufferSpec
from ..errors import ParameterError
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass

MAX_INPUTS = 4


def stack_visibility(buffers: list[np.ndarray]) -> np.ndarray:
    """``(H, W, K) float32``: channel ``k`` is ``buffers[k]``, each ``(H, W, 1)`` in ``[0, 1]``.

    Raises:
        ValueError: no buffers, or they differ in size.
    """
    if not buffers:
        raise ValueError("stack_visibility needs at least one buffer")
    shapes = {b.shape for b in buffers}
    if len(shapes) != 1:
        raise ValueError(f"visibility buffers differ in size: {sorted(shapes)}")
    return np.concatenate([np.asarray(b, dtype=np.float32) for b in buffers], axis=2)


@register_pass("stack_visibility")
class StackVisibilityPass(Pass):
    """Stack ``v0 .. v{count-1}`` (one visibility per shadow-casting light, in light order) for phong.

    ``count`` must equal the number of connected inputs: graphs are typed before they run, and
    the output's channel count is part of its type.  Cost: one copy of the buffers.
    """

    v0 = Input(VISIBILITY, optional=True, default="not stacked", doc="shadow-casting light 0")
    v1 = Input(VISIBILITY, optional=True, default="not stacked", doc="shadow-casting light 1")
    v2 = Input(VISIBILITY, optional=True, default="not stacked", doc="shadow-casting light 2")
    v3 = Input(VISIBILITY, optional=True, default="not stacked", doc="shadow-casting light 3")

    dynamic_outputs: ClassVar[bool] = True

    @dataclass(frozen=True)
    class Params:
        count: int = param(2, range=(1, MAX_INPUTS), doc="channels K: inputs v0 .. v{K-1} must be connected")

    @classmethod
    def resolve_outputs(cls, params: Any, context: Any) -> dict[str, Output]:
        out = Output(BufferSpec("float32", params.count, "visibility"), doc="channel k = input vk")
        out.name = "visibility"
        return {"visibility": out}

    def run(self, v0, v1, v2, v3) -> dict[str, Any]:
        given = [v0, v1, v2, v3]
        k = self.params.count
        connected = [f"v{i}" for i, v in enumerate(given) if v is not None]
        expected = [f"v{i}" for i in range(k)]
        if connected != expected:
            raise ParameterError(f"count is {k}, so exactly {', '.join(expected)} must be connected; "
                                 f"connected: {', '.join(connected) or 'none'}", param="count",
                                 hint=f"set count to {len(connected)} and wire v0 .. v{len(connected) - 1}"
                                 if connected else "wire v0")
        return {"visibility": stack_visibility(given[:k])}
