"""``depth_to_normal``: view-space normals reconstructed from a linear depth buffer.

The math lives in :mod:`rendergraph.render.depth_to_normal`; this module only declares the pass."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TYPE_CHECKING

from ..buffers import DEPTH, NORMAL_VIEW, SCENE
from ..passdef import Input, Output, Pass, param
from ..registry import register_pass
from ..render.depth_to_normal import MODES, depth_to_normal

if TYPE_CHECKING:
    from ..scene.model import Scene


@register_pass("depth_to_normal")
class DepthToNormalPass(Pass):
    """View-space normals from linear depth by neighbouring differences (the seed's normal map).

    Cost: a few whole-buffer numpy passes (shifted copies), linear in pixels.
    """

    scene = Input(SCENE, reads=("camera",), doc="its camera's projection unprojects the pixels")
    depth = Input(DEPTH, doc="linear view depth; +inf where empty")
    normal = Output(NORMAL_VIEW, doc="view-space unit normal facing the eye; 0 where empty")

    @dataclass(frozen=True)
    class Params:
        mode: str = param("one_sided", choices=MODES,
                          doc="central | one_sided (keeps depth edges sharp) | sobel (3x3, smoother)")

    def run(self, scene: Scene, depth) -> dict[str, Any]:
        h, w = depth.shape[:2]
        # The projection for this buffer's aspect: a depth rendered at another size is still right.
        projection = scene.camera.with_resolution(w, h).projection_matrix()
        return {"normal": depth_to_normal(depth, projection, mode=self.params.mode)}
