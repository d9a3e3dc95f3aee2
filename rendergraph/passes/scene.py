"""``scene``: the scene as a typed resource, keyed on the content of every file it reads."""

from __future__ import annotations

import os
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, ClassVar, TYPE_CHECKING

from ..buffers import SCENE
from ..errors import SceneError
from ..passdef import Output, Pass, param
from ..registry import register_pass

if TYPE_CHECKING:
    from ..scene.model import Scene

# Scenes already loaded in this process, by source: (stat signature of every file read, scene).
# Re-running a graph keys its scene node on the scene's content; without this, every run
# would re-parse every mesh just to find that nothing changed (~1 s for a 1M-triangle PLY).
_LOADED: OrderedDict[str, tuple[tuple, Scene]] = OrderedDict()
_LOADED_MAX = 8


def _signature(scene: Scene) -> tuple | None:
    """``(path, mtime_ns, size)`` of every file the scene read, or ``None`` if one is gone."""
    sig = []
    for path, _ in scene.source_files:
        try:
            st = os.stat(path)
        except OSError:
            return None
        sig.append((path, st.st_mtime_ns, st.st_size))
    return tuple(sig)


def _loaded(source: str, load: Any) -> Scene:
    """``load(source)``, reused while none of the files it read has changed (by mtime and size)."""
    hit = _LOADED.get(source)
    if hit is not None and hit[0] is not None and _signature(hit[1]) == hit[0]:
        _LOADED.move_to_end(source)
        return hit[1]
    scene = load(source)
    _LOADED[source] = (_signature(scene), scene)
    while len(_LOADED) > _LOADED_MAX:
        _LOADED.popitem(last=False)
    return scene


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
        scene = _loaded(path, load_scene)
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
