"""``cryptomatte``: object and material Cryptomattes from the G-buffer's ids.

The ranking filter lives in :mod:`rendergraph.render.cryptomatte`, the ids and header
attributes in :mod:`rendergraph.cryptomatte`; this module only declares the pass."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Any

from ..buffers import CRYPTOMATTE, OBJECT_ID, SCENE
from ..errors import ParameterError
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render.cryptomatte import cryptomatte_from_ids

if TYPE_CHECKING:
    import numpy as np

    from ..scene.model import Scene


@register_pass("cryptomatte")
class CryptomattePass(Pass):
    """Cryptomatte ``CryptoObject`` / ``CryptoMaterial`` layers: per pixel, the ids covering
    it ranked by coverage, for picking mattes by name in Nuke, Blender, Fusion...

    Wire the G-buffer's ``object_id`` and ``material_id`` at the scene's (supersampled)
    resolution and set ``factor`` to the scene node's ``supersample``: each display pixel's
    coverage is the fraction of its ``factor x factor`` samples each id covers.  The output
    is a ``cryptomatte`` resource; ``--dump`` writes it as the specification's layers and
    header (``docs/cache-and-dumps.md``).  Cost: one sort of every pixel's samples.
    """

    scene = Input(SCENE, reads=("geometry", "materials"), doc="the object and material names")
    object_id = Input(OBJECT_ID, doc="index into the scene's objects; -1 where empty")
    material_id = Input(OBJECT_ID, optional=True, doc="index into the scene's materials; -1 where empty")
    object = Output(CRYPTOMATTE, doc="CryptoObject: object names, ranked (id, coverage) pairs")
    material = Output(CRYPTOMATTE, doc="CryptoMaterial: material names (needs material_id)")
    #: Brings the scene node's supersampled buffers back to the camera's size, by the factor
    #: in this parameter (the scene node checks that one stands before every requested image).
    resolves_supersample: ClassVar[str] = "factor"

    @dataclass(frozen=True)
    class Params:
        factor: int = param(1, choices=(1, 2, 4, 8, 16),
                            doc="samples per display pixel along each axis: the scene node's supersample")
        ranks: int = param(6, choices=(2, 4, 6, 8, 10, 12, 14, 16),
                           doc="(id, coverage) pairs kept per pixel; the specification suggests 6")

    def output_frames(self, frames: Any) -> dict[str, Any]:
        f, k = frames.get("object_id"), self.params.factor
        frame = None if f is None else (f[0] // k, f[1] // k)
        return {port: frame for port in self.demanded}

    def working_bytes(self, frame: Any, known: Any = None) -> int:
        # Sorting every display pixel's factor**2 samples: measured 5.4 bytes per sample.
        k = self.params.factor
        return 0 if frame is None else frame[0] * frame[1] * k * k * 8

    def output_bytes(self, port: str, spec: Any, frame: Any) -> int:
        # ranks (id, coverage) float32 pairs per display pixel
        return 0 if frame is None else frame[0] * frame[1] * self.params.ranks * 2 * 4

    def run(self, scene: Scene, object_id: np.ndarray, material_id: np.ndarray | None = None) -> dict[str, Any]:
        p = self.params
        h, w = object_id.shape[:2]
        if h % p.factor or w % p.factor:
            raise ParameterError(f"the ids are {h}x{w}, not a multiple of factor {p.factor}", param="factor",
                                 hint="set factor to the scene node's supersample")
        out: dict[str, Any] = {}
        if "object" in self.demanded:
            out["object"] = cryptomatte_from_ids(object_id, [o.name for o in scene.objects], "CryptoObject",
                                                 factor=p.factor, ranks=p.ranks)
        if "material" in self.demanded:
            if material_id is None:
                raise ParameterError("output 'material' needs the 'material_id' input", port="material_id",
                                     hint='wire "material_id": "gb.material_id"')
            out["material"] = cryptomatte_from_ids(material_id, [m.name for m in scene.materials],
                                                   "CryptoMaterial", factor=p.factor, ranks=p.ranks)
        return out
