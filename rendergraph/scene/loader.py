"""Scene files: ``rendergraph.scene`` JSON (format in ``docs/scenes.md``), glTF, built-ins.

:func:`load_scene` is the one entry point: ``"builtin:teapot"``, ``"x.json"``, ``"x.gltf"``
or ``"x.glb"``.  A JSON scene is checked completely before anything is built: unknown keys
(with a did-you-mean), wrong types, out-of-range values, missing files.  Every error is a
:class:`~rendergraph.errors.SceneError` whose message names the file and the place in it --
``camera.fov_y``, ``objects[2] ('lid').transform`` -- and ends with the fix.  Relative
paths are relative to the scene file's folder.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import os
import warnings
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from rendergraph.errors import SceneError, SceneFileNotFoundError
from rendergraph.jsonfile import parse_json
from rendergraph.textfile import decode_text
from rendergraph.scene.textures import MISSING_TEXTURE_MODES, TexturePolicy
from rendergraph.scene.builtin import BUILTIN_PREFIX, builtin_scene
from rendergraph.scene.framing import default_lights, default_rig_description, frame_bounds
from rendergraph.scene.geometry import world_bounds
from rendergraph.scene.gltf import gltf_scene, read_gltf
from rendergraph.scene.meshcache import MeshCache, load_mesh_file, resolve_mesh_cache
from rendergraph.scene.model import (
    FALLOFF_MODELS,
    Camera,
    Light,
    Material,
    MeshObject,
    Scene,
    file_sha256,
)
from rendergraph.scene.limits import MAX_COORDINATE, coordinate_problem, flattening_problem
from rendergraph.scene.placement import compose
from rendergraph.scene.primitives import PRIMITIVES, make_primitive
from rendergraph.cache import DiskCache
from rendergraph.scene.validate import SceneWarning, warn_repairs

__all__ = ["FORMAT", "VERSION", "LoadedScene", "NoLightsWarning", "load_scene", "load_scene_file", "load_scene_info",
           "scene_from_json"]

FORMAT = "rendergraph.scene"
VERSION = 1
#: Folders (separated by ``os.pathsep``) where a scene file's relative mesh and glTF paths are
#: also looked for, after the scene file's own folder: a library of meshes kept outside the
#: scene files' folders (``scenes/bunny.json`` names ``bunny.obj``, which is not shipped).
MESH_PATH_ENV = "RENDERGRAPH_MESH_PATH"

_TOP_KEYS = ("format", "version", "name", "description", "camera", "lights", "materials", "objects", "gltf",
             "missing_textures")
_CAMERA_KEYS = ("position", "target", "up", "fov_y", "near", "far", "resolution")
_LIGHT_KEYS = {
    "ambient": ("type", "name", "color", "intensity", "casts_shadows"),
    "directional": ("type", "name", "color", "intensity", "casts_shadows", "direction"),
    "point": ("type", "name", "color", "intensity", "casts_shadows", "position", "falloff"),
    "spot": ("type", "name", "color", "intensity", "casts_shadows", "position", "direction", "falloff", "inner_angle",
             "outer_angle"),
}
_MATERIAL_KEYS = ("name", "ambient", "diffuse", "specular", "shininess", "diffuse_texture", "normal_texture",
                  "normal_scale")
_OBJECT_KEYS = ("name", "mesh", "primitive", "material", "transform")
_TRANSFORM_KEYS = ("translate", "rotate", "scale", "matrix")
#: primitive -> its parameters; "teapot" is the Bezier teapot (``resolution`` = patch subdivisions).
_PRIMITIVE_PARAMS = {name: params for name, (_, params) in PRIMITIVES.items()}
_MAX_RESOLUTION = 16384


def load_scene(source: str | Path, *, resolution: tuple[int, int] | None = None,
               missing_textures: str | None = None, mesh_cache: MeshCache | DiskCache | bool | None = None) -> Scene:
    """Load a scene from a JSON scene file, a model file, or ``builtin:NAME``.

    Args:
        source: ``"builtin:teapot"``, or a path ending in ``.json`` (a scene file), ``.gltf``
            / ``.glb``, or a mesh file's suffix (``.obj``, ``.ply``, ``.stl``, ``.off``, ``.dae``,
            ``.zae``, ``.3mf``).
        resolution: ``(width, height)`` overriding the scene's own.
        missing_textures: ``"error"`` or ``"flat"`` (render a material whose texture is missing
            or unreadable with its flat colour, and faces whose MTL library is missing with the
            default material, with one :class:`~rendergraph.scene.textures.TextureFallbackWarning`).
            Overrides the default: a scene file's own ``missing_textures`` (default
            ``"error"``: its author named each file), ``"flat"`` for a model file (as Blender,
            MeshLab and trimesh open one).
        mesh_cache: where the binary copies of mesh files live
            (:mod:`rendergraph.scene.meshcache`): ``None`` (default) the per-user cache unless
            ``$RENDERGRAPH_MESH_CACHE=0``; ``False`` none; a
            :class:`~rendergraph.cache.DiskCache` (a run's ``--cache``) or a
            :class:`~rendergraph.scene.meshcache.MeshCache`.

    Raises:
        SceneFileNotFoundError: the file, or a file it refers to, does not exist.
        SceneError: anything else wrong with the input (the message says where and how to fix).
    """
    return load_scene_info(source, resolution=resolution, missing_textures=missing_textures,
                           mesh_cache=mesh_cache).scene


@dataclasses.dataclass(frozen=True)
class LoadedScene:
    """A loaded scene and what its file brought itself (what :func:`load_scene` made up is not).

    Attributes:
        scene: the scene.
        camera_from_file: the camera is the file's own (a scene file's ``camera``, a glTF
            camera, a built-in's), not one framing the bounds.
        lights_from_file: the lights are the file's own (a scene file's ``lights`` list, a
            built-in's), not the default rig.
        up_axis: the up axis the file declared and that was turned to +Y (``"y"`` for glTF,
            scene files and built-ins; ``"z"`` for 3MF; Collada's ``<up_axis>``), or ``None``
            when the format does not say (OBJ, PLY, STL, OFF).
    """

    scene: Scene
    camera_from_file: bool
    lights_from_file: bool
    up_axis: str | None


def load_scene_info(source: str | Path, *, resolution: tuple[int, int] | None = None,
                    missing_textures: str | None = None, lights: str = "warn",
                    mesh_cache: MeshCache | DiskCache | bool | None = None) -> LoadedScene:
    """:func:`load_scene`, saying which parts came from the file (:class:`LoadedScene`).

    ``lights`` is what a scene file without a ``lights`` key gets: ``"warn"`` (none, and a
    :class:`NoLightsWarning` naming the default rig) or ``"default"`` (the default rig, as if
    the file said ``"lights": "default"``).  Model files always get the default rig.
    """
    text = str(source)
    try:
        loaded = _load(text, missing_textures, lights, resolve_mesh_cache(mesh_cache))
    except SceneError as exc:
        if exc.file is None:  # e.g. the framing camera's complaint: say which scene it is about
            raise type(exc)(str(exc), file=text) from None
        raise
    if resolution is not None:
        loaded = dataclasses.replace(loaded, scene=loaded.scene.with_resolution(*resolution))
    return loaded


def _load(text: str, missing_textures: str | None, lights: str, mesh_cache: MeshCache | None) -> LoadedScene:
    if text.startswith(BUILTIN_PREFIX):
        return LoadedScene(builtin_scene(text), True, True, "y")
    path = Path(text).expanduser()
    suffix = path.suffix.lower()
    if suffix == ".json":
        builder = _scene_file_builder(path, missing_textures, lights, mesh_cache=mesh_cache)
        scene = builder.build(builder.data)
        return LoadedScene(scene, builder.had_camera, builder.had_lights, "y")
    if suffix in (".gltf", ".glb"):
        if not path.is_file():
            raise SceneFileNotFoundError("scene file not found", file=text, hint="check the path")
        scene, own_camera = gltf_scene(path, display=text, missing_textures=missing_textures or "flat", stacklevel=6)
        return LoadedScene(scene, own_camera, False, "y")
    if suffix in _MESH_SCENE_SUFFIXES:
        scene, up = _mesh_scene(path, text, missing_textures or "flat", mesh_cache)
        return LoadedScene(scene, False, False, up)
    raise SceneError(f"unsupported scene format '{path.suffix or path.name}'", file=text,
                     hint="use a rendergraph scene .json, a .gltf/.glb file, a mesh file (.obj, .ply, .stl, .off, "
                          ".dae, .zae, .3mf) or builtin:teapot")


_MESH_SCENE_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".dae", ".zae", ".3mf")


def _mesh_scene(path: Path, shown: str, missing_textures: str = "flat",
                mesh_cache: MeshCache | None = None) -> tuple[Scene, str | None]:
    """One mesh file as a scene: its materials (or a default), a framing camera, the default
    rig; and the up axis the file declared."""
    if not path.is_file():
        raise SceneFileNotFoundError("mesh file not found", file=shown, hint="check the path")
    builder = _Builder(path.parent, None, None, missing_textures, mesh_cache=mesh_cache)
    materials: list[Material] = []
    objects = builder.objects([{"name": path.stem, "mesh": path.name}], materials, {})
    builder.textures.warn(stacklevel=5)
    scene = Scene(frame_bounds(world_bounds(objects)), default_lights(), tuple(objects), tuple(materials),
                  tuple(builder.files), name=path.stem)
    return scene, builder.up_axes[0] if builder.up_axes else None


class NoLightsWarning(SceneWarning):
    """A scene file has no ``lights`` key, so it renders nearly black; the message names the default rig."""


def load_scene_file(path: str | Path, *, missing_textures: str | None = None,
                    mesh_cache: MeshCache | DiskCache | bool | None = None) -> Scene:
    """Read a ``rendergraph.scene`` JSON file (see ``docs/scenes.md``).

    ``missing_textures`` (``"error"`` / ``"flat"``) overrides the file's own setting.
    """
    builder = _scene_file_builder(Path(path), missing_textures, "warn", shown=str(path),
                                  mesh_cache=resolve_mesh_cache(mesh_cache))
    return builder.build(builder.data)


def _scene_file_builder(p: Path, missing_textures: str | None, lights: str, shown: str | None = None, *,
                        mesh_cache: MeshCache | None = None) -> _Builder:
    """The builder of a scene file, its JSON parsed (``builder.data``) but nothing built yet."""
    shown = shown or str(p)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise SceneFileNotFoundError("scene file not found", file=shown, hint="check the path") from None
    except OSError as exc:
        raise SceneError(f"cannot read the scene file: {exc}", file=shown) from None
    text = decode_text(raw, "scene", shown, SceneError, suffix="json")
    data = parse_json(text, source=shown, error=SceneError)
    builder = _Builder(p.parent, shown, file_sha256(p), missing_textures, lights=lights, mesh_cache=mesh_cache)
    builder.data = data
    return builder


def scene_from_json(data: Any, *, base_dir: str | Path = ".", source: str | None = None,
                    source_sha256: str | None = None, missing_textures: str | None = None,
                mesh_cache: MeshCache | DiskCache | bool | None = None) -> Scene:
    """Build a scene from parsed JSON.

    Args:
        data: the parsed document.
        base_dir: folder that relative paths are resolved against.
        source: the file name, for messages (``None`` for JSON built in code).
        source_sha256: the scene file's digest, recorded first in ``source_files``.
        missing_textures: ``"error"`` / ``"flat"``, overriding ``data["missing_textures"]``.
    """
    return _Builder(Path(base_dir), source, source_sha256, missing_textures,
                    mesh_cache=resolve_mesh_cache(mesh_cache)).build(data)


# -- value checks --------------------------------------------------------------------------


def _type_name(value: Any) -> str:
    return {bool: "a boolean", str: "a string", list: "a list", dict: "an object", type(None): "null",
            int: "a number", float: "a number"}.get(type(value), type(value).__name__)


def mesh_search_path() -> list[Path]:
    """The folders of ``$RENDERGRAPH_MESH_PATH`` (:data:`MESH_PATH_ENV`), in order; empty
    entries are skipped."""
    return [Path(p).expanduser() for p in os.environ.get(MESH_PATH_ENV, "").split(os.pathsep) if p]


class _Builder:
    def __init__(self, base_dir: Path, source: str | None, source_sha256: str | None,
                 missing_textures: str | None = None, *, lights: str = "warn",
                 mesh_cache: MeshCache | None = None) -> None:
        self.base_dir = base_dir
        self.mesh_cache = mesh_cache
        self.source = source
        self.missing_override = missing_textures
        self.textures = TexturePolicy(missing_textures or "error")
        self.files: list[tuple[str, str]] = []
        self.no_lights = lights  # what a file without "lights" gets: "warn" or "default"
        self.had_camera = self.had_lights = False
        self.up_axes: list[str | None] = []  # each mesh file's declared up axis, in order
        self.data: Any = None
        if source is not None and source_sha256 is not None:
            self.files.append((source, source_sha256))

    # errors ---------------------------------------------------------------------------

    def error(self, where: str, message: str, hint: str | None = None) -> SceneError:
        return SceneError(f"{where}: {message}" if where else message, file=self.source, hint=hint, where=where)

    def keys(self, obj: Any, allowed: Iterable[str], where: str, required: Iterable[str] = ()) -> dict[str, Any]:
        if not isinstance(obj, dict):
            raise self.error(where, f"must be a JSON object, got {_type_name(obj)}")
        allowed = tuple(allowed)
        for key in obj:
            if key not in allowed:
                close = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
                raise self.error(where, f"unknown key '{key}'",
                                 hint=f"did you mean '{close[0]}'?" if close else f"allowed keys: {', '.join(allowed)}")
        for key in required:
            if obj.get(key) is None:
                raise self.error(where, f"missing '{key}'")
        return obj

    def number(self, value: Any, where: str, *, low: float | None = None, high: float | None = None,
               low_open: bool = False, high_open: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.error(where, f"must be a finite number, got {json.dumps(value)}")
        v = float(value)
        too_low = low is not None and (v <= low if low_open else v < low)
        too_high = high is not None and (v >= high if high_open else v > high)
        if too_low or too_high:
            lo = "-inf" if low is None else f"{low:g}"
            hi = "inf" if high is None else f"{high:g}"
            interval = f"{'(' if low_open or low is None else '['}{lo}, {hi}{')' if high_open or high is None else ']'}"
            raise self.error(where, f"must be in {interval}, got {value:g}")
        return v

    def integer(self, value: Any, where: str, *, low: int = 1, high: int = _MAX_RESOLUTION) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(where, f"must be an integer, got {json.dumps(value)}")
        if not low <= value <= high:
            raise self.error(where, f"must be in [{low}, {high}], got {value}")
        return value

    def vector(self, value: Any, n: int, where: str) -> list[float]:
        if not isinstance(value, list) or len(value) != n:
            raise self.error(where, f"must be a list of {n} numbers, got {json.dumps(value)}")
        return [self.number(v, f"{where}[{i}]") for i, v in enumerate(value)]

    def colour(self, value: Any, where: str) -> list[float]:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return [self.number(value, where, low=0.0)] * 3
        if isinstance(value, list) and len(value) == 3:
            return [self.number(v, f"{where}[{i}]", low=0.0) for i, v in enumerate(value)]
        raise self.error(where, f"must be [r, g, b] or one grey factor, got {json.dumps(value)}",
                         hint="colours are linear RGB, each >= 0 (usually <= 1)")

    def boolean(self, value: Any, where: str) -> bool:
        if not isinstance(value, bool):
            raise self.error(where, f"must be true or false, got {json.dumps(value)}")
        return value

    def string(self, value: Any, where: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.error(where, f"must be a non-empty string, got {json.dumps(value)}")
        return value

    def file(self, value: Any, where: str, what: str) -> Path:
        """A mesh or glTF file: absolute, else next to the scene file, else in the folders of
        ``$RENDERGRAPH_MESH_PATH`` (:func:`mesh_search_path`), the first that exists."""
        rel = self.string(value, where)
        path = Path(rel).expanduser()
        if path.is_absolute():
            candidates = [path]
        else:
            candidates = [self.base_dir / path] + [folder / path for folder in mesh_search_path()]
        for candidate in candidates:
            if candidate.is_file():
                return candidate
        looked = ", ".join(str(c) for c in candidates)
        if path.is_absolute():
            hint = "check the path"
        elif len(candidates) > 1:
            hint = (f"put it in one of those folders, or add the folder that holds it to ${MESH_PATH_ENV} (relative "
                    "paths are looked for next to the scene file, then in each folder it lists)")
        else:
            hint = (f"put it there, or set {MESH_PATH_ENV} to the folder that holds it (relative paths are looked "
                    f"for next to the scene file, then in each folder ${MESH_PATH_ENV} lists)")
        raise SceneFileNotFoundError(f"{where}: {what} '{rel}' not found (looked for {looked})", file=self.source,
                                     hint=hint, where=where)

    def record(self, paths: Iterable[Path]) -> None:
        self.record_digests((p, None) for p in paths)

    def record_digests(self, files: Iterable[tuple[Path, str | None]]) -> None:
        """Record files read, with their SHA-256 when known already (else hashed here)."""
        seen = {p for p, _ in self.files}
        for p, digest in files:
            if str(p) not in seen:
                self.files.append((str(p), digest or file_sha256(p)))
                seen.add(str(p))

    # sections -------------------------------------------------------------------------

    def build(self, data: Any) -> Scene:
        if not isinstance(data, dict):
            raise self.error("", f"a scene file must hold a JSON object, got {_type_name(data)}")
        fmt = data.get("format")
        if fmt != FORMAT:
            hint = ("this is a graph file; pass it as the graph, not the scene" if fmt == "rendergraph.graph"
                    else f'scene files start with "format": "{FORMAT}", "version": {VERSION}')
            raise self.error("", "missing 'format'" if fmt is None else f"'format' is {json.dumps(fmt)}, not "
                             f"\"{FORMAT}\"", hint=hint)
        version = data.get("version")
        if version is None:
            raise self.error("", "missing 'version'", hint=f'add "version": {VERSION}')
        if isinstance(version, bool) or version != VERSION:
            raise self.error("", f"scene format version {json.dumps(version)} is not supported (this rendergraph "
                             f"reads version {VERSION})", hint="upgrade rendergraph or convert the file")
        self.keys(data, _TOP_KEYS, "the scene")
        for key in ("name", "description"):
            if key in data and not isinstance(data[key], str):
                raise self.error(key, f"must be a string, got {_type_name(data[key])}")
        if self.missing_override is None and data.get("missing_textures") is not None:
            mode = data["missing_textures"]
            if mode not in MISSING_TEXTURE_MODES:
                raise self.error("missing_textures", f"must be \"error\" or \"flat\", got {json.dumps(mode)}",
                                 hint="\"flat\" renders a material whose texture is missing or unreadable with its "
                                      "flat colour (one warning)")
            self.textures = TexturePolicy(mode)

        materials, by_name = self.materials(data.get("materials", []))
        camera = self.camera(data["camera"]) if data.get("camera") is not None else None
        objects = self.objects(data.get("objects", []), materials, by_name)
        gltf_camera = None
        if data.get("gltf") is not None:
            gltf_camera = self.gltf(data["gltf"], objects, materials)
        lights = self.scene_lights(data.get("lights"), bool(objects))
        self.had_camera = camera is not None or gltf_camera is not None
        if camera is None:
            bounds = world_bounds(objects)
            camera = gltf_camera(bounds, 512, None) if gltf_camera is not None else frame_bounds(bounds)
        self.textures.warn(stacklevel=5)
        return Scene(camera, tuple(lights), tuple(objects), tuple(materials), tuple(self.files),
                     name=data.get("name") or (Path(self.source).stem if self.source else ""))

    def camera(self, obj: Any) -> Camera:
        self.keys(obj, _CAMERA_KEYS, "camera", required=("position", "target"))
        position = self.vector(obj["position"], 3, "camera.position")
        target = self.vector(obj["target"], 3, "camera.target")
        if position == target:
            raise self.error("camera", "position and target are the same point", hint="move the target")
        up = self.vector(obj.get("up", [0.0, 1.0, 0.0]), 3, "camera.up")
        if not any(up):
            raise self.error("camera.up", "must not be the zero vector", hint="use [0, 1, 0]")
        fov = self.number(obj.get("fov_y", 45.0), "camera.fov_y", low=0.0, high=180.0, low_open=True, high_open=True)
        near = self.number(obj.get("near", 0.1), "camera.near", low=0.0, low_open=True)
        far = self.number(obj.get("far", 100.0), "camera.far", low=0.0, low_open=True)
        if near >= far:
            raise self.error("camera", f"near ({near:g}) must be less than far ({far:g})",
                             hint="near is the closest visible distance, e.g. 0.1; far the farthest, e.g. 100")
        res = obj.get("resolution", [512, 512])
        if not isinstance(res, list) or len(res) != 2:
            raise self.error("camera.resolution", f"must be [width, height], got {json.dumps(res)}")
        width = self.integer(res[0], "camera.resolution[0]")
        height = self.integer(res[1], "camera.resolution[1]")
        return Camera(position, target, up, fov, near, far, width, height)

    def scene_lights(self, value: Any, has_objects: bool) -> list[Light]:
        """The ``lights`` key: a list, ``"default"`` (the default rig), or absent (none: a
        warning when there is something to light, or the rig when the load asked for it)."""
        if value == "default" or (value is None and self.no_lights == "default"):
            return list(default_lights())
        if value is None:
            if has_objects:
                warnings.warn(NoLightsWarning(
                    f"{self.source or 'the scene'}: no \"lights\", so it renders nearly black; add \"lights\": "
                    f"\"default\" for the default rig ({default_rig_description()}) or list its lights "
                    "(\"lights\": [] says none, on purpose)"), stacklevel=6)
            return []
        self.had_lights = True
        return self.lights(value)

    def lights(self, items: Any) -> list[Light]:
        if not isinstance(items, list):
            raise self.error("lights", f"must be a list of light objects or \"default\" (the default rig), got "
                             f"{json.dumps(items) if isinstance(items, str) else _type_name(items)}")
        out = []
        for i, obj in enumerate(items):
            where = f"lights[{i}]"
            if not isinstance(obj, dict):
                raise self.error(where, f"must be a JSON object, got {_type_name(obj)}")
            kind = obj.get("type")
            if not isinstance(kind, str) or kind not in _LIGHT_KEYS:
                close = difflib.get_close_matches(str(kind), list(_LIGHT_KEYS), n=1, cutoff=0.5)
                raise self.error(where, "missing 'type'" if kind is None else f"unknown light type {json.dumps(kind)}",
                                 hint=f"did you mean '{close[0]}'?" if close else
                                 "use \"ambient\", \"directional\", \"point\" or \"spot\"")
            name = obj.get("name")
            if name is not None:
                where = f"lights[{i}] ('{self.string(name, where + '.name')}')"
            self.keys(obj, _LIGHT_KEYS[kind], where)
            args: dict[str, Any] = {
                "color": self.colour(obj.get("color", 1.0), f"{where}.color"),
                "intensity": self.number(obj.get("intensity", 1.0), f"{where}.intensity", low=0.0),
                "casts_shadows": self.boolean(obj.get("casts_shadows", False), f"{where}.casts_shadows"),
                "name": name or f"{kind}{i}",
            }
            if kind == "ambient" and args["casts_shadows"]:
                raise self.error(where, "an ambient light cannot cast shadows", hint="remove casts_shadows")
            if kind in ("directional", "spot"):
                self.keys(obj, _LIGHT_KEYS[kind], where, required=("direction",))
                direction = self.vector(obj["direction"], 3, f"{where}.direction")
                if not any(direction):
                    raise self.error(f"{where}.direction", "must not be the zero vector",
                                     hint="give the direction the light travels, e.g. [-1, -2, -1] for a sun high "
                                          "on the right")
                args["direction"] = direction
            if kind in ("point", "spot"):
                self.keys(obj, _LIGHT_KEYS[kind], where, required=("position",))
                args["position"] = self.vector(obj["position"], 3, f"{where}.position")
                args["falloff"] = self.falloff(obj.get("falloff", "inverse_square"), f"{where}.falloff")
            if kind == "spot":
                outer = self.number(obj.get("outer_angle", 45.0), f"{where}.outer_angle", low=0.0, high=90.0,
                                    low_open=True)
                inner = self.number(obj.get("inner_angle", 0.0), f"{where}.inner_angle", low=0.0, high=90.0)
                if inner > outer:
                    raise self.error(f"{where}.inner_angle", f"must not exceed outer_angle ({outer:g}), got {inner:g}",
                                     hint="the spot is full within inner_angle and fades to 0 at outer_angle")
                args["inner_angle"], args["outer_angle"] = inner, outer
            out.append(Light(kind, **args))
        return out

    def falloff(self, value: Any, where: str) -> tuple[float, float, float]:
        if isinstance(value, str):
            if value not in FALLOFF_MODELS:
                close = difflib.get_close_matches(value, list(FALLOFF_MODELS), n=1, cutoff=0.5)
                raise self.error(where, f"unknown falloff {json.dumps(value)}",
                                 hint=f"did you mean '{close[0]}'?" if close else
                                 f"use one of {', '.join(FALLOFF_MODELS)} or [constant, linear, quadratic]")
            return FALLOFF_MODELS[value]
        c, lin, q = self.vector(value, 3, where)
        if min(c, lin, q) < 0 or max(c, lin, q) == 0:
            raise self.error(where, f"attenuation [constant, linear, quadratic] must be >= 0 and not all zero, "
                             f"got {json.dumps(value)}")
        return (c, lin, q)

    def material(self, obj: Any, where: str, default_name: str | None = None) -> Material:
        self.keys(obj, _MATERIAL_KEYS, where, required=() if default_name else ("name",))
        name = self.string(obj["name"], f"{where}.name") if obj.get("name") is not None else default_name
        args: dict[str, Any] = {}
        for key in ("ambient", "diffuse", "specular"):
            if obj.get(key) is not None:
                args[key] = self.colour(obj[key], f"{where}.{key}")
        if obj.get("shininess") is not None:
            args["shininess"] = self.number(obj["shininess"], f"{where}.shininess", low=0.0, low_open=True)
        for key in ("diffuse_texture", "normal_texture"):
            if obj.get(key) is not None:
                path = self.texture_file(obj[key], f"{where}.{key}", normal_map=key == "normal_texture")
                if path is not None:
                    args[key] = path
        if obj.get("normal_scale") is not None:
            args["normal_scale"] = self.number(obj["normal_scale"], f"{where}.normal_scale")
        return Material(name, **args)  # type: ignore[arg-type]

    def texture_file(self, value: Any, where: str, *, normal_map: bool) -> Path | None:
        """A material's texture: it must exist and decode, else error (or ``None`` in flat mode)."""
        rel = self.string(value, where)
        path = Path(rel).expanduser()
        path = path if path.is_absolute() else self.base_dir / path
        if not path.is_file():
            self.textures.report(f"{where}: texture '{rel}' not found (looked for {path})", file=self.source,
                                 missing=True, hint="check the path; relative paths are relative to the scene file's "
                                                    "folder", where=where)
            return None
        self.record([path])
        ok = self.textures.usable(path, srgb=not normal_map, normal_map=normal_map, message=f"{where}: ",
                                  file=self.source, where=where)
        return path if ok else None

    def materials(self, items: Any) -> tuple[list[Material], dict[str, int]]:
        if not isinstance(items, list):
            raise self.error("materials", f"must be a list of material objects, got {_type_name(items)}")
        out: list[Material] = []
        by_name: dict[str, int] = {}
        for i, obj in enumerate(items):
            where = f"materials[{i}]"
            if isinstance(obj, dict) and isinstance(obj.get("name"), str):
                where = f"materials[{i}] ('{obj['name']}')"
            m = self.material(obj, where)
            if m.name in by_name:
                first = by_name[m.name]
                raise self.error(where, f"a material named '{m.name}' is already defined (materials[{first}])",
                                 hint="give every material a unique name")
            by_name[m.name] = len(out)
            out.append(m)
        return out, by_name

    def transform(self, obj: Any, where: str) -> np.ndarray:
        self.keys(obj, _TRANSFORM_KEYS, where)
        if obj.get("matrix") is not None:
            others = [k for k in obj if k != "matrix" and obj[k] is not None]
            if others:
                raise self.error(where, f"give either 'matrix' or translate/rotate/scale, not both (found "
                                 f"{', '.join(others)})", hint="fold them into the matrix, or drop the matrix")
            rows = obj["matrix"]
            if not isinstance(rows, list) or len(rows) != 4:
                raise self.error(f"{where}.matrix", "must be 4 rows of 4 numbers, [[m00, m01, m02, m03], ...]",
                                 hint="rows act on column vectors; the translation is the last column")
            m = np.array([self.vector(r, 4, f"{where}.matrix[{i}]") for i, r in enumerate(rows)])
            if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], atol=1e-12):
                raise self.error(f"{where}.matrix", f"must be affine: last row [0, 0, 0, 1], got {m[3].tolist()}",
                                 hint="is the matrix transposed? the translation belongs in the last column")
            m[3] = [0.0, 0.0, 0.0, 1.0]
        else:
            translate = self.vector(obj.get("translate", [0.0, 0.0, 0.0]), 3, f"{where}.translate")
            rotate = self.vector(obj.get("rotate", [0.0, 0.0, 0.0]), 3, f"{where}.rotate")
            scale_value = obj.get("scale", 1.0)
            if isinstance(scale_value, list):
                scale: Any = self.vector(scale_value, 3, f"{where}.scale")
            else:
                scale = self.number(scale_value, f"{where}.scale")
            m = compose(translate, rotate, scale)
        flat = flattening_problem(m)
        if flat:
            raise self.error(where, flat, hint="use non-zero scale factors")
        return m

    def objects(self, items: Any, materials: list[Material], by_name: dict[str, int]) -> list[MeshObject]:
        if not isinstance(items, list):
            raise self.error("objects", f"must be a list of object objects, got {_type_name(items)}")
        out: list[MeshObject] = []
        explicit = {o["name"] for o in items if isinstance(o, dict) and isinstance(o.get("name"), str)}
        taken: set[str] = set()
        default_material: list[int] = []
        for i, obj in enumerate(items):
            where = f"objects[{i}]"
            if not isinstance(obj, dict):
                raise self.error(where, f"must be a JSON object, got {_type_name(obj)}")
            if obj.get("name") is not None:
                name = self.string(obj["name"], f"{where}.name")
                if name in taken:
                    raise self.error(f"{where} ('{name}')", f"another object is already named '{name}'",
                                     hint="give every object a unique name")
                where = f"objects[{i}] ('{name}')"
            has_mesh, has_prim = obj.get("mesh") is not None, obj.get("primitive") is not None
            if has_mesh == has_prim:
                raise self.error(where, "give exactly one of 'mesh' (a file) and 'primitive'" if has_mesh else
                                 "needs a 'mesh' file or a 'primitive'",
                                 hint=f"primitives: {', '.join(_PRIMITIVE_PARAMS)}")
            kind = None
            if has_prim:
                kind = obj["primitive"]
                if not isinstance(kind, str) or kind not in _PRIMITIVE_PARAMS:
                    close = difflib.get_close_matches(str(kind), list(_PRIMITIVE_PARAMS), n=1, cutoff=0.5)
                    raise self.error(f"{where}.primitive", f"unknown primitive {json.dumps(kind)}",
                                     hint=f"did you mean '{close[0]}'?" if close else
                                     f"primitives: {', '.join(_PRIMITIVE_PARAMS)}")
            self.keys(obj, _OBJECT_KEYS + (_PRIMITIVE_PARAMS[kind] if kind else ()), where)
            transform = self.transform(obj["transform"], f"{where}.transform") if obj.get(
                "transform") is not None else np.eye(4)
            base = obj.get("name") or (Path(obj["mesh"]).stem if has_mesh and isinstance(obj["mesh"], str) else kind)
            name = obj.get("name") or _fresh(str(base), taken | explicit)

            material_index: int | None = None
            ref = obj.get("material")
            if isinstance(ref, str):
                if ref not in by_name:
                    close = difflib.get_close_matches(ref, list(by_name), n=1, cutoff=0.5)
                    raise self.error(f"{where}.material", f"material '{ref}' is not defined",
                                     hint=f"did you mean '{close[0]}'?" if close else
                                     "define it in \"materials\" or give the material inline as an object")
                material_index = by_name[ref]
            elif isinstance(ref, dict):
                m = self.material(ref, f"{where}.material", default_name=_fresh(name, set(by_name)))
                if m.name in by_name:
                    raise self.error(f"{where}.material", f"a material named '{m.name}' is already defined",
                                     hint="refer to it by name instead, or rename this one")
                by_name[m.name] = len(materials)
                material_index = len(materials)
                materials.append(m)
            elif ref is not None:
                raise self.error(f"{where}.material", f"must be a material name or an inline material object, got "
                                 f"{_type_name(ref)}")

            def default() -> int:
                if not default_material:
                    default_material.append(len(materials))
                    materials.append(Material(_fresh("default", set(by_name))))
                    by_name[materials[-1].name] = default_material[0]
                return default_material[0]

            if has_prim:
                params = {k: obj[k] for k in _PRIMITIVE_PARAMS[kind] if obj.get(k) is not None}
                for key, value in params.items():
                    if key in ("caps", "cap"):
                        self.boolean(value, f"{where}.{key}")
                    elif key in ("subdivisions", "segments", "rings", "resolution"):
                        self.integer(value, f"{where}.{key}", high=4096)
                    elif not isinstance(value, list):
                        self.number(value, f"{where}.{key}")
                try:
                    mesh = make_primitive(kind, **params)
                except SceneError as exc:
                    raise self.error(where, str(exc)) from None
                except (TypeError, ValueError) as exc:
                    takes = ", ".join(_PRIMITIVE_PARAMS[kind]) or "no parameters"
                    raise self.error(where, f"bad primitive parameters: {exc}", hint=f"{kind} takes {takes}") from None
                index = default() if material_index is None else material_index
                out.append(MeshObject(name, mesh.positions, mesh.faces, mesh.normals, mesh.uv, transform, index,
                                      self.source))
                taken.add(name)
                continue

            path = self.file(obj["mesh"], f"{where}.mesh", "mesh file")
            shown = str(path)
            mesh_file = load_mesh_file(path, display=shown, textures=self.textures, object_name=name,
                                       cache=self.mesh_cache)
            self.record_digests(mesh_file.files)
            self.up_axes.append(mesh_file.up_axis)
            multi = len(mesh_file.parts) > 1
            repairs = list(mesh_file.repairs)
            for part in mesh_file.parts:
                part_name = f"{name}/{part.name}" if multi else name
                if material_index is not None:
                    index = material_index
                elif part.material is not None:
                    key = f"{path.stem}:{part.material}"
                    if key not in by_name:
                        src = mesh_file.materials[part.material]
                        by_name[key] = len(materials)
                        materials.append(dataclasses.replace(src, name=key))
                    index = by_name[key]
                else:
                    index = default()
                if part.repairs:
                    repairs.append(f"mesh '{part_name}': " + "; ".join(part.repairs))
                out.append(MeshObject(part_name, part.positions, part.faces, part.normals, part.uv,
                                      transform @ part.transform, index, shown))
                taken.add(part_name)
            warn_repairs(shown, repairs, stacklevel=3)  # one warning per file, however many parts
        return out

    def gltf(self, value: Any, objects: list[MeshObject], materials: list[Material]) -> Any:
        path = self.file(value, "gltf", "glTF file")
        if path.suffix.lower() not in (".gltf", ".glb"):
            raise self.error("gltf", f"'{value}' is not a .gltf or .glb file",
                             hint="other mesh files go in \"objects\" as {\"mesh\": ...}")
        content = read_gltf(path, display=str(path), material_offset=len(materials), textures=self.textures)
        self.record(content.files)
        taken = {o.name for o in objects}
        names = {m.name for m in materials}
        for m in content.materials:
            new = _fresh(m.name, names)
            names.add(new)
            materials.append(dataclasses.replace(m, name=new))
        for o in content.objects:
            new = _fresh(o.name, taken)
            taken.add(new)
            objects.append(MeshObject(new, o.positions, o.faces, o.normals, o.uv, o.transform, o.material_index,
                                      o.source))
        return content.camera


def _fresh(base: str, taken: set[str]) -> str:
    """``base``, or ``base.2``, ``base.3``, ... whichever is not taken."""
    if base not in taken:
        return base
    k = 2
    while f"{base}.{k}" in taken:
        k += 1
    return f"{base}.{k}"
