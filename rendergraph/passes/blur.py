"""``blur``: smooth an AO or visibility buffer (box, depth- and normal-aware bilateral, or none).

The math lives in :mod:`rendergraph.render.blur`; this module only declares the pass."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from ..buffers import AO, DEPTH, NORMAL_VIEW, POSITION_VIEW, VISIBILITY
from ..errors import ConnectionError_
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render.blur import DEFAULT_MODE, MODES, blur


@register_pass("blur")
class BlurPass(Pass):
    """Blur an AO and/or a visibility buffer: edge-aware (default), centred box, bilateral, or none.

    Wire ``ao_in`` to get ``ao``, ``visibility_in`` to get ``visibility`` (float32x1; types
    are kept, so a blurred AO still feeds ``phong.ao``).  ``size`` should equal the SSAO
    ``noise_size`` so the box spans one noise period.  Empty pixels (``depth`` +inf, else zero
    ``normal``) neither contribute nor change.  ``edge`` (the default) applies the bilateral's
    depth and normal weights in two 1-D passes, so it does not blur across silhouettes or
    creases and equals the box on any plane; it needs ``position`` and ``normal``.  Cost (numba):
    box and edge, 2 x (size + 1) taps per pixel (edge's taps weigh); bilateral, (size + 1)^2.
    """

    #: Memory estimate (benchmarks/memory_estimate.py): float64 copies of the input and the running sums; measured up to 44.
    working_bytes_per_pixel: ClassVar[float] = 56.0

    ao_in = Input(AO, optional=True, essential=True, default="not blurred", doc="AO to blur (gives output ao)")
    visibility_in = Input(VISIBILITY, optional=True, essential=True, default="not blurred",
                          doc="visibility to blur (gives output visibility)")
    position = Input(POSITION_VIEW, optional=True, default="none (box only)", doc="view positions, for edge and bilateral")
    normal = Input(NORMAL_VIEW, optional=True, default="none (box only)", doc="view normals, for edge and bilateral")
    depth = Input(DEPTH, optional=True, default="empty where normal is 0 (or none)", doc="marks empty pixels")
    ao = Output(AO, doc="blurred ao_in")
    visibility = Output(VISIBILITY, doc="blurred visibility_in")

    @dataclass(frozen=True)
    class Params:
        # Edge-aware by default: the box bleeds AO across every silhouette (docs/ao.md).
        mode: str = param(DEFAULT_MODE, choices=MODES,
                          doc="edge (default) or bilateral (both need position and normal), box, or none")
        size: int = param(4, range=(1, 32), doc="window width in pixels; match the SSAO noise_size")
        depth_sigma: float = param(0.05, range=(0.0, None), open_range=True,
                                   doc="edge, bilateral: plane-distance tolerance, fraction of view depth")
        normal_power: float = param(8.0, range=(0.0, 256.0), doc="edge, bilateral: exponent on max(n_p . n_q, 0)")

    @classmethod
    def apron(cls, params, frame):  # noqa: ANN001, ANN206 - see Pass.apron
        # The taps reach size // 2 pixels each way (render.blur.box_taps); taps past the
        # buffer's border count as empty, which the apron keeps away from the tile.
        return 0 if params.mode == "none" else params.size // 2

    def run(self, ao_in, visibility_in, position, normal, depth) -> dict[str, Any]:
        p = self.params
        out: dict[str, Any] = {}
        for port, src in (("ao", ao_in), ("visibility", visibility_in)):
            if port not in self.demanded:
                continue
            if src is None:
                raise ConnectionError_(f"output '{port}' is used but input '{port}_in' is not connected",
                                     node=self.node_id, port=f"{port}_in",
                                     hint=f"wire the buffer to blur into '{port}_in'")
            if p.mode in ("bilateral", "edge") and (position is None or normal is None):
                raise ConnectionError_(f"mode '{p.mode}' needs the position and normal inputs", node=self.node_id,
                                     param="mode", hint="wire gbuffer.position and gbuffer.normal, or set mode 'box'")
            out[port] = blur(src, mode=p.mode, size=p.size, position=position, normal=normal, depth=depth,
                             depth_sigma=p.depth_sigma, normal_power=p.normal_power)
        return out
