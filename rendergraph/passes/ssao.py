"""``ssao``: screen-space ambient occlusion with a normal-oriented hemisphere kernel.

The math lives in :mod:`rendergraph.render.ssao`; this module only declares the pass."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TYPE_CHECKING, ClassVar

from ..buffers import AO, DEPTH, NORMAL_VIEW, POSITION_VIEW, SCENE
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render.ssao import DEFAULT_BIAS, DEFAULT_MAX_RADIUS, DEFAULT_RADIUS, LOOKUPS, reach_px, ssao

if TYPE_CHECKING:
    from ..scene.model import Scene


@register_pass("ssao")
class SSAOPass(Pass):
    """Screen-space ambient occlusion (hemisphere kernel, LearnOpenGL / the seed report).

    Noisy by design: follow it with ``blur`` (``size`` = ``noise_size``).  ``raytraced_ao``
    takes the same inputs and shares ``samples``, ``radius``, ``bias`` and ``seed``, so a graph
    swaps one for the other by changing the pass name (drop ``noise_size``,
    ``range_check`` and ``lookup``). Cost: one parallel pass, linear in pixels x samples (numba).
    """

    #: Memory estimate (benchmarks/memory_estimate.py): float64 view positions and the kernel's samples; measured up to 32.
    working_bytes_per_pixel: ClassVar[float] = 40.0

    scene = Input(SCENE, reads=("camera", "window"), doc="the camera's projection and window")
    position = Input(POSITION_VIEW, doc="view-space positions")
    normal = Input(NORMAL_VIEW, doc="view-space unit normals")
    depth = Input(DEPTH, optional=True, default="empty where the normal is 0", doc="marks empty pixels (+inf)")
    ao = Output(AO, doc="ambient accessibility, 1 = unoccluded; 1 on empty pixels")

    @dataclass(frozen=True)
    class Params:
        samples: int = param(16, range=(1, 256), doc="kernel points per pixel; cost is linear in it")
        radius: float = param(DEFAULT_RADIUS, range=(0.0, None), open_range=True,
                              doc="sampling radius in view-space units (scene units)")
        bias: float = param(DEFAULT_BIAS, range=(0.0, None),
                            doc="depth tolerance in view units before a sample counts as occluded")
        noise_size: int = param(4, range=(1, 16), doc="side of the tiled rotation-noise pattern, pixels")
        seed: int = param(0, range=(0, None), doc="seed of the kernel and the noise")
        range_check: bool = param(True, doc="fade out occluders farther than radius in depth")
        lookup: str = param("plane", choices=LOOKUPS,
                            doc="scene depth at a sample: neighbour's tangent plane (exact on planes) or pixel centre")
        max_radius: float = param(DEFAULT_MAX_RADIUS, range=(0.0, 1.0), open_range=True,
                                  doc="largest projected radius, a fraction of the image height (the same footprint "
                                      "at any supersampling); nearer surfaces get a smaller kernel; bounds the "
                                      "screen tiles' apron")

    @classmethod
    def apron(cls, params, frame):  # noqa: ANN001, ANN206 - see Pass.apron
        # Samples read at most reach_px pixels away (farther ones are skipped); noise, projection
        # and the off-screen test are the whole image's (image= below).
        return reach_px(params.max_radius * frame[0])

    def run(self, scene: Scene, position, normal, depth) -> dict[str, Any]:
        p = self.params
        cam = scene.camera
        return {"ao": ssao(position, normal, cam.projection_matrix(), samples=p.samples, radius=p.radius,
                           bias=p.bias, noise_size=p.noise_size, seed=p.seed, range_check=p.range_check,
                           lookup=p.lookup, depth=depth, max_radius_px=p.max_radius * cam.height,
                           image=(*cam.frame[:2], cam.width, cam.height))}
