"""``phong``: deferred Phong / Blinn-Phong lighting of a G-buffer, for any number of lights.

The math lives in :mod:`rendergraph.render.phong`; this module only declares the pass."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TYPE_CHECKING

from ..buffers import (
    ALBEDO,
    AO,
    COLOR,
    COLOR_RANGE,
    MASK,
    NORMAL_VIEW,
    POSITION_VIEW,
    SCENE,
    SHININESS,
    SPECULAR,
    BufferSpec,
)
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render.phong import shade_phong

if TYPE_CHECKING:
    from ..scene.model import Scene


@register_pass("phong")
class PhongPass(Pass):
    """Phong or Blinn-Phong shading of a G-buffer by every light of the scene.

    Cost: one fused pass over the pixels (numba, rows split across threads), linear in
    pixels x lights.
    """

    scene = Input(SCENE, reads=("lights", "camera"), doc="lights and camera")
    position = Input(POSITION_VIEW)
    normal = Input(NORMAL_VIEW)
    albedo = Input(ALBEDO)
    specular = Input(SPECULAR)
    shininess = Input(SHININESS)
    ambient = Input(BufferSpec("float32", 3, "albedo"), optional=True, default="the albedo",
                    doc="ambient reflectance")
    mask = Input(MASK, optional=True, default="every pixel covered", doc="background where 0")
    ao = Input(AO, optional=True, default="1 (unoccluded)", doc="ambient occlusion")
    visibility = Input(BufferSpec("float32", None, "visibility"), optional=True, default="1 (fully lit)",
                       doc="channel k: visibility of the k-th shadow-casting light")
    color = Output(COLOR, doc="linear HDR radiance")

    @dataclass(frozen=True)
    class Params:
        model: str = param("blinn", choices=("blinn", "phong"), doc="specular lobe: N.H (Blinn) or R.V (Phong)")
        ao_mode: str = param("ambient", choices=("ambient", "all"), doc="what AO multiplies")
        background: tuple[float, float, float] = param((0.0, 0.0, 0.0), range=COLOR_RANGE,
                                                       doc="linear RGB where mask is 0")

    @classmethod
    def apron(cls, params, frame):  # noqa: ANN001, ANN206 - see Pass.apron
        # Per pixel: shading reads the pixel's own G-buffer texels.
        return 0

    def run(self, scene: Scene, position, normal, albedo, specular, shininess, ambient, mask, ao,
            visibility) -> dict[str, Any]:
        p = self.params
        color = shade_phong(position, normal, albedo, specular, shininess, scene.lights, scene.camera.view_matrix(),
                            ambient_albedo=ambient, mask=mask, ao=ao, visibility=visibility, model=p.model,
                            ao_mode=p.ao_mode, background=p.background)
        return {"color": color}
