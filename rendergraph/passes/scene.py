"""``scene``: the scene as a typed resource, keyed on the content of every file it reads."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from ..buffers import ResourceSpec
from ..errors import SceneError
from ..passdef import Output, Pass, param
from ..registry import register_pass
from ..resources import register_resource
from ..scene.model import Scene

SCENE = register_resource(ResourceSpec("scene", Scene, doc="camera, lights, materials and meshes"))


@register_pass("scene")
class ScenePass(Pass):
    """Load a scene file (or ``builtin:NAME``) and feed it into the graph.

    With ``path`` empty the graph's own ``scene`` is used (``--scene`` overrides it). Its
    cache key is the hash of the scene description and of every file it read, so editing a
    mesh re-renders and nothing else does.
    """

    scene = Output(SCENE, doc="the loaded scene")
    is_source: ClassVar[bool] = True

    @dataclass(frozen=True)
    class Params:
        path: str = param("", doc="scene JSON, mesh, glTF or builtin:NAME; empty = the graph's scene")
        width: int = param(0, range=(0, 16384), doc="override the camera's width in pixels (0 = keep)")
        height: int = param(0, range=(0, 16384), doc="override the camera's height in pixels (0 = keep)")
        supersample: int = param(1, choices=(1, 2, 4, 8, 16),
                                 doc="render every camera-space raster pass at this many samples per pixel "
                                     "along each axis; resolve with a `resolve` node of the same factor")

    def _load(self) -> Scene:
        cached = getattr(self, "_scene", None)
        if cached is not None:
            return cached
        from ..scene import load_scene

        ctx = self.context
        path = ctx.scene_for(self.params.path) if ctx is not None else self.params.path
        if not path:
            raise SceneError("no scene to load", param="path",
                             hint='set "scene" in the graph, the node\'s "path" parameter, or pass --scene FILE')
        scene = load_scene(path)
        p = self.params
        if p.width or p.height or p.supersample != 1:
            w, h = p.width or scene.camera.width, p.height or scene.camera.height
            scene = scene.with_resolution(w * p.supersample, h * p.supersample)
        self._scene = scene
        return scene

    def cache_token(self) -> str:
        return self._load().content_key()

    def run(self) -> dict[str, Any]:
        return {"scene": self._load()}
