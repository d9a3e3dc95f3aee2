"""``raytraced_ao``: ground-truth ambient occlusion by casting rays against the scene's triangles.

The math lives in :mod:`rendergraph.render.raytraced_ao`; this module only declares the pass."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TYPE_CHECKING, ClassVar

from ..buffers import AO, DEPTH, NORMAL_VIEW, OBJECT_ID, POSITION_VIEW, SCENE
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render import raytrace
from ..render.raytraced_ao import MAX_SAMPLES, raytraced_ao
from ..render.ssao import DEFAULT_RADIUS

if TYPE_CHECKING:
    from ..scene.model import Scene


@register_pass("raytraced_ao")
class RaytracedAOPass(Pass):
    """Ground-truth ambient occlusion: cosine-weighted rays of length ``radius`` per pixel.

    Same inputs and output as ``ssao``; shares ``samples``, ``radius``, ``bias`` and ``seed``.
    Wire the G-buffer's ``face_id`` too for exact ray origins: each point recomputed in float64
    on its triangle and moved off it along the triangle's geometric normal by a few float64
    ulps of its own magnitude (docs/ao.md); the hemisphere is the shading normal's.
    Cost: ``H * W * samples`` rays; about 2-3 Mrays/s with the numba BVH and 6-7 Mrays/s with
    Embree on 2 cores (teapot, ``radius`` 0.5; see docs/ao.md).  Reports its progress after
    every chunk of about a million rays.
    """

    #: Memory estimate (benchmarks/memory_estimate.py): float64 points, normals and per-pixel shifts, plus one batch of rays (about 50 MB); measured 193 at 1024x1024.
    working_bytes_per_pixel: ClassVar[float] = 200.0

    scene = Input(SCENE, reads=("geometry", "camera"), doc="geometry to cast rays against, and the camera")
    position = Input(POSITION_VIEW, doc="view-space positions")
    normal = Input(NORMAL_VIEW, doc="view-space unit normals")
    depth = Input(DEPTH, optional=True, default="empty where the normal is 0", doc="marks empty pixels (+inf)")
    face_id = Input(OBJECT_ID, optional=True, default="origins offset along the shading normal",
                    doc="the G-buffer's face ids: origins recomputed on the triangles, offset along their normals")
    ao = Output(AO, doc="fraction of unoccluded rays, 1 = unoccluded; 1 on empty pixels")


    @dataclass(frozen=True)
    class Params:
        samples: int = param(64, range=(1, MAX_SAMPLES), doc="rays per pixel; std error <= sqrt(ao(1-ao)/samples)")
        radius: float = param(DEFAULT_RADIUS, range=(0.0, None), open_range=True,
                              doc="ray length in scene units (= view units)")
        bias: float = param(0.0, range=(0.0, None),
                            doc="extra ray start offset off the surface, scene units (a few ulps of the point's "
                                "own magnitude are always added)")
        seed: int = param(0, range=(0, None), doc="seed of the per-pixel sample rotation")
        engine: str = param("numba", choices=raytrace.ENGINES,
                            doc="numba BVH (float64, always there) or embree (pip install rendergraph[embree])")

    def run(self, scene: Scene, position, normal, depth, face_id) -> dict[str, Any]:
        p = self.params
        return {"ao": raytraced_ao(position, normal, scene.camera.view_matrix(), scene.geometry(),
                                   samples=p.samples, radius=p.radius, bias=p.bias, seed=p.seed, engine=p.engine,
                                   depth=depth, face_id=face_id, progress=self.report_progress)}
