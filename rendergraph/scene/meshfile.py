"""Reading mesh files through trimesh: OBJ (with MTL), glTF/GLB, PLY, STL, OFF, and Collada
(``.dae``, ``.zae``; needs pycollada) and 3MF (needs lxml), the ``formats`` extra.

Files are loaded with ``process=False`` so trimesh neither merges vertices nor drops the
file's normals and uv.  For OBJ that means one vertex per distinct ``v/vt/vn`` triple, which
is what a rasterizer wants (a vertex has one normal and one uv).  A file may hold several
parts -- one per ``usemtl`` in OBJ, one per node in glTF -- each with its own material and
node transform.

Nothing here repairs anything: :func:`read_mesh_file` returns raw arrays and
:func:`rendergraph.scene.validate.prepare_mesh` checks them.  Files an OBJ or MTL names are
found as :func:`rendergraph.scene.filerefs.find_file` says (Windows separators, another case);
a missing MTL library or a missing or unreadable texture is an error naming the file that
refers to it, unless the load's :class:`~rendergraph.scene.textures.TexturePolicy` says
``"flat"``: then the faces render with the default material (a library) or the material
with its flat colour (a texture), and the load says so in one warning.

A file that declares its up axis (Collada's ``<up_axis>``; 3MF, Z up by its specification)
is turned to rendergraph's +Y up here, in every part's transform (:attr:`MeshFile.up_axis`
says what it declared).
"""

from __future__ import annotations

import io
import logging
import re
import warnings
import zipfile
from functools import lru_cache
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rendergraph.errors import SceneError, SceneFileNotFoundError
from rendergraph.scene.placement import rotation_x, rotation_z
from rendergraph.scene.filerefs import find_file
from rendergraph.scene.textures import TexturePolicy
from rendergraph.scene.gltfcheck import check_data
from rendergraph.scene.gltfdoc import gltf_dependencies, gltf_materials, read_gltf_json, split_glb
from rendergraph.scene.model import Material
from rendergraph.scene.sniff import check_text, sniff_mesh
from rendergraph.scene.validate import SceneWarning

__all__ = ["MESH_FORMATS", "MeshPart", "MeshFile", "UndefinedMaterialWarning", "UP_TO_Y", "read_mesh_file",
           "read_mtl"]

#: Suffix -> trimesh file type.
MESH_FORMATS: dict[str, str] = {".obj": "obj", ".gltf": "gltf", ".glb": "glb", ".ply": "ply", ".stl": "stl",
                                ".off": "off", ".dae": "dae", ".zae": "zae", ".3mf": "3mf"}

#: trimesh file type -> (the module trimesh needs for it, the package to install).
OPTIONAL_READERS: dict[str, tuple[str, str]] = {"dae": ("collada", "pycollada"), "zae": ("collada", "pycollada"),
                                                "3mf": ("lxml", "lxml")}

#: Up axis -> the rotation that turns it to +Y (``(4, 4)``; right-handed: +Z up -> +Y, +Y -> -Z).
UP_TO_Y: dict[str, np.ndarray] = {"y": np.eye(4), "z": rotation_x(-90.0), "x": rotation_z(90.0)}

#: Unpacked size past which a zipped model (``.zae``, ``.3mf``) is refused before trimesh inflates it.
MAX_UNZIPPED_BYTES = 1 << 30


@dataclass
class MeshPart:
    """One triangle mesh of a file, before checking.

    Attributes:
        name: the part's name in the file (OBJ material group, glTF node), or the file stem.
        positions: ``(V, 3) float64`` in the part's own space.
        faces: ``(F, 3) int64``.
        normals: ``(V, 3) float64`` from the file, or ``None`` when it has none.
        uv: ``(V, 2) float64`` from the file (bottom-left origin), or ``None``.
        transform: ``(4, 4) float64`` the part's node transform within the file (identity
            except for glTF).
        material: key into :attr:`MeshFile.materials`, or ``None``.
    """

    name: str
    positions: NDArray[np.float64]
    faces: NDArray[np.int64]
    normals: NDArray[np.float64] | None
    uv: NDArray[np.float64] | None
    transform: NDArray[np.float64]
    material: str | None = None


@dataclass
class MeshFile:
    """What one mesh file holds.

    Attributes:
        path: the file.
        parts: its triangle meshes, at least one.
        materials: Phong materials it defines (MTL, glTF), by name.
        files: every file read, the mesh first (for content keys).
        trimesh_scene: trimesh's scene graph (glTF cameras are read from it).
        gltf_doc: a glTF's checked JSON document, ``None`` for other formats.
        repairs: what was repaired in the file's bytes (reported by the caller, in the file's
            one :class:`~rendergraph.scene.validate.MeshRepairWarning`).
        up_axis: the up axis the file declares (``"x"``, ``"y"``, ``"z"``: glTF says Y by its
            specification, 3MF Z, Collada in ``<up_axis>``), already turned to +Y in the parts'
            transforms; ``None`` when the format does not say (OBJ, PLY, STL, OFF).
    """

    path: Path
    parts: list[MeshPart]
    materials: dict[str, Material] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)
    trimesh_scene: Any = None
    gltf_doc: dict[str, Any] | None = None
    repairs: list[str] = field(default_factory=list)
    up_axis: str | None = None


def _trimesh() -> Any:
    # Imported on first use: trimesh takes ~0.4 s to import, and only mesh files need it (not
    # built-in scenes, not rendering).
    try:
        import trimesh
    except ImportError:  # pragma: no cover - trimesh is a dependency
        raise SceneError("reading mesh files needs trimesh", hint="pip install 'trimesh>=4'") from None
    return trimesh


def read_mesh_file(path: str | Path, *, display: str | None = None,
                   textures: TexturePolicy | None = None) -> MeshFile:
    """Read every triangle mesh in ``path``.

    Args:
        path: the mesh file; its suffix picks the format (:data:`MESH_FORMATS`).
        display: how to name the file in messages (defaults to ``str(path)``).
        textures: what to do with missing or unreadable textures (default: error).

    Raises:
        SceneFileNotFoundError: the file, an MTL it names, or a texture is missing.
        SceneError: unsupported format, a file trimesh cannot parse, no triangles in it, or a
            texture that cannot be decoded.
    """
    textures = textures or TexturePolicy()
    p = Path(path)
    shown = display or str(path)
    suffix = p.suffix.lower()
    if suffix not in MESH_FORMATS:
        raise SceneError(f"unsupported mesh format '{p.suffix or p.name}'", file=shown,
                         hint=f"use one of {', '.join(MESH_FORMATS)} (convert other formats, e.g. with Blender)")
    if not p.is_file():
        raise SceneFileNotFoundError("mesh file not found", file=shown, hint="check the path")
    fmt = MESH_FORMATS[suffix]
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise SceneError(f"cannot read the file ({exc.strerror or exc})", file=shown) from None
    # The bytes are checked first (format, encoding, sizes the header claims) and trimesh is
    # handed exactly the bytes that were checked.
    sniffed = sniff_mesh(data, fmt, shown)
    files = [p]
    materials: dict[str, Material] = {}
    obj_text = None
    libraries_missing = False
    up_axis = {"gltf": "y", "glb": "y", "3mf": "z"}.get(fmt)
    if fmt in OPTIONAL_READERS:
        _need_reader(fmt, shown)
        if fmt in ("zae", "3mf"):
            _check_zip(sniffed.data, shown)
        up_axis = _collada_up_axis(sniffed.data, fmt) if fmt != "3mf" else up_axis
    if fmt == "obj":
        obj_text = sniffed.text
        libraries, libraries_missing = _mtllibs(obj_text, p, shown, textures)
        for mtl in libraries:
            files.append(mtl)
            mats, images = read_mtl(mtl, textures=textures)
            materials.update(mats)
            files.extend(images)
    node_order: dict[str, int] = {}
    gltf_doc = None
    if fmt in ("gltf", "glb"):
        gltf_doc = read_gltf_json(p, shown)
        files.extend(gltf_dependencies(p, shown, gltf_doc))
        check_data(gltf_doc, p, shown, split_glb(data, shown)[1] if fmt == "glb" else None)
        nodes = gltf_doc.get("nodes", []) or []
        node_order = {n.get("name"): i for i, n in reversed(list(enumerate(nodes))) if isinstance(n, dict)}

    repairs = list(sniffed.repairs)
    if obj_text is not None:
        _check_obj_references(obj_text, shown, repairs)
    scene = _trimesh_scene(sniffed.data, p, fmt, shown, obj_text)

    parts = []
    to_y = UP_TO_Y[up_axis or "y"]
    # File order (glTF node order), not trimesh's graph order, so object order is predictable.
    for node in sorted(scene.graph.nodes_geometry, key=lambda n: (node_order.get(n, len(node_order)), str(n))):
        transform, geom_name = scene.graph[node]
        geom = scene.geometry[geom_name]
        if not hasattr(geom, "faces") or len(geom.faces) == 0:
            continue  # points and lines are not rendered
        part = _part(geom, str(node), to_y @ np.asarray(transform, dtype=np.float64), materials)
        if obj_text is not None and part.positions.shape[1:] != (3,):  # trimesh read "v 0 1" as 2-D
            raise SceneError(f"cannot parse the file: {_obj_syntax_error(obj_text) or 'vertices are not 3-D'}",
                             file=shown, hint="every 'v' line needs x, y and z; re-export it")
        parts.append(part)
    if not parts:
        kinds = sorted({_KINDS.get(type(g).__name__, type(g).__name__) for g in scene.geometry.values()})
        what = f"only {', '.join(kinds)}" if kinds else "nothing trimesh could read"
        raise SceneError(f"the mesh is empty: no triangles in the file ({what})", file=shown,
                         hint="check that it holds a triangle mesh, not only points or lines")
    if len(parts) == 1:
        parts[0].name = p.stem
    if gltf_doc is not None:
        gltf_materials(gltf_doc, p, shown, materials, textures)
    if obj_text is not None and not libraries_missing:  # a missing library's names are in its own message
        _warn_undefined_materials(obj_text, materials, [f for f in files[1:] if f.suffix.lower() == ".mtl"], shown)
    return MeshFile(p, parts, materials, files, scene, gltf_doc, repairs, up_axis)


def _need_reader(fmt: str, shown: str) -> None:
    """The optional package trimesh reads ``fmt`` with, or a :class:`SceneError` naming it."""
    module, package = OPTIONAL_READERS[fmt]
    try:
        __import__(module)
    except ImportError:
        what = "Collada" if fmt in ("dae", "zae") else "3MF"
        raise SceneError(f"reading {what} files needs {package}, which is not installed", file=shown,
                         hint=f"pip install 'rendergraph[formats]' (or pip install {package})") from None


def _check_zip(data: bytes, shown: str) -> None:
    """A zipped model (``.zae``, ``.3mf``) must be a readable zip whose members unpack to at
    most :data:`MAX_UNZIPPED_BYTES` (a zip bomb is refused before trimesh inflates it)."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            total = sum(i.file_size for i in z.infolist())
    except (zipfile.BadZipFile, EOFError, ValueError) as exc:
        raise SceneError(f"not a readable zip archive ({exc})", file=shown,
                         hint="a .zae or .3mf file is a zip archive; re-export it") from None
    if total > MAX_UNZIPPED_BYTES:
        raise SceneError(f"the archive unpacks to {total / 2**30:.1f} GiB, more than the "
                         f"{MAX_UNZIPPED_BYTES / 2**30:.0f} GiB a model is allowed", file=shown,
                         hint="check the file; re-export it without the extra data")


_UP_AXIS = re.compile(rb"<up_axis>\s*([XYZ])_UP\s*</up_axis>")


def _collada_up_axis(data: bytes, fmt: str) -> str:
    """A Collada document's ``<up_axis>`` (Y, the specification's default, when it has none)."""
    if fmt == "zae":
        try:
            with zipfile.ZipFile(io.BytesIO(data)) as z:
                names = [n for n in z.namelist() if n.lower().endswith(".dae")]
                data = z.read(names[0])[:1 << 16] if names else b""
        except (zipfile.BadZipFile, EOFError, ValueError, KeyError):
            return "y"  # trimesh reports the damage
    match = _UP_AXIS.search(data[:1 << 16])  # <asset> comes first in the document
    return match.group(1).decode().lower() if match else "y"


#: trimesh geometry classes, as a user would say them.
_KINDS = {"PointCloud": "vertices without faces", "Path3D": "lines", "Path2D": "lines",
          "Trimesh": "vertices without faces"}


def _trimesh_scene(data: bytes, p: Path, fmt: str, shown: str, obj_text: str | None) -> Any:
    """trimesh's scene of ``data`` (the file's checked bytes); its failures said in our words."""
    tm = _trimesh()
    from trimesh.resolvers import FilePathResolver  # part of trimesh, imported with it above

    # trimesh logs (rather than raises) on some malformed input; its messages are not ours.
    log = logging.getLogger("trimesh")
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        # The resolver finds MTL, .bin and image files next to the file, as a path load would,
        # spelled as filerefs.find_file allows (so trimesh groups faces by the MTL's materials).
        resolver = _lenient_resolver(FilePathResolver)(str(p))
        return tm.load_scene(io.BytesIO(data), file_type=fmt, resolver=resolver, process=False)
    except IndexError as exc:
        raise _index_error(obj_text, shown, exc) from None
    except Exception as exc:  # trimesh raises anything from ValueError to struct.error on bad input
        where = _obj_syntax_error(obj_text) if obj_text is not None else None
        said = str(exc) if isinstance(exc, ValueError) else f"{type(exc).__name__}: {exc}"
        reason = where or (said if str(exc) else
                           f"trimesh's {fmt.upper()} reader failed ({type(exc).__name__}) without saying why")
        raise SceneError(f"cannot parse the file: {reason}", file=shown,
                         hint="check that it really is a valid file of that format; re-export it") from None
    finally:
        log.setLevel(level)


@lru_cache(maxsize=1)
def _lenient_resolver(base: type) -> type:
    """trimesh's :class:`FilePathResolver` looking files up with :func:`find_file` first."""

    class LenientResolver(base):  # type: ignore[misc, valid-type]
        def get(self, name: str) -> bytes:
            found = find_file(Path(self.parent), name)
            if found is not None:
                return found.read_bytes()
            return super().get(name)

    return LenientResolver


def _part(geom: Any, node: str, transform: NDArray[np.float64], materials: dict[str, Material]) -> MeshPart:
    normals = None
    if "vertex_normals" in geom._cache:  # only the file's own normals are cached after process=False
        normals = np.asarray(geom.vertex_normals, dtype=np.float64)
    uv = None
    visual = getattr(geom, "visual", None)
    material_name = None
    if visual is not None and getattr(visual, "kind", None) == "texture":
        if visual.uv is not None and len(visual.uv) == len(geom.vertices):
            uv = np.asarray(visual.uv, dtype=np.float64)
        mat = getattr(visual, "material", None)
        name = getattr(mat, "name", None) if mat is not None else None
        if name and name not in materials:
            converted = _from_trimesh_material(name, mat)
            if converted is not None:
                materials[name] = converted
        # An OBJ without MTL gets trimesh's placeholder "material_0": no material of ours.
        material_name = name if name in materials else None
    return MeshPart(node, np.asarray(geom.vertices, dtype=np.float64), np.asarray(geom.faces, dtype=np.int64),
                    normals, uv, transform, material_name)


def _from_trimesh_material(name: str, mat: Any) -> Material | None:
    """A glTF PBR material approximated as Phong (base colour -> diffuse; roughness -> shininess).

    glTF files then refine it from the file's own JSON (:func:`rendergraph.scene.gltfdoc.gltf_materials`).
    """
    base = getattr(mat, "baseColorFactor", None)
    if base is None:
        if type(mat).__name__ != "PBRMaterial":
            return None  # e.g. trimesh's placeholder for an OBJ without MTL
        base = [1.0, 1.0, 1.0, 1.0]  # glTF's default base colour (a texture-only material)
    rgb = np.asarray(base, dtype=np.float64)[:3]
    if rgb.max() > 1.0:  # trimesh stores uint8 factors
        rgb = rgb / 255.0
    metallic = float(getattr(mat, "metallicFactor", None) or 0.0)
    rough = getattr(mat, "roughnessFactor", None)
    rough = 1.0 if rough is None else float(rough)
    specular = 0.04 * (1.0 - metallic) + rgb * metallic
    shininess = float(np.clip(2.0 / max(rough, 0.05) ** 4 - 2.0, 1.0, 1000.0))
    return Material(name, diffuse=rgb * (1.0 - metallic), specular=specular, shininess=shininess)


def _mtllibs(text: str, obj: Path, shown: str, policy: TexturePolicy) -> tuple[list[Path], bool]:
    """The MTL files the OBJ's ``mtllib`` lines name, and whether one of them is missing.

    A line names one file (spaces allowed) or several separated by spaces, as the format
    allows; a missing one is reported to ``policy`` (an error, or in ``flat`` mode part of its
    one warning, naming the materials the OBJ uses).
    """
    out: list[Path] = []
    missing = False
    if "mtllib" not in text:  # a whole-text regex scan costs ~50 ms on a 10 MB file
        return out, missing
    for match in re.finditer(r"^[ \t]*mtllib[ \t]+(.+?)[ \t]*$", text, re.MULTILINE):
        written = match.group(1)
        whole = find_file(obj.parent, written)
        names = [written] if whole is not None or " " not in written.strip() else written.split()
        for name in names:
            mtl = whole if whole is not None else find_file(obj.parent, name)
            if mtl is None:
                missing = True
                used = sorted(set(re.findall(r"^[ \t]*usemtl[ \t]+(.+?)[ \t]*$", text, re.MULTILINE)))
                uses = (f"; the faces of {', '.join(repr(u) for u in used[:10])}"
                        + (f" and {len(used) - 10} more" if len(used) > 10 else "")) if used else ""
                policy.report(f"material library '{name}' not found (looked in {obj.parent}){uses}", file=shown,
                              missing=True, kind="library",
                              hint="copy the .mtl file next to the OBJ or remove the mtllib line")
            elif mtl not in out:
                out.append(mtl)
    return out, missing


#: MTL texture options and how many numbers follow each (``None``: one to three).
_MAP_OPTIONS: dict[str, int | None] = {"-blendu": 1, "-blendv": 1, "-bm": 1, "-boost": 1, "-cc": 1, "-clamp": 1,
                                       "-imfchan": 1, "-mm": 2, "-o": None, "-s": None, "-t": None, "-texres": 1,
                                       "-type": 1}


def _map_statement(args: list[str]) -> tuple[dict[str, list[str]], str]:
    """A ``map_*`` statement's options (``{"-bm": ["0.5"]}``) and its file name: what follows
    the options, spaces included (the last word is always part of the name)."""
    options: dict[str, list[str]] = {}
    i, last = 0, len(args) - 1
    while i < last and args[i].lower() in _MAP_OPTIONS:
        count = _MAP_OPTIONS[args[i].lower()]
        j = i + 1
        while j < last and j - i - 1 < (count or 3) and (count is not None or _is_number(args[j])):
            j += 1
        options[args[i].lower()] = args[i + 1:j]
        i = j
    return options, " ".join(args[i:])


def _is_number(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


def read_mtl(path: Path, *, textures: TexturePolicy | None = None) -> tuple[dict[str, Material], list[Path]]:
    """Phong materials of an MTL file, and the texture files they use.

    Reads ``newmtl``, ``Ka``, ``Kd``, ``Ks``, ``Ns``, ``map_Kd`` (sRGB base colour) and
    ``map_Bump`` / ``bump`` / ``norm`` (a tangent-space normal map, or a height map when the
    image has one channel; ``-bm s`` sets ``normal_scale``); other statements and options
    are ignored.  Each texture is decoded once here, so an unreadable image fails the load.

    Raises:
        SceneFileNotFoundError: a texture it names does not exist (unless ``textures`` is flat).
        SceneError: a texture cannot be decoded (unless ``textures`` is flat).
    """
    policy = textures or TexturePolicy()
    materials: dict[str, Material] = {}
    textures: list[Path] = []
    current: dict[str, Any] | None = None

    def close() -> None:
        if current is not None:
            try:
                materials[current["name"]] = Material(**current)
            except SceneError as exc:
                raise SceneError(str(exc), file=str(path), hint="fix the material's values") from None

    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SceneError(f"cannot read the material library ({exc.strerror or exc})", file=str(path)) from None
    text = check_text(data, "mtl", str(path))
    for lineno, raw in enumerate(text.splitlines(), 1):
        words = raw.split("#", 1)[0].split()
        if not words:
            continue
        key, args = words[0].lower(), words[1:]
        if key == "newmtl":
            close()
            current = {"name": " ".join(args) or f"material{len(materials)}"}
            continue
        if current is None:
            continue
        if key in ("ka", "kd", "ks", "ns") and args:
            try:
                values = [float(a) for a in args[:3]]
            except ValueError:
                raise SceneError(f"line {lineno}: cannot read {raw.strip()!r}", file=str(path),
                                 hint="colours are three numbers, Ns one number") from None
            if key == "ns":
                current["shininess"] = max(values[0], 1e-3)
            else:
                current[{"ka": "ambient", "kd": "diffuse", "ks": "specular"}[key]] = (
                    values if len(values) == 3 else values[0])
        elif key in ("map_kd", "map_bump", "bump", "norm") and args:
            options, name = _map_statement(args)  # options such as "-bm 1.0" come first
            label = f"line {lineno}: material '{current['name']}': "
            texture = find_file(path.parent, name) if name else None
            if texture is None:
                policy.report(f"{label}texture '{name}' not found (looked in {path.parent})" if name else
                              f"{label}{words[0]} names no file", file=str(path),
                              missing=True, hint="add the image or remove the line")
                continue
            textures.append(texture)
            is_normal = key != "map_kd"
            if not policy.usable(texture, srgb=not is_normal, normal_map=is_normal, message=label, file=str(path)):
                continue
            current["normal_texture" if is_normal else "diffuse_texture"] = texture
            if is_normal and "-bm" in options:
                try:
                    current["normal_scale"] = float(options["-bm"][0])
                except (IndexError, ValueError):
                    raise SceneError(f"line {lineno}: cannot read the -bm value in {raw.strip()!r}", file=str(path),
                                     hint="write -bm 1.0") from None
    close()
    return materials, textures


def _index_error(obj_text: str | None, shown: str, exc: IndexError) -> SceneError:
    """Locate the OBJ face that trimesh choked on; other formats report trimesh's message."""
    if obj_text is not None:
        counts = {"v": 0, "vt": 0, "vn": 0}
        kinds = ("v", "vt", "vn")
        for lineno, line in enumerate(obj_text.splitlines(), 1):
            words = line.split()
            if not words:
                continue
            if words[0] in counts:
                counts[words[0]] += 1
            elif words[0] == "f":
                for corner in words[1:]:
                    for kind, ref in zip(kinds, corner.split("/")):
                        if not ref:
                            continue
                        try:
                            i = int(ref)
                        except ValueError:
                            continue
                        if i == 0 or i > counts[kind] or -i > counts[kind]:
                            return SceneError(
                                f"line {lineno}: face index out of range: {kind} index {i}, but only "
                                f"{counts[kind]} '{kind}' lines come before it", file=shown,
                                hint="OBJ indices start at 1 and may only refer to earlier lines; re-export it")
    return SceneError(f"face index out of range ({exc})", file=shown, hint="re-export the file")


# A face corner whose v, vt or vn index is 0 (OBJ counts from 1), which trimesh would read as
# -1, the last vertex.  Searched as a bare token, and only when the text holds such a token at
# all (str.find runs at memory speed; exporters write coordinates as "0.000000"), then
# confirmed per hit to lie on a face line.
_ZERO_TOKEN = re.compile(r"(?<=[ \t/])-?0+(?=[/ \t\r\n]|\Z)")
_ZERO_HINTS = (" 0 ", " 0\n", " 0\r", " 0/", "/0", "\t0")


def _has_statement(text: str, keyword: str) -> bool:
    """Whether some line starts with ``keyword`` and a space or tab."""
    return (text.startswith(keyword + " ") or f"\n{keyword} " in text or f"\n{keyword}\t" in text
            or re.search(rf"^[ \t]+{keyword}[ \t]", text, re.MULTILINE) is not None)


def _first_face(text: str) -> tuple[bool, bool, int, int]:
    """Whether the first face's first corner names a vt and a vn, its line and its offset
    (``0, -1`` when no line starts with ``f``).

    OBJ files keep one corner form (``v``, ``v/vt``, ``v//vn``, ``v/vt/vn``) throughout.
    """
    if text.startswith("f "):
        at = 0
    else:
        at = text.find("\nf ") + 1
        if at == 0:
            return False, False, 0, -1
    end = text.find("\n", at)
    corner = text[at + 2:end if end >= 0 else None].split()[:1]
    refs = corner[0].split("/") if corner else []
    return len(refs) > 1 and refs[1] != "", len(refs) > 2 and refs[2] != "", text.count("\n", 0, at) + 1, at


def _check_obj_references(text: str, shown: str, repairs: list[str]) -> None:
    """Face indices of 0 are errors; faces naming vt or vn in a file without any are repaired
    (trimesh ignores them; said once); an incomplete last line is repaired -- with whole-text
    scans, no loop over the lines of a well-formed file."""
    uses_vt, uses_vn, line, at = _first_face(text)
    faces = text[at:] if at >= 0 else text  # from the first face on: the vertices are not searched
    if any(hint in faces for hint in _ZERO_HINTS):
        for match in _ZERO_TOKEN.finditer(faces):
            start = faces.rfind("\n", 0, match.start()) + 1
            head = faces[start:match.start()]
            if head.lstrip().startswith("f") and "#" not in head:
                raise _index_error(text, shown, IndexError("index 0"))
    for refers, kind, what in ((uses_vt, "vt", "texture coordinates"), (uses_vn, "vn", "normals")):
        if refers and not _has_statement(text, kind):
            repairs.append(f"faces refer to {what} ('{kind}', first on line {line}) but the file has none: "
                           f"ignored them")
    # A file cut short mid-line (a failed copy or download) leaves a last statement trimesh
    # skips; an OBJ has no counts to tell otherwise, so say it is probably truncated.
    body = text.rstrip()
    start = body.rfind("\n") + 1
    if _obj_syntax_error(body[start:]) is not None:
        statement = " ".join(body[start:].split())[:40]
        repairs.append(f"the last line (line {body.count(chr(10)) + 1}, '{statement}') is incomplete, as if the file "
                       "were cut short: ignored it")


#: OBJ statements whose arguments are numbers: statement -> (fewest numbers, what they are).
_OBJ_NUMBERS = {"v": (3, "coordinates"), "vn": (3, "normal components"), "vt": (1, "texture coordinates")}


def _obj_syntax_error(text: str) -> str | None:
    """The first OBJ line whose numbers or face corners cannot be read, described; ``None`` if none."""
    for lineno, line in enumerate(text.splitlines(), 1):
        words = line.split("#", 1)[0].split()
        if not words:
            continue
        shown = " ".join(words)[:60]
        if words[0] in _OBJ_NUMBERS:
            need, what = _OBJ_NUMBERS[words[0]]
            if len(words) - 1 < need:
                return f"line {lineno}: '{shown}' has {len(words) - 1} of the {need} {what} it needs"
            for w in words[1:]:
                try:
                    float(w)
                except ValueError:
                    return f"line {lineno}: '{shown}': {w!r} is not a number"
        elif words[0] == "f":
            if len(words) < 4:
                corners = f"{len(words) - 1} corner{'s' if len(words) != 2 else ''}"
                return f"line {lineno}: '{shown}' has {corners}; a face needs at least 3"
            for corner in words[1:]:
                refs = corner.split("/")
                if len(refs) > 3 or not refs[0] or not all(r == "" or r.lstrip("-").isdigit() for r in refs):
                    return f"line {lineno}: '{shown}': face corner {corner!r} is not v, v/vt, v//vn or v/vt/vn"
    return None


class UndefinedMaterialWarning(SceneWarning):
    """An OBJ's ``usemtl`` names a material no MTL file defines; those faces get the default material."""


def _warn_undefined_materials(text: str, materials: dict[str, Material], libraries: list[Path], shown: str) -> None:
    """One warning naming every ``usemtl`` (with its first line) that no MTL defines."""
    missing: dict[str, int] = {}
    if "usemtl" not in text:
        return
    for match in re.finditer(r"^[ \t]*usemtl[ \t]+(.+?)[ \t]*$", text, re.MULTILINE):
        name = match.group(1)
        if name not in materials and name not in missing:
            missing[name] = text.count("\n", 0, match.start()) + 1
    if not missing:
        return
    listed = ", ".join(f"'{n}' (line {line})" for n, line in missing.items())
    if libraries:
        names = [f"'{n}'" for n in materials]
        defined = ", ".join(names[:10]) + (f" and {len(names) - 10} more" if len(names) > 10 else "")
        where = f"in {', '.join(p.name for p in libraries)} (defined: {defined or 'none'})"
    else:
        where = "anywhere: the file has no mtllib line"
    warnings.warn(UndefinedMaterialWarning(
        f"{shown}: usemtl {listed} names no material {where}; those faces render with the default material"),
        stacklevel=3)
