"""``gtao``: ground-truth ambient occlusion (horizon search, cosine-weighted), a thin adapter.

The math is :func:`rendergraph.render.gtao.gtao` (numba; :func:`~rendergraph.render.gtao.gtao_reference`
is its float64 numpy twin).  Same inputs and output as ``ssao`` and ``raytraced_ao``, so a
graph swaps one for the other by changing the pass name.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..buffers import AO, DEPTH, NORMAL_VIEW, POSITION_VIEW
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render.gtao import (DEFAULT_FALLOFF, DEFAULT_NOISE_SIZE, DEFAULT_RADIUS, DEFAULT_SLICES, DEFAULT_STEPS,
                           DEFAULT_THICKNESS, MAX_NOISE_SIZE, gtao)
from ..scene.model import Scene
from .scene import SCENE  # the scene resource type is declared by the scene source


@register_pass("gtao")
class GTAOPass(Pass):
    """Ground-truth ambient occlusion (Jimenez et al. 2016, as in Intel's XeGTAO).

    Per pixel, ``slices`` screen directions; along each, ``steps`` samples per side find the
    highest horizon within ``radius`` (view units, as for ``ssao`` and ``raytraced_ao``), and
    the cosine-weighted visible arc between the two horizons is integrated in closed form.
    It estimates what ``raytraced_ao`` measures (the cosine-weighted open fraction of the
    hemisphere within ``radius``) from the G-buffer alone, so it misses occluders the camera
    cannot see.  Noisy by design: follow it with ``blur`` (``size`` = ``noise_size``), whose
    box averages all ``noise_size^2`` slice rotations.

    Defaults sit on the time/error front measured by ``benchmarks/gtao_study.py``: after the
    blur, the slice directions of 16 neighbours are averaged, so one slice per pixel is
    enough and the budget goes to steps (more steps find thin, near occluders; more slices
    mostly repeat what the blur already averages).  ``thickness`` 3 lets a surface up to three
    radii in front of the pixel occlude if it is laterally within the radius: on the teapot
    the floor under the body's overhang is occluded by geometry the camera does not see, and
    trusting the visible front of the body as solid is what recovers it (plain distance,
    ``thickness`` 1, doubles the teapot's error); the bunny, thinner, prefers 1-2.  A hard cut
    at the radius (``falloff`` 0) matches the rays of fixed length.  Cost: one parallel pass,
    linear in pixels x slices x steps (numba); the defaults take about as long as 12-sample
    ``ssao``.
    """

    scene = Input(SCENE, doc="the camera's projection")
    position = Input(POSITION_VIEW, doc="view-space positions")
    normal = Input(NORMAL_VIEW, doc="view-space unit normals")
    depth = Input(DEPTH, optional=True, default="empty where the normal is 0", doc="marks empty pixels (+inf)")
    ao = Output(AO, doc="ambient accessibility, 1 = unoccluded; 1 on empty pixels")

    source_modules = ("rendergraph.render.gtao",)

    @dataclass(frozen=True)
    class Params:
        slices: int = param(DEFAULT_SLICES, range=(1, 64), doc="slice directions per pixel; cost is linear in it")
        steps: int = param(DEFAULT_STEPS, range=(1, 256), doc="samples per side of each slice; cost is linear in it")
        radius: float = param(DEFAULT_RADIUS, range=(0.0, None), open_range=True,
                              doc="occluders farther than this do not count, view-space units (scene units)")
        falloff: float = param(DEFAULT_FALLOFF, range=(0.0, 1.0),
                               doc="fraction of the radius over which an occluder's weight fades to 0; 0 = hard cut")
        thickness: float = param(DEFAULT_THICKNESS, range=(0.0, None), open_range=True,
                                 doc="divides an occluder's offset along the view before the radius test; 1 = plain "
                                     "distance, > 1 = thick objects, < 1 = XeGTAO's thin-occluder compensation")
        noise_size: int = param(DEFAULT_NOISE_SIZE, range=(1, MAX_NOISE_SIZE),
                                doc="side of the tiled noise pattern, pixels; give blur the same size")
        seed: int = param(0, range=(0, None), doc="seed of the slice rotation and step jitter")

    def run(self, scene: Scene, position, normal, depth) -> dict[str, Any]:
        p = self.params
        return {"ao": gtao(position, normal, scene.camera.projection_matrix(), slices=p.slices, steps=p.steps,
                           radius=p.radius, falloff=p.falloff, thickness=p.thickness, noise_size=p.noise_size,
                           seed=p.seed, depth=depth)}
