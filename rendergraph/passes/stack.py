"""``stack_visibility``: per-light visibility buffers side by side, one channel per light, for phong.

Phong's ``visibility`` input is ``float32xK``: channel ``k`` is the visibility of the ``k``-th
shadow-casting light.  ``shadow`` and ``raytraced_shadow`` make one ``float32x1`` buffer per
light; this pass stacks ``v0 .. v{K-1}`` in order.

Wire ``v0 .. v{K-1}`` in the scene's order of shadow-casting lights.  When the scene prunes
some of their shadow chains (a light that casts no shadows), the lights that still cast keep
their order and are renumbered from 0, so the buffers that are left move down to the first
channels and the channels after them are 1 (lit): channel ``k`` is still the ``k``-th
shadow-casting light.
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

    Inputs the scene pruned (their light casts no shadows) leave the stack: the others move
    down a channel each and the last channels are 1, so channel k stays the k-th shadow caster.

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
        # Inputs whose shadow chain the scene pruned count as wired (and arrive as None).
        connected = [f"v{i}" for i, v in enumerate(given) if v is not None or f"v{i}" in self.pruned_inputs]
        expected = [f"v{i}" for i in range(k)]
        if connected != expected:
            raise ParameterError(f"count is {k}, so exactly {', '.join(expected)} must be connected; "
                                 f"connected: {', '.join(connected) or 'none'}", param="count",
                                 hint=f"set count to {len(connected)} and wire v0 .. v{len(connected) - 1}"
                                 if connected else "wire v0")
        live = [v for v in given[:k] if v is not None]  # every pruned one leaves, the rest move down
        lit = [np.ones_like(live[0])] * (k - len(live))
        return {"visibility": stack_visibility(live + lit)}
