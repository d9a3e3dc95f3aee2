"""``scene``: the scene as a typed resource, keyed on the content of every file it reads."""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, ClassVar

from ..buffers import SCENE, BufferSpec
from ..errors import ParameterError, SceneError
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
    #: The parameter that renders only a window of the frame: the tiling driver
    #: (:mod:`rendergraph.tiling`) sets it per screen tile.
    windows_frame: ClassVar[str] = "window"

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
        window: tuple[int, int, int, int] = param(
            (0, 0, 0, 0), range=(0, 16384 * 16),
            doc="render only these pixels (x0, y0, width, height) of the (supersampled) image, each exactly "
                "as in the whole image; (0, 0, 0, 0) = all.  The tiling driver sets it per screen tile")

    @classmethod
    def plan_warnings(cls, node: Any, plan: Any) -> list[str]:
        """With ``supersample`` above 1 and nothing resolving the samples -- no node
        downstream whose pass sets ``resolves_supersample`` (the name of its factor
        parameter: ``resolve``, ``cryptomatte``) -- the requested images, which would come out
        ``supersample`` times the camera's size.  (With a resolve in the plan, asking for
        other outputs at the sample resolution too, a G-buffer's mask, is taken as meant.)
        And resolving nodes whose factor differs from ``supersample``."""
        factor = node.params.supersample
        if factor == 1:
            return []
        consumers = plan.consumers()
        reached: set[str] = set()
        mismatched: dict[str, int] = {}
        resolved = False
        stack = [node.id]
        while stack:
            for nid in consumers.get(stack.pop(), ()):
                if nid in reached or nid in mismatched:
                    continue
                consumer = plan.node(nid)
                param_name = getattr(consumer.pass_cls, "resolves_supersample", None)
                if param_name:  # past it, buffers are at the camera's size again
                    resolved = True
                    by = getattr(consumer.params, param_name)
                    if by != factor:
                        mismatched[nid] = by
                    continue
                reached.add(nid)
                stack.append(nid)
        out = [f"supersample={factor}, but node '{nid}' ({plan.node(nid).pass_cls.name}) resolves by a factor of {by}, "
               f"so its output is not at the camera's resolution; set its factor to {factor} too"
               for nid, by in mismatched.items()]
        unresolved = [] if resolved else [
            str(ref) for ref in plan.requested
            if ref.node in reached and isinstance(plan.node(ref.node).output_specs.get(ref.port), BufferSpec)]
        if unresolved:
            names = ", ".join(f"'{r}'" for r in unresolved)
            out.append(f"supersample={factor} renders {factor}x{factor} samples per pixel, and no resolve node turns "
                       f"them back into pixels before requested output{'s' if len(unresolved) > 1 else ''} {names}: "
                       f"{'they' if len(unresolved) > 1 else 'it'} will be {factor} times as wide and as tall as the "
                       f"camera's resolution; add a resolve node with factor {factor} where the samples should "
                       "become pixels (graphs/cryptomatte.json has one, 'aa', between the shading and the tonemap), "
                       "or leave supersample at 1")
        return out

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
            disk = ctx.disk_cache if ctx is not None else None  # None: the per-user mesh cache
            scene = _loaded(source, lambda s: load_scene(s, mesh_cache=disk))
        p = self.params
        if p.orbit_deg or p.elevation_deg:
            scene = scene.with_camera(orbit_camera(scene.camera, p.orbit_deg, p.elevation_deg))
        if p.width or p.height or p.supersample != 1:
            w, h = p.width or scene.camera.width, p.height or scene.camera.height
            scene = scene.with_resolution(w * p.supersample, h * p.supersample)
        if p.window[2] or p.window[3]:
            cam = scene.camera
            x0, y0, w, h = p.window
            if not (w >= 1 and h >= 1 and x0 + w <= cam.width and y0 + h <= cam.height):
                raise ParameterError(f"window {tuple(p.window)} is not inside the {cam.width}x{cam.height} image "
                                     f"(supersample {p.supersample} included)", param="window",
                                     hint="x0 + width and y0 + height at most the image's size, sizes >= 1; "
                                          "(0, 0, 0, 0) renders all of it")
            scene = scene.with_window(tuple(p.window))
        self._scene = scene
        return scene

    def cache_token(self) -> str:
        return self._load().content_key()

    def output_frames(self, frames: Any) -> dict[str, tuple[int, int]]:
        # The frame of every image rendered from the scene: its camera's (supersampled) size.
        _, _, w, h = self._load().camera.frame
        return {"scene": (h, w)}

    def files_read(self) -> list[str]:
        # The scene file first, then its meshes, MTL libraries, textures, glTF buffers.
        return [path for path, _ in self._load().source_files]

    def early_output(self, port: str) -> Scene:
        # Loaded to key it: consumers are keyed by the parts they read of it.
        return self._load()

    def run(self) -> dict[str, Any]:
        return {"scene": self._load()}
