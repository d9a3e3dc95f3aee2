"""``raytraced_shadow``: ground-truth visibility of one light, one shadow ray per G-buffer pixel.

The math lives in :mod:`rendergraph.render.raytraced_shadow`; this module only declares the pass."""

from __future__ import annotations

from dataclasses import dataclass
from collections.abc import Mapping
from typing import Any, TYPE_CHECKING, ClassVar

from ..buffers import MASK, NORMAL_VIEW, OBJECT_ID, POSITION_VIEW, SCENE, VISIBILITY
from ..errors import ParameterError
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render.raytrace import ENGINES
from ..render.raytraced_shadow import raytraced_visibility
from ..scene.parts import shadow_channel, shadow_light_parts

if TYPE_CHECKING:
    from ..scene.model import Scene


@register_pass("raytraced_shadow")
class RaytracedShadowPass(Pass):
    """Ground-truth visibility of one light: a shadow ray per pixel (same output as ``shadow``).

    Swapping ``shadow`` for it: rename the pass, drop the ``shadow_map`` input and the bias
    and PCF parameters, and set ``light`` to the shadow map's ``light``.  Cost: one ray per
    covered pixel facing the light (:func:`rendergraph.render.raytrace.cast_any_hit`: a BVH built
    once per scene geometry, rays split across threads).
    """

    #: Memory estimate (benchmarks/memory_estimate.py): float64 points and normals, plus one batch of shadow rays; measured up to 138.
    working_bytes_per_pixel: ClassVar[float] = 160.0

    scene = Input(SCENE, reads=("geometry", "light_poses", "camera"),
                  doc="camera, the light's pose and the occluding geometry")
    position = Input(POSITION_VIEW)
    normal = Input(NORMAL_VIEW)
    mask = Input(MASK, optional=True, default="pixels with a zero normal are empty", doc="1 where covered")
    face_id = Input(OBJECT_ID, optional=True, default="origins offset along the shading normal",
                    doc="the G-buffer's face ids: origins recomputed on the triangles, offset along their normals")
    visibility = Output(VISIBILITY, doc="1 = lit, 0 = shadowed; 1 where empty")


    @dataclass(frozen=True)
    class Params:
        light: int | str = param(0, range=(0, 255),
                                 doc="the light's name, or its index among the shadow-casting lights (phong's "
                                     "channel); a light that casts no shadows prunes this node")
        # Not "bias": shadow's bias is in texels, and a graph swapping one pass for the other
        # must not carry it over.  (This replaced "offset", a fraction of the scene's size.)
        extra_offset: float = param(0.0, range=(0.0, None),
                                    doc="extra ray origin offset off the surface, scene units (a few ulps of the "
                                        "point's own magnitude are always added)")
        engine: str = param("numba", choices=ENGINES,
                            doc="ray caster: numba (float64 BVH) or embree (float32, needs embreex)")

    def parts_read(self, port: str) -> frozenset[str]:
        return frozenset({"geometry", "camera", *shadow_light_parts(self.params.light)})

    def prune_reason(self, known: Mapping[str, Any]) -> str | None:
        scene = known.get("scene")
        if scene is None:
            return None
        channel, why = shadow_channel(scene, self.params.light)
        return why if channel is None else None

    def run(self, scene: Scene, position, normal, mask, face_id) -> dict[str, Any]:
        p = self.params
        channel, why = shadow_channel(scene, p.light)
        if channel is None:
            raise ParameterError(f"no light to trace: {why}", param="light",
                                 hint="set \"casts_shadows\": true on the light (fed by a scene node, this node "
                                      "is pruned instead)")
        return {"visibility": raytraced_visibility(scene, position, normal, channel, mask=mask, face_id=face_id,
                                                   extra_offset=p.extra_offset, engine=p.engine,
                                                   progress=self.report_progress)}
