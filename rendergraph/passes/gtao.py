"""``gtao``: ground-truth ambient occlusion (horizon search, cosine-weighted), a thin adapter.

The math is :func:`rendergraph.render.gtao.gtao` (numba; :func:`~rendergraph.render.gtao.gtao_reference`
is its float64 numpy twin).  Same inputs and output as ``ssao`` and ``raytraced_ao``, so a
graph swaps one for the other by changing the pass name.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from ..buffers import AO, DEPTH, NORMAL_VIEW, POSITION_VIEW, SCENE
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render.gtao import (
    DEFAULT_FALLOFF,
    DEFAULT_MAX_RADIUS,
    DEFAULT_NOISE_SIZE,
    DEFAULT_RADIUS,
    DEFAULT_SLICES,
    DEFAULT_STEPS,
    DEFAULT_THICKNESS,
    MAX_NOISE_SIZE,
    gtao,
    max_offset_px,
)
from ..scene.model import Scene


@register_pass("gtao")
class GTAOPass(Pass):
    """Ground-truth ambient occlusion (Jimenez et al. 2016, as in Intel's XeGTAO).

    Per pixel, ``slices`` screen directions; along each, ``steps`` samples per side find the
    highest horizon within ``radius`` (view units, as for ``ssao`` and ``raytraced_ao``), and
    the cosine-weighted visible arc between the two horizons is integrated in closed form.
    It estimates what ``raytraced_ao`` measures (the cosine-weighted open fraction of the
    hemisphere within ``radius``) from the G-buffer alone, so it cannot see occluders hidden
    behind what the camera sees, or off screen.  Noisy by design: follow it with ``blur``
    (``size`` = ``noise_size``), whose box averages all ``noise_size^2`` slice rotations.

    The defaults sit on the time/error front of ``benchmarks/gtao_study.py`` (teapot and
    bunny at 512 x 512 against 256-ray ``raytraced_ao``, after the then default box blur; the
    figures below predate issue 11's reference and edge-aware blur, with which the same study
    gives teapot 0.0425 / 0.0396 / 0.0395 at 4 / 6 / 8 steps, 2 x 4 0.0401: the same choices):

    * ``slices`` 1: the blur already averages the 16 slice rotations of the 4 x 4 noise tile,
      and a second slice costs as much as three or four steps for the same gain (teapot:
      1 x 6 and 2 x 4 both RMSE 0.034, the second a third slower).
    * ``steps`` 6: the knee (teapot RMSE 0.038 / 0.034 / 0.0335 at 4 / 6 / 8 steps, each
      two steps about a fifth more time; the bunny is flat at 0.025-0.027).
    * ``thickness`` 3: a surface up to three radii in front of the pixel occludes when it is
      laterally within the radius.  Under the teapot's overhanging body the floor is
      occluded by the body's underside, which the camera does not see; trusting the
      visible front of the body as the face of a solid recovers it (teapot 0.063 with the
      plain distance, ``thickness`` 1).  The bunny prefers 1.5 (0.018, against 0.026 at
      3); 3 minimizes the worse of the two scenes, and is a guess about unseen geometry.
    * ``falloff`` 0, a hard cut: the reference's rays have one length, and any fade leaves
      near-radius occluders out (teapot 0.038 at 0.1, 0.050 at 0.3).

    Cost: one parallel pass, linear in pixels x slices x steps (numba).  At 512 x 512, run
    back to back with 16-sample ``ssao`` (each followed by the blur), the defaults took
    0.68 of its time on the teapot (39 against 56 ms) and 0.58 on the bunny (2 cores, shared);
    on one thread the ratio is about 0.9 (this kernel also hands rows to threads
    interleaved, which balances them better).
    """

    #: Memory estimate (benchmarks/memory_estimate.py): float64 view positions and per-slice horizons; measured up to 32.
    working_bytes_per_pixel: ClassVar[float] = 40.0

    scene = Input(SCENE, reads=("camera", "window"), doc="the camera's projection and window")
    position = Input(POSITION_VIEW, doc="view-space positions")
    normal = Input(NORMAL_VIEW, doc="view-space unit normals")
    depth = Input(DEPTH, optional=True, default="empty where the normal is 0", doc="marks empty pixels (+inf)")
    ao = Output(AO, doc="ambient accessibility, 1 = unoccluded; 1 on empty pixels")


    @dataclass(frozen=True)
    class Params:
        slices: int = param(DEFAULT_SLICES, range=(1, 64), doc="slice directions per pixel; cost is linear in it")
        steps: int = param(DEFAULT_STEPS, range=(1, 256), doc="samples per side of each slice; cost is linear in it")
        radius: float = param(DEFAULT_RADIUS, range=(0.0, None), open_range=True,
                              doc="occluders farther than this do not count, view-space units (scene units)")
        falloff: float = param(DEFAULT_FALLOFF, range=(0.0, 1.0),
                               doc="fraction of the radius over which an occluder's weight fades to 0; 0 = hard cut")
        # Bounded both ways: the offset is divided by it, so 1e-300 would overflow to inf, and
        # beyond 1e3 every occluder counts as infinitely thick (no visible change).
        thickness: float = param(DEFAULT_THICKNESS, range=(1e-3, 1e3),
                                 doc="divides an occluder's offset along the view before the radius test; 1 = plain "
                                     "distance, > 1 = thick objects, < 1 = XeGTAO's thin-occluder compensation")
        noise_size: int = param(DEFAULT_NOISE_SIZE, range=(1, MAX_NOISE_SIZE),
                                doc="side of the tiled noise pattern, pixels; give blur the same size")
        seed: int = param(0, range=(0, None), doc="seed of the slice rotation and step jitter")
        max_radius: float = param(DEFAULT_MAX_RADIUS, range=(0.0, 1.0), open_range=True,
                                  doc="largest projected radius, a fraction of the image height (the same footprint "
                                      "at any supersampling); nearer surfaces search less far; bounds the screen "
                                      "tiles' apron")

    @classmethod
    def apron(cls, params, frame):  # noqa: ANN001, ANN206 - see Pass.apron
        # Samples reach the clamped radius plus the first step's offset (render.gtao.max_offset_px);
        # noise, projection and the off-screen test are the whole image's (image= below).
        return max_offset_px(params.max_radius * frame[0])

    def run(self, scene: Scene, position, normal, depth) -> dict[str, Any]:
        p = self.params
        cam = scene.camera
        return {"ao": gtao(position, normal, cam.projection_matrix(), slices=p.slices, steps=p.steps,
                           radius=p.radius, falloff=p.falloff, thickness=p.thickness, noise_size=p.noise_size,
                           seed=p.seed, depth=depth, max_radius_px=p.max_radius * cam.height,
                           image=(*cam.frame[:2], cam.width, cam.height))}
