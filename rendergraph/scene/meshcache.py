"""A content-keyed binary copy of every mesh file loaded: a second process skips the parse.

Parsing a mesh file and checking and repairing it (:func:`read_mesh_file`, then
:func:`~rendergraph.scene.validate.prepare_mesh` per part) costs about 1 s for a 1M-triangle
PLY, in every new process.  :func:`load_mesh_file` does that once and stores what came out --
every part's positions, faces, normals, uv, transform and material name, the file's materials,
its up axis and the repairs (re-issued as the same one warning on every load) -- as one entry of
a :class:`~rendergraph.cache.DiskCache`: a checksummed header naming the entry's key, and the
arrays uncompressed.  A later load of the same bytes reads the entry instead.

**The key** is a SHA-256 over the mesh file's SHA-256, its suffix (which picks the reader), the
missing-texture mode, the loader's code version (:func:`loader_version`: the source of this
module and of everything it imports, as pass keys follow their code, plus trimesh's and numpy's
versions) and :data:`ENTRY_VERSION`.  The files the mesh names (an OBJ's MTL libraries and the
textures they name, a glTF's buffers) are listed in the entry with their SHA-256 and checked
against the files now on disk before the entry is used: an edited MTL is a miss.  A texture
stays a separate file with its own path; the entry holds only its path.

Hashing costs what reading costs: SHA-256 of a 17.9 MB file is 12 ms here (the CPU has SHA
instructions; BLAKE2b takes 23 ms), beside 7 ms to read it (``benchmarks/mesh_cache.py``
prints both).  A stat-keyed shortcut (path, size, mtime, inode) would save those 19 ms but
trust a timestamp that ``cp -p``, ``rsync -t`` and an edit within the clock's granularity keep,
and the scene records every file's SHA-256 anyway (``Scene.source_files``, part of its content
key): so every load hashes the bytes, once, and the digest serves both.

**Not stored** (loaded from the file every time, as without the cache): loads that warned
about anything but repairs (a missing MTL library or texture rendered flat, ``usemtl`` of an
undefined material: fixing the files must take effect, and the warning must come from a real
load); materials holding decoded images (glTF embedded textures); files smaller than
:attr:`MeshCache.min_bytes` in all (parsing them costs about what reading an entry does).

**Where.**  In the run's disk cache when there is one (``--cache DIR``,
``Executor(cache_dir=...)``); otherwise in the per-user directory :func:`user_cache_dir`,
bounded by ``$RENDERGRAPH_MESH_CACHE_MB`` (default :data:`DEFAULT_MAX_BYTES`), least recently
used entries evicted first.  ``RENDERGRAPH_MESH_CACHE=0`` (or ``off``) turns it off, as does
``load_scene(..., mesh_cache=False)``.  A cache that cannot be used costs one
:class:`~rendergraph.cache.CacheWarning` and the load goes on without it; a damaged entry
(truncated, edited, another key's, another layout's) is reported, deleted and the file parsed
again.  ``docs/cache-and-dumps.md`` is the user's guide.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import warnings
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rendergraph.buffers import ResourceSpec
from rendergraph.cache import DiskCache
from rendergraph.atomic import atomic_write
from rendergraph.codeversion import closure_files, module_version
from rendergraph.errors import RenderGraphError
from rendergraph.scene.meshfile import read_mesh_file
from rendergraph.scene.model import Material
from rendergraph.scene.textures import Texture, TexturePolicy
from rendergraph.scene.validate import prepare_mesh

__all__ = ["CachedMeshFile", "LoadedPart", "MESH_FILE", "MeshCache", "cache_from_env", "load_mesh_file",
           "loader_version", "resolve_mesh_cache", "user_cache_dir"]

#: Bumped when the entry's layout (its arrays and metadata) changes.
ENTRY_VERSION = 1
#: The per-user cache's default bound.
DEFAULT_MAX_BYTES = 2 << 30
#: Files (the mesh and what it names) smaller than this in all are not stored.
MIN_BYTES = 256 << 10
#: ``0``/``off``/``no``/``false`` turns the mesh cache off outside ``--cache``.
ENV_SWITCH = "RENDERGRAPH_MESH_CACHE"
#: The per-user cache's bound in MiB.
ENV_MAX_MB = "RENDERGRAPH_MESH_CACHE_MB"
#: The per-user cache directory (before ``$XDG_CACHE_HOME/rendergraph``, ``~/.cache/rendergraph``).
ENV_DIR = "RENDERGRAPH_CACHE_DIR"

#: The entry's type in the disk cache's header (a resource no graph exchanges).
MESH_FILE = ResourceSpec("mesh_file", "rendergraph.scene.meshcache:CachedMeshFile",
                         doc="a mesh file after checking and repair (the mesh cache's entries)")


@dataclass(frozen=True)
class LoadedPart:
    """One part of a loaded mesh file, checked and repaired.

    Attributes:
        name: the part's name in the file (the file's stem when it has one part).
        positions, faces, normals, uv: as :class:`~rendergraph.scene.validate.PreparedMesh`.
        transform: ``(4, 4)`` the part's node transform within the file.
        material: key into :attr:`CachedMeshFile.materials`, or ``None``.
        repairs: :attr:`PreparedMesh.repairs`.
    """

    name: str
    positions: NDArray[np.float64]
    faces: NDArray[np.int32]
    normals: NDArray[np.float64]
    uv: NDArray[np.float64] | None
    transform: NDArray[np.float64]
    material: str | None
    repairs: tuple[str, ...]


@dataclass(frozen=True)
class CachedMeshFile:
    """What loading one mesh file gives the scene builder (and what the cache stores).

    Attributes:
        parts: the file's parts, checked and repaired.
        materials: the materials it defines, by name.
        files: every file read, the mesh first, with its SHA-256.
        repairs: repairs of the file's bytes (:attr:`MeshFile.repairs`).
        up_axis: :attr:`MeshFile.up_axis`.
        from_cache: whether this load was served by the cache.
    """

    parts: tuple[LoadedPart, ...]
    materials: dict[str, Material]
    files: tuple[tuple[Path, str], ...]
    repairs: tuple[str, ...]
    up_axis: str | None
    from_cache: bool = False

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for p in self.parts for a in (p.positions, p.faces, p.normals, p.uv, p.transform)
                   if a is not None)

    # The disk cache's resource protocol.  Paths are stored relative to the mesh's folder, so a
    # folder moved or copied whole keeps its entries.

    def to_payload(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        base = self.files[0][0].parent
        arrays: dict[str, np.ndarray] = {}
        parts = []
        for i, p in enumerate(self.parts):
            arrays[f"p{i}.positions"], arrays[f"p{i}.faces"] = p.positions, p.faces
            arrays[f"p{i}.normals"], arrays[f"p{i}.transform"] = p.normals, p.transform
            if p.uv is not None:
                arrays[f"p{i}.uv"] = p.uv
            parts.append({"name": p.name, "material": p.material, "repairs": list(p.repairs), "uv": p.uv is not None})
        materials = [_material_json(m, base) for m in self.materials.values()]
        files = [[_relative(path, base), digest] for path, digest in self.files]
        return arrays, {"version": ENTRY_VERSION, "parts": parts, "materials": materials, "files": files,
                        "repairs": list(self.repairs), "up_axis": self.up_axis}

    @classmethod
    def from_payload(cls, arrays: dict[str, np.ndarray], meta: Any) -> CachedMeshFile:
        # Relative paths stay relative here; load_mesh_file anchors them at the mesh's folder.
        if not isinstance(meta, dict) or meta.get("version") != ENTRY_VERSION:
            raise ValueError(f"mesh entry of version {meta.get('version') if isinstance(meta, dict) else None!r}, "
                             f"expected {ENTRY_VERSION}")
        parts = []
        for i, p in enumerate(meta["parts"]):
            faces = arrays[f"p{i}.faces"]
            if faces.dtype != np.int32 or faces.ndim != 2 or faces.shape[1:] != (3,):
                raise ValueError(f"part {i}'s faces are {faces.dtype} {faces.shape}")
            parts.append(LoadedPart(str(p["name"]), arrays[f"p{i}.positions"], faces, arrays[f"p{i}.normals"],
                                    arrays[f"p{i}.uv"] if p["uv"] else None, arrays[f"p{i}.transform"],
                                    p["material"], tuple(str(r) for r in p["repairs"])))
        if len(arrays) != sum(5 if p.uv is not None else 4 for p in parts):
            raise ValueError("the entry holds arrays of no part")
        materials = {m["name"]: _material_from_json(m) for m in meta["materials"]}
        files = tuple((Path(rel), str(digest)) for rel, digest in meta["files"])
        return cls(tuple(parts), materials, files, tuple(str(r) for r in meta["repairs"]), meta["up_axis"], True)


def _relative(path: Path, base: Path) -> str:
    try:
        return str(Path(path).relative_to(base))
    except ValueError:
        return str(path)


def _material_json(m: Material, base: Path) -> dict[str, Any]:
    return {"name": m.name, "ambient": m.ambient.tolist(), "diffuse": m.diffuse.tolist(),
            "specular": m.specular.tolist(), "shininess": m.shininess, "normal_scale": m.normal_scale,
            "diffuse_texture": None if m.diffuse_texture is None else _relative(m.diffuse_texture, base),
            "normal_texture": None if m.normal_texture is None else _relative(m.normal_texture, base)}


def _material_from_json(d: dict[str, Any]) -> Material:
    return Material(d["name"], ambient=d["ambient"], diffuse=d["diffuse"], specular=d["specular"],
                    shininess=d["shininess"], normal_scale=d["normal_scale"],
                    diffuse_texture=d["diffuse_texture"], normal_texture=d["normal_texture"])


def _anchored(entry: CachedMeshFile, base: Path) -> CachedMeshFile:
    """``entry`` with its relative paths made absolute at ``base`` (the mesh's folder now)."""

    def at(p: Path | Texture | None) -> Any:
        return p if p is None or isinstance(p, Texture) or Path(p).is_absolute() else base / p

    materials = {name: Material(m.name, ambient=m.ambient, diffuse=m.diffuse, specular=m.specular,
                                shininess=m.shininess, normal_scale=m.normal_scale,
                                diffuse_texture=at(m.diffuse_texture), normal_texture=at(m.normal_texture))
                 for name, m in entry.materials.items()}
    files = tuple((at(p), d) for p, d in entry.files)
    return CachedMeshFile(entry.parts, materials, files, entry.repairs, entry.up_axis, True)


# -- where entries live ---------------------------------------------------------------------------


def user_cache_dir() -> Path:
    """``$RENDERGRAPH_CACHE_DIR``, else ``$XDG_CACHE_HOME/rendergraph``, else ``~/.cache/rendergraph``."""
    given = os.environ.get(ENV_DIR)
    if given:
        return Path(given).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg).expanduser() if xdg else Path.home() / ".cache") / "rendergraph"


class MeshCache:
    """Where :func:`load_mesh_file` keeps its entries: a :class:`~rendergraph.cache.DiskCache`,
    and optionally a bound on the bytes its entries take (least recently used first out).

    Args:
        disk: the disk cache, or a directory to make one in.
        max_bytes: the bound; ``None`` for none (the run's own cache, which has no bound).
        min_bytes: files smaller than this in all are not stored.
    """

    def __init__(self, disk: DiskCache | str | os.PathLike[str], *, max_bytes: int | None = None,
                 min_bytes: int = MIN_BYTES) -> None:
        self.disk = disk if isinstance(disk, DiskCache) else DiskCache(disk)
        self.max_bytes = max_bytes
        self.min_bytes = min_bytes

    def get(self, key: str, where: str) -> CachedMeshFile | None:
        value = self.disk.get(key, MESH_FILE, where=where)
        if value is not None and self.max_bytes is not None:
            try:  # the entry's mtime is its last use, for eviction (atime is often not kept)
                os.utime(self.disk.path(key))
            except OSError:
                pass
        return value

    def put(self, key: str, value: CachedMeshFile, where: str) -> None:
        if self.disk.put(key, value, MESH_FILE, where=where) and self.max_bytes is not None:
            self.evict(keep=key)

    def entries(self) -> list[tuple[Path, os.stat_result]]:
        """The cache's entry files with their stat (a mesh cache of its own holds nothing else)."""
        out = []
        layout = self.disk.path("00").parent.parent
        for path in layout.glob("*/*.rgc"):
            if path.name.startswith("."):
                continue
            try:
                out.append((path, path.stat()))
            except OSError:
                pass
        return out

    def evict(self, keep: str | None = None) -> int:
        """Delete least recently used entries until the rest fit :attr:`max_bytes`; returns how
        many were deleted (never the entry of ``keep``, the one just stored)."""
        if self.max_bytes is None:
            return 0
        entries = sorted(self.entries(), key=lambda e: e[1].st_mtime_ns)
        total = sum(st.st_size for _, st in entries)
        deleted = 0
        for path, st in entries:
            if total <= self.max_bytes:
                break
            if keep is not None and path.stem == keep:
                continue
            try:
                path.unlink()
            except OSError:
                continue
            total -= st.st_size
            deleted += 1
        return deleted


def cache_from_env() -> MeshCache | None:
    """The per-user mesh cache (:func:`user_cache_dir`), or ``None`` when ``$RENDERGRAPH_MESH_CACHE``
    turns it off."""
    if os.environ.get(ENV_SWITCH, "").strip().lower() in ("0", "off", "no", "false"):
        return None
    mb = os.environ.get(ENV_MAX_MB, "").strip()
    try:
        max_bytes = int(float(mb) * (1 << 20)) if mb else DEFAULT_MAX_BYTES
    except ValueError:
        warnings.warn(f"${ENV_MAX_MB}={mb!r} is not a number of MiB; the mesh cache keeps its default bound "
                      f"({DEFAULT_MAX_BYTES >> 20} MiB)", RuntimeWarning, stacklevel=3)
        max_bytes = DEFAULT_MAX_BYTES
    return _user_cache(str(user_cache_dir() / "meshes"), max_bytes)


@lru_cache(maxsize=4)
def _user_cache(root: str, max_bytes: int) -> MeshCache:
    # One per process and directory, so a directory that cannot be used is reported once.
    return MeshCache(root, max_bytes=max_bytes)


def resolve_mesh_cache(mesh_cache: MeshCache | DiskCache | bool | None) -> MeshCache | None:
    """``load_scene``'s ``mesh_cache`` argument as a cache: ``None``/``True`` the per-user one
    (:func:`cache_from_env`), ``False`` none, a :class:`DiskCache` (the run's) wrapped unbounded."""
    if mesh_cache is None or mesh_cache is True:
        return cache_from_env()
    if mesh_cache is False:
        return None
    if isinstance(mesh_cache, DiskCache):
        return MeshCache(mesh_cache)
    return mesh_cache


# -- loading --------------------------------------------------------------------------------------


@lru_cache(maxsize=4)
def loader_version(memo_dir: str | None = None) -> str:
    """What the entries' keys say about the code that made them: this module's code version
    (it and everything it imports, :func:`~rendergraph.codeversion.module_version`) and the
    installed versions of trimesh and numpy.

    Hashing the ~30 modules' sources costs ~17 ms, a sixth of a cached load; with
    ``memo_dir`` the result is kept there in ``loader-version.json`` beside the size and
    mtime of every one of those files and reused while none of them changed (the test Python applies to
    its own ``.pyc`` files).
    """
    memo = Path(memo_dir) / "loader-version.json" if memo_dir else None
    if memo is not None:
        try:
            held = json.loads(memo.read_text())
            if all(_stat_of(Path(f)) == [size, mtime] for f, size, mtime in held["files"]):
                return str(held["version"])
        except (OSError, ValueError, KeyError, TypeError):
            pass
    version = f"{module_version(__name__)}/{_installed('trimesh')}/numpy-{np.__version__}"
    if memo is not None:
        files = [str(p) for p in closure_files(__name__)]
        try:
            with atomic_write(memo, "w") as fh:
                json.dump({"version": version, "files": [[f, *_stat_of(Path(f))] for f in files]}, fh)
        except (OSError, RenderGraphError):
            pass  # the memo only saves time
    return version


def _stat_of(path: Path) -> list[int]:
    st = path.stat()
    return [st.st_size, st.st_mtime_ns]


def _installed(name: str) -> str:
    """``name``'s distribution folder name (``trimesh-4.5.3.dist-info``), found beside the
    package without importing it or :mod:`importlib.metadata` (0.4 s and 50 ms: a cached
    load pays neither); its ``__init__.py``'s size and mtime when there is no such folder."""
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        spec = None
    if spec is None or not spec.origin:
        return f"{name}-none"
    package = Path(spec.origin).parent
    found = sorted(p.name for p in package.parent.glob(f"{name}-*.dist-info"))
    if found:
        return ",".join(found)
    st = Path(spec.origin).stat()
    return f"{name}-{st.st_size}-{st.st_mtime_ns}"


def _sha256(path: Path) -> str:
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def entry_key(digest: str, suffix: str, textures: str, memo_dir: str | None = None) -> str:
    """The key of the entry of a mesh file with SHA-256 ``digest``."""
    blob = json.dumps({"kind": "rendergraph.mesh-file", "entry": ENTRY_VERSION, "loader": loader_version(memo_dir),
                       "suffix": suffix.lower(), "missing_textures": textures, "sha256": digest}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def load_mesh_file(path: Path, *, display: str, textures: TexturePolicy, object_name: str,
                   cache: MeshCache | None) -> CachedMeshFile:
    """Read, check and repair every part of a mesh file -- or take it from ``cache``.

    Args:
        path: the mesh file.
        display: how to name it in messages.
        textures: the load's missing-texture policy.
        object_name: the scene object's name; a part is called ``object_name`` (one part) or
            ``object_name/part`` in error messages.
        cache: where entries live, or ``None`` for no cache.

    Raises whatever :func:`read_mesh_file` and :func:`prepare_mesh` raise.
    """
    digest = _sha256(path)
    key = entry_key(digest, path.suffix, textures.mode, str(cache.disk.root)) if cache is not None else ""
    if cache is not None:
        entry = cache.get(key, display)
        if entry is not None:
            entry = _anchored(entry, path.parent)
            if _dependencies_unchanged(entry, path):
                parts = entry.parts
                if len(parts) == 1 and parts[0].name != path.stem:  # named after the file, as read_mesh_file does
                    parts = (LoadedPart(path.stem, *_fields(parts[0])[1:]),)
                files = ((path, digest),) + entry.files[1:]
                return CachedMeshFile(parts, entry.materials, files, entry.repairs, entry.up_axis, True)
    before = (len(textures.problems), len(textures.libraries))
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        mesh_file = read_mesh_file(path, display=display, textures=textures)
    for w in said:  # issued as they were, from where they were
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
    files = [(path, digest)] + [(f, _sha256(f)) for f in mesh_file.files[1:]]
    multi = len(mesh_file.parts) > 1
    parts = []
    for part in mesh_file.parts:
        shown_name = f"{object_name}/{part.name}" if multi else object_name
        m = prepare_mesh(part.positions, part.faces, part.normals, part.uv, name=shown_name, file=display, warn=False)
        parts.append(LoadedPart(part.name, m.positions, m.faces, m.normals, m.uv,
                                np.asarray(part.transform, dtype=np.float64), part.material, tuple(m.repairs)))
    loaded = CachedMeshFile(tuple(parts), dict(mesh_file.materials), tuple(files), tuple(mesh_file.repairs),
                            mesh_file.up_axis)
    if cache is not None and not said and before == (len(textures.problems), len(textures.libraries)) \
            and not any(isinstance(t, Texture) for m in loaded.materials.values()
                        for t in (m.diffuse_texture, m.normal_texture)):
        size = 0
        for f, _ in files:
            try:
                size += f.stat().st_size
            except OSError:
                pass
        if size >= cache.min_bytes:
            cache.put(key, loaded, display)
    return loaded


def _fields(part: LoadedPart) -> tuple[Any, ...]:
    return (part.name, part.positions, part.faces, part.normals, part.uv, part.transform, part.material, part.repairs)


def _dependencies_unchanged(entry: CachedMeshFile, path: Path) -> bool:
    """Whether every file the entry's load read besides the mesh (MTL libraries, textures, glTF
    buffers) is still there with the same content."""
    for dep, digest in entry.files[1:]:
        try:
            if _sha256(Path(dep)) != digest:
                return False
        except OSError:
            return False
    return True
