"""``scene``: the scene as a typed resource, keyed on the content of every file it reads."""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, ClassVar

from ..buffers import SCENE
from ..errors import SceneError
from ..memo import MEMO, estimate_nbytes
from ..passdef import Output, Pass, param
from ..registry import register_pass
from ..scene import Scene, load_scene
from ..scene.builtin import BUILTIN_PREFIX
from ..scene.framing import orbit_camera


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


def _still_valid(entry: tuple[tuple | None, Scene]) -> bool:
    return entry[0] is not None and _signature(entry[1]) == entry[0]


def _nbytes(entry: tuple[tuple | None, Scene]) -> int:
    # The objects' arrays, and about as much again for the world-space geometry the first
    # render flattens them into.  Decoded texture files are counted under "texture".
    return 2 * estimate_nbytes(entry[1].objects)


def _loaded(source: str, load: Any) -> Scene:
    """``load(source)``, kept in the process memo (kind ``"scene"``) while none of the files it
    read has changed.

    Re-running a graph keys its scene node on the scene's content; without the memo, every run
    would re-parse every mesh just to find that nothing changed (~1 s for a 1M-triangle PLY).
    The key is the source's absolute path; which files a scene reads is known only once it is
    parsed, so a held scene is checked by the ``(mtime, size)`` of each of them, and one whose
    files changed (or vanished) is loaded again and replaces it.
    """
    key = source if source.startswith(BUILTIN_PREFIX) else os.path.abspath(os.path.expanduser(source))

    def build() -> tuple[tuple | None, Scene]:
        scene = load(source)
        return _signature(scene), scene

    return MEMO.get_or_build("scene", key, build, valid=_still_valid, nbytes=_nbytes)[1]


@register_pass("scene")
class ScenePass(Pass):
    """Load a scene file (or ``builtin:NAME``) and feed it into the graph.

    With ``path`` empty the graph's own ``scene`` is used (``--scene`` overrides it, and so
    does ``Executor.run(scene=...)``, with a path or a scene loaded in Python). Its cache key
    is the hash of the scene description and of every file it read, so editing a mesh
    re-renders and nothing else does.  Its consumers are keyed only by the scene *parts*
    they read (geometry, materials, lights, camera: ``docs/cache-and-dumps.md``), so moving
    the camera (``orbit_deg``, ``elevation_deg``: a turntable) re-runs only what reads it.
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
        orbit_deg: float = param(0.0, range=(-360.0, 360.0),
                                 doc="turn the camera this many degrees round the vertical axis through its "
                                     "target, from +Z towards +X (a turntable frame; 0 = keep)")
        elevation_deg: float = param(0.0, range=(-179.0, 179.0),
                                     doc="raise the camera this many degrees on the sphere about its target; "
                                         "its elevation must stay within (-90, 90) (0 = keep)")

    def _load(self) -> Scene:
        cached = getattr(self, "_scene", None)
        if cached is not None:
            return cached
        ctx = self.context
        source = ctx.scene_for(self.params.path) if ctx is not None else self.params.path
        if isinstance(source, Scene):  # Executor.run(scene=<Scene>): already loaded
            scene = source
        elif not source:
            raise SceneError("no scene to load", param="path",
                             hint='set "scene" in the graph, the node\'s "path" parameter, or pass --scene FILE')
        else:
            scene = _loaded(source, load_scene)
        p = self.params
        if p.orbit_deg or p.elevation_deg:
            scene = scene.with_camera(orbit_camera(scene.camera, p.orbit_deg, p.elevation_deg))
        if p.width or p.height or p.supersample != 1:
            w, h = p.width or scene.camera.width, p.height or scene.camera.height
            scene = scene.with_resolution(w * p.supersample, h * p.supersample)
        self._scene = scene
        return scene

    def cache_token(self) -> str:
        return self._load().content_key()

    def output_frames(self, frames: Any) -> dict[str, tuple[int, int]]:
        # The frame of every image rendered from the scene: its camera's (supersampled) size.
        camera = self._load().camera
        return {"scene": (camera.height, camera.width)}

    def early_output(self, port: str) -> Scene:
        # Loaded to key it: consumers are keyed by the parts they read of it.
        return self._load()

    def run(self) -> dict[str, Any]:
        return {"scene": self._load()}
