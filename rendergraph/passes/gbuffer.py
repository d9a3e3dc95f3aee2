"""``gbuffer``: rasterize the scene once into per-pixel geometry and material buffers.

The math lives in :mod:`rendergraph.render.gbuffer`; this module only declares the pass."""

from __future__ import annotations

from dataclasses import dataclass


from ..buffers import (
    ALBEDO,
    DEPTH,
    MASK,
    NORMAL_VIEW,
    OBJECT_ID,
    POSITION_VIEW,
    SCENE,
    SHININESS,
    SPECULAR,
    TANGENT_VIEW,
    UV,
    BufferSpec,
)
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render.gbuffer import render_gbuffer
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

if TYPE_CHECKING:
    from ..scene.model import Scene
    import numpy as np


#: Memory estimate: what texture lookups add to the G-buffer's working memory, per pixel.
TEXTURED_WORKING_BYTES_PER_PIXEL = 48.0


@register_pass("gbuffer")
class GBufferPass(Pass):
    """Deferred-shading geometry buffer: view-space position, normal and depth, materials, ids, uv.

    Cost: one rasterization (numba) plus one gather per demanded output; only the outputs
    the graph consumes are computed.
    """

    #: Memory estimate (benchmarks/memory_estimate.py): the rasterizer's float64 depth, int32 triangle and float32 barycentric buffers (24 B) and the gathers' temporaries; measured up to 45 (depth alone).
    working_bytes_per_pixel: ClassVar[float] = 48.0

    scene = Input(SCENE, reads=("geometry", "materials", "camera", "window"))
    position = Output(POSITION_VIEW, doc="view-space position; 0 where empty")
    normal = Output(NORMAL_VIEW, doc="view-space unit normal; 0 where empty")
    depth = Output(DEPTH, doc="linear view depth (-z_view); +inf where empty")
    albedo = Output(ALBEDO, doc="diffuse reflectance; 0 where empty")
    ambient = Output(BufferSpec("float32", 3, "albedo"), doc="ambient reflectance (material ambient, else diffuse)")
    specular = Output(SPECULAR, doc="specular reflectance; 0 where empty")
    shininess = Output(SHININESS, doc="Phong exponent; 0 where empty")
    object_id = Output(OBJECT_ID, doc="index into the scene's objects; -1 where empty")
    material_id = Output(OBJECT_ID, doc="index into the scene's materials; -1 where empty")
    mask = Output(MASK, doc="1 where a surface covers the pixel centre, else 0")
    uv = Output(UV, doc="texture coordinates; 0 where empty")
    tangent = Output(TANGENT_VIEW, doc="unit tangent xyz and handedness w (MikkTSpace); computed only when wired")
    face_id = Output(OBJECT_ID, doc="index into the scene geometry's faces; -1 where empty; computed only when wired")


    @dataclass(frozen=True)
    class Params:
        # Nothing culled: an open mesh (the teapot's lid gap, a single-sided card) shows its
        # inside, shaded as its front side (two_sided), instead of a hole onto what lies behind.
        cull: str = param("none", choices=("none", "back", "front"),
                          doc="which faces to discard (none: open meshes show their inside, not a hole)")
        two_sided: bool = param(True, doc="flip the normals of visible back faces toward the camera")

    @classmethod
    def apron(cls, params, frame):  # noqa: ANN001, ANN206 - see Pass.apron
        # Per pixel: a windowed camera rasterizes and gathers each pixel at its place in the image.
        return 0

    def working_bytes(self, frame: tuple[int, int] | None, known: Mapping[str, Any] | None = None) -> int:
        # Texture lookups add per-pixel uv derivatives, mip levels and filter weights (float64):
        # measured 85-88 bytes per pixel on graphs/textured.json, 30-45 without textures.
        scene = (known or {}).get("scene")
        textured = scene is not None and any(m.diffuse_texture is not None or m.normal_texture is not None
                                             for m in scene.materials)
        per_pixel = self.working_bytes_per_pixel + (TEXTURED_WORKING_BYTES_PER_PIXEL if textured else 0.0)
        return 0 if frame is None else int(frame[0] * frame[1] * per_pixel)

    def run(self, scene: Scene) -> dict[str, np.ndarray]:
        p = self.params
        return render_gbuffer(scene, outputs=self.demanded, cull=p.cull, two_sided=p.two_sided)
