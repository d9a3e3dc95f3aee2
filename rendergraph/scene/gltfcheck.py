"""Checking a glTF 2.0 document before anything reads it: every index in range, every accessor
inside its buffer, every vertex index inside its mesh.

A glTF is a web of integer indices (a material names a texture, the texture an image, the
image a buffer view, the view a buffer).  Read without checks, a bad index does damage far
from where it is: ``-1`` silently picks the *last* texture (Python's negative indexing), an
index past the end raises ``IndexError`` inside trimesh, a string where a list belongs raises
``AttributeError: 'str' object has no attribute 'get'``.  :func:`check_document` checks the
document's structure and :func:`check_data` its binary data; each problem is a
:class:`~rendergraph.errors.SceneError` that names the file and the JSON path of the value,
e.g. ``materials[2].pbrMetallicRoughness.baseColorTexture.index = -1: not an index into
textures (the file has 3: 0 to 2)``.
"""

from __future__ import annotations

import base64
import binascii
import json
import math
from pathlib import Path
from typing import Any
from urllib.parse import unquote

import numpy as np

from rendergraph.errors import SceneError
from rendergraph.jsonfile import MAX_DEPTH

__all__ = ["check_document", "check_data", "COMPONENT_TYPES", "ELEMENT_SIZES"]

#: Top-level arrays of objects.
_ARRAYS = ("accessors", "animations", "buffers", "bufferViews", "cameras", "images", "materials", "meshes",
           "nodes", "samplers", "scenes", "skins", "textures")
#: accessor ``componentType`` -> numpy dtype (little-endian, as the spec says).
COMPONENT_TYPES = {5120: "<i1", 5121: "<u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
#: accessor ``type`` -> components per element.
ELEMENT_SIZES = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_INDEX_TYPES = (5121, 5123, 5125)
_HINT = "the file is damaged or was written by a broken exporter; re-export it"


def _json(value: Any) -> str:
    if isinstance(value, (list, dict)):
        return "a list" if isinstance(value, list) else "an object"
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."


class _Checker:
    def __init__(self, doc: Any, shown: str) -> None:
        self.doc = doc
        self.shown = shown

    def fail(self, path: str, message: str, hint: str = _HINT) -> SceneError:
        """``path = value: why`` when ``message`` starts with ``"= "``, else ``path: message``."""
        text = (f"{path} {message}" if message.startswith("= ") else f"{path}: {message}") if path else message
        return SceneError(text, file=self.shown, hint=hint, where=path)

    # -- values --------------------------------------------------------------------------

    def array(self, key: str) -> list[dict[str, Any]]:
        items = self.doc.get(key, [])
        if not isinstance(items, list):
            raise self.fail(key, f"must be a list of objects, got {_json(items)}")
        for i, item in enumerate(items):
            if not isinstance(item, dict):
                raise self.fail(f"{key}[{i}]", f"must be a JSON object, got {_json(item)}")
        return items

    def obj(self, value: Any, path: str) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(path, f"must be a JSON object, got {_json(value)}")
        return value

    def list_of(self, value: Any, path: str) -> list[Any]:
        if not isinstance(value, list):
            raise self.fail(path, f"must be a list, got {_json(value)}")
        return value

    def integer(self, value: Any, path: str, *, low: int = 0, high: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(path, f"= {_json(value)}: must be an integer")
        if value < low or (high is not None and value > high):
            rng = f">= {low}" if high is None else f"in [{low}, {high}]"
            raise self.fail(path, f"= {value}: must be {rng}")
        return value

    def number(self, value: Any, path: str, *, low: float | None = None, high: float | None = None,
               low_open: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.fail(path, f"= {_json(value)}: must be a finite number")
        if (low is not None and (value < low or (low_open and value == low))) or (high is not None and value > high):
            rng = f"{'(' if low_open else '['}{'-inf' if low is None else low:g}, {'inf' if high is None else high:g}]"
            raise self.fail(path, f"= {value:g}: must be in {rng}")
        return float(value)

    def numbers(self, value: Any, n: int, path: str) -> list[float]:
        if not isinstance(value, list) or len(value) != n:
            got = f"{len(value)} of them" if isinstance(value, list) else _json(value)
            raise self.fail(path, f"must be a list of {n} numbers, got {got}")
        return [self.number(v, f"{path}[{k}]") for k, v in enumerate(value)]

    def index(self, value: Any, path: str, target: str) -> int:
        """``value`` must index the top-level array ``target``."""
        n = len(self.doc.get(target) or [])
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(path, f"= {_json(value)}: must be an integer index into {target}")
        if not 0 <= value < n:
            have = f"the file has {n}: 0 to {n - 1}" if n else "the file has none"
            raise self.fail(path, f"= {value}: not an index into {target} ({have})")
        return value

    def opt_index(self, obj: dict[str, Any], key: str, path: str, target: str) -> int | None:
        return self.index(obj[key], f"{path}.{key}", target) if key in obj else None


def check_document(doc: Any, shown: str, *, glb: bool = False) -> None:
    """Check a parsed glTF document's structure: types, indices, the node hierarchy.

    Args:
        doc: the parsed JSON.
        shown: the file, for messages.
        glb: the document came from a ``.glb`` (buffer 0 may then omit its ``uri``).

    Raises:
        SceneError: the first problem, naming its JSON path.
    """
    c = _Checker(doc, shown)
    if not isinstance(doc, dict):
        raise c.fail("", f"not a valid glTF file: the JSON holds {_json(doc)}, not an object", hint="re-export it")
    asset = doc.get("asset")
    if asset is not None:
        c.obj(asset, "asset")
        version = asset.get("version")
        if version is not None and (not isinstance(version, str) or not version.startswith("2.")):
            raise c.fail("asset.version", f"= {_json(version)}: only glTF 2.0 is read",
                         hint="convert it to glTF 2.0 (e.g. with Blender)")
    arrays = {key: c.array(key) for key in _ARRAYS}

    # The data layer first: meshes refer to accessors' types, which are then known to be valid.
    for i, accessor in enumerate(arrays["accessors"]):
        _accessor(c, accessor, f"accessors[{i}]", arrays["bufferViews"])
    for i, view in enumerate(arrays["bufferViews"]):
        where = f"bufferViews[{i}]"
        b = c.index(view.get("buffer"), f"{where}.buffer", "buffers")
        offset = c.integer(view.get("byteOffset", 0), f"{where}.byteOffset")
        length = c.integer(view.get("byteLength"), f"{where}.byteLength", low=1)
        if "byteStride" in view:
            c.integer(view["byteStride"], f"{where}.byteStride", low=4, high=252)
        have = arrays["buffers"][b].get("byteLength")
        if isinstance(have, int) and not isinstance(have, bool) and offset + length > have:
            raise c.fail(where, f"bytes {offset} to {offset + length} lie outside buffers[{b}], which has {have} bytes")
    for i, buffer in enumerate(arrays["buffers"]):
        where = f"buffers[{i}]"
        c.integer(buffer.get("byteLength"), f"{where}.byteLength", low=1)
        if "uri" in buffer:
            if not isinstance(buffer["uri"], str):
                raise c.fail(f"{where}.uri", f"= {_json(buffer['uri'])}: must be a string")
        elif not (glb and i == 0):
            raise c.fail(where, "has no uri (only the first buffer of a .glb may live in the file itself)")
    if "scene" in doc:
        c.index(doc["scene"], "scene", "scenes")
    for i, scene in enumerate(arrays["scenes"]):
        for k, n in enumerate(c.list_of(scene.get("nodes", []), f"scenes[{i}].nodes")):
            c.index(n, f"scenes[{i}].nodes[{k}]", "nodes")
    _nodes(c, arrays["nodes"])
    for i, mesh in enumerate(arrays["meshes"]):
        _mesh(c, mesh, f"meshes[{i}]", arrays["accessors"])
    for i, material in enumerate(arrays["materials"]):
        _material(c, material, f"materials[{i}]")
    for i, texture in enumerate(arrays["textures"]):
        c.opt_index(texture, "source", f"textures[{i}]", "images")
        c.opt_index(texture, "sampler", f"textures[{i}]", "samplers")
    for i, image in enumerate(arrays["images"]):
        where = f"images[{i}]"
        if "uri" in image and not isinstance(image["uri"], str):
            raise c.fail(f"{where}.uri", f"= {_json(image['uri'])}: must be a string")
        c.opt_index(image, "bufferView", where, "bufferViews")
        if "uri" not in image and "bufferView" not in image:
            raise c.fail(where, "has neither a uri nor a bufferView")
    for i, sampler in enumerate(arrays["samplers"]):
        for key in ("magFilter", "minFilter", "wrapS", "wrapT"):
            if key in sampler:
                c.integer(sampler[key], f"samplers[{i}].{key}")
    for i, camera in enumerate(arrays["cameras"]):
        _camera(c, camera, f"cameras[{i}]")
    for i, skin in enumerate(arrays["skins"]):
        where = f"skins[{i}]"
        for k, j in enumerate(c.list_of(skin.get("joints", []), f"{where}.joints")):
            c.index(j, f"{where}.joints[{k}]", "nodes")
        c.opt_index(skin, "inverseBindMatrices", where, "accessors")
        c.opt_index(skin, "skeleton", where, "nodes")
    for i, animation in enumerate(arrays["animations"]):
        where = f"animations[{i}]"
        samplers = c.list_of(animation.get("samplers", []), f"{where}.samplers")
        for k, s in enumerate(samplers):
            s = c.obj(s, f"{where}.samplers[{k}]")
            c.index(s.get("input"), f"{where}.samplers[{k}].input", "accessors")
            c.index(s.get("output"), f"{where}.samplers[{k}].output", "accessors")
        for k, ch in enumerate(c.list_of(animation.get("channels", []), f"{where}.channels")):
            ch = c.obj(ch, f"{where}.channels[{k}]")
            s = ch.get("sampler")
            if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s < len(samplers):
                raise c.fail(f"{where}.channels[{k}].sampler", f"= {_json(s)}: not an index into {where}.samplers "
                             f"({len(samplers)} of them)")
            target = c.obj(ch.get("target"), f"{where}.channels[{k}].target")
            c.opt_index(target, "node", f"{where}.channels[{k}].target", "nodes")


def _nodes(c: _Checker, nodes: list[dict[str, Any]]) -> None:
    parent: dict[int, int] = {}
    for i, node in enumerate(nodes):
        where = f"nodes[{i}]"
        for k, child in enumerate(c.list_of(node.get("children", []), f"{where}.children")):
            child = c.index(child, f"{where}.children[{k}]", "nodes")
            if child == i:
                raise c.fail(f"{where}.children[{k}]", f"= {child}: a node cannot be its own child")
            if child in parent and parent[child] != i:
                raise c.fail(f"{where}.children[{k}]", f"= {child}: nodes[{child}] is already a child of "
                             f"nodes[{parent[child]}]; a glTF node has one parent at most")
            parent[child] = i
        c.opt_index(node, "mesh", where, "meshes")
        c.opt_index(node, "camera", where, "cameras")
        c.opt_index(node, "skin", where, "skins")
        if "matrix" in node:
            c.numbers(node["matrix"], 16, f"{where}.matrix")
        for key, n in (("translation", 3), ("rotation", 4), ("scale", 3)):
            if key in node:
                c.numbers(node[key], n, f"{where}.{key}")
    # With one parent each, a cycle is a walk upwards that comes back; bound the depth too, as
    # every walk down the hierarchy (trimesh's, ours) is proportional to it.
    for start in parent:
        seen = {start}
        n = start
        while n in parent:
            n = parent[n]
            if n in seen:
                raise c.fail(f"nodes[{start}]", "is its own ancestor: the node hierarchy has a cycle")
            seen.add(n)
            if len(seen) > MAX_DEPTH:
                raise c.fail(f"nodes[{start}]", f"is nested more than {MAX_DEPTH} levels deep in the node hierarchy")


def _mesh(c: _Checker, mesh: dict[str, Any], where: str, accessors: list[dict[str, Any]]) -> None:
    primitives = c.list_of(mesh.get("primitives"), f"{where}.primitives")
    for k, prim in enumerate(primitives):
        path = f"{where}.primitives[{k}]"
        prim = c.obj(prim, path)
        attributes = c.obj(prim.get("attributes"), f"{path}.attributes")
        for name, a in attributes.items():
            c.index(a, f"{path}.attributes.{name}", "accessors")
        c.opt_index(prim, "indices", path, "accessors")
        c.opt_index(prim, "material", path, "materials")
        mode = c.integer(prim.get("mode", 4), f"{path}.mode", high=6)
        for t, target in enumerate(c.list_of(prim.get("targets", []), f"{path}.targets")):
            for name, a in c.obj(target, f"{path}.targets[{t}]").items():
                c.index(a, f"{path}.targets[{t}].{name}", "accessors")
        if "POSITION" in attributes:
            acc = accessors[attributes["POSITION"]]
            if acc.get("type") != "VEC3" or acc.get("componentType") != 5126:
                raise c.fail(f"{path}.attributes.POSITION", f"accessors[{attributes['POSITION']}] is "
                             f"{_json(acc.get('type'))} of componentType {_json(acc.get('componentType'))}; "
                             "positions must be VEC3 float (5126)")
        if "indices" in prim:
            acc = accessors[prim["indices"]]
            if acc.get("type") != "SCALAR" or acc.get("componentType") not in _INDEX_TYPES:
                raise c.fail(f"{path}.indices", f"accessors[{prim['indices']}] is {_json(acc.get('type'))} of "
                             f"componentType {_json(acc.get('componentType'))}; indices must be SCALAR unsigned "
                             "integers (5121, 5123 or 5125)")
        if mode == 4:  # triangles: whole triangles only
            counted = accessors[prim["indices"]] if "indices" in prim else (
                accessors[attributes["POSITION"]] if "POSITION" in attributes else None)
            count = counted.get("count") if counted is not None else None
            if isinstance(count, int) and not isinstance(count, bool) and count % 3:
                what = "indices" if "indices" in prim else "vertices (no indices)"
                raise c.fail(path, f"{count} {what} do not make whole triangles (a multiple of 3)")


def _material(c: _Checker, material: dict[str, Any], where: str) -> None:
    pbr = material.get("pbrMetallicRoughness", {})
    c.obj(pbr, f"{where}.pbrMetallicRoughness")
    if "baseColorFactor" in pbr:
        for k, v in enumerate(c.numbers(pbr["baseColorFactor"], 4, f"{where}.pbrMetallicRoughness.baseColorFactor")):
            if not 0.0 <= v <= 1.0:
                raise c.fail(f"{where}.pbrMetallicRoughness.baseColorFactor[{k}]", f"= {v:g}: must be in [0, 1]")
    for key in ("metallicFactor", "roughnessFactor"):
        if key in pbr:
            c.number(pbr[key], f"{where}.pbrMetallicRoughness.{key}", low=0.0, high=1.0)
    if "emissiveFactor" in material:
        c.numbers(material["emissiveFactor"], 3, f"{where}.emissiveFactor")
    # Every textureInfo, core or extension: a "...Texture" key whose value is an object.
    stack: list[tuple[str, Any]] = [(where, material)]
    while stack:
        path, value = stack.pop()
        if not isinstance(value, dict):
            continue
        for key, item in value.items():
            sub = f"{path}.{key}"
            if key.endswith("Texture") or key.endswith("Texture_"):
                info = c.obj(item, sub)
                c.index(info.get("index"), f"{sub}.index", "textures")
                if "texCoord" in info:
                    c.integer(info["texCoord"], f"{sub}.texCoord")
                if "scale" in info:
                    c.number(info["scale"], f"{sub}.scale")
                if "strength" in info:
                    c.number(info["strength"], f"{sub}.strength")
            elif isinstance(item, dict):
                stack.append((sub, item))


def _accessor(c: _Checker, acc: dict[str, Any], where: str, views: list[dict[str, Any]]) -> None:
    ctype = acc.get("componentType")
    if isinstance(ctype, bool) or ctype not in COMPONENT_TYPES:
        raise c.fail(f"{where}.componentType", f"= {_json(ctype)}: must be one of "
                     f"{', '.join(map(str, COMPONENT_TYPES))}")
    kind = acc.get("type")
    if kind not in ELEMENT_SIZES:
        raise c.fail(f"{where}.type", f"= {_json(kind)}: must be one of {', '.join(ELEMENT_SIZES)}")
    count = c.integer(acc.get("count"), f"{where}.count", low=1)
    offset = c.integer(acc.get("byteOffset", 0), f"{where}.byteOffset")
    for key in ("min", "max"):
        if key in acc:
            c.numbers(acc[key], ELEMENT_SIZES[kind], f"{where}.{key}")
    if "sparse" in acc:
        sparse = c.obj(acc["sparse"], f"{where}.sparse")
        c.integer(sparse.get("count"), f"{where}.sparse.count", low=1)
        for part in ("indices", "values"):
            info = c.obj(sparse.get(part), f"{where}.sparse.{part}")
            c.index(info.get("bufferView"), f"{where}.sparse.{part}.bufferView", "bufferViews")
    if "bufferView" not in acc:
        return  # all zeros (or sparse only), as the spec says
    v = c.index(acc["bufferView"], f"{where}.bufferView", "bufferViews")
    view = views[v]
    element = ELEMENT_SIZES[kind] * np.dtype(COMPONENT_TYPES[ctype]).itemsize
    stride = view.get("byteStride", element)
    length = view.get("byteLength")
    if not (isinstance(stride, int) and isinstance(length, int)):
        return  # reported when the buffer views are checked
    if stride < element:
        raise c.fail(f"bufferViews[{v}].byteStride", f"= {stride}: smaller than the {element}-byte elements of "
                     f"{where}")
    need = offset + stride * (count - 1) + element
    if need > length:
        raise c.fail(where, f"{count} {kind} elements from byte {offset} (stride {stride}) need {need} bytes, but "
                     f"bufferViews[{v}] holds {length}")


def _camera(c: _Checker, camera: dict[str, Any], where: str) -> None:
    kind = camera.get("type")
    if kind not in ("perspective", "orthographic"):
        raise c.fail(f"{where}.type", f"= {_json(kind)}: must be \"perspective\" or \"orthographic\"")
    spec = c.obj(camera.get(kind), f"{where}.{kind}")
    path = f"{where}.{kind}"
    if kind == "perspective":
        c.number(spec.get("yfov"), f"{path}.yfov", low=0.0, high=math.pi, low_open=True)
        if "aspectRatio" in spec:
            c.number(spec["aspectRatio"], f"{path}.aspectRatio", low=0.0, low_open=True)
    else:
        for key in ("xmag", "ymag"):
            c.number(spec.get(key), f"{path}.{key}")
    znear = c.number(spec.get("znear"), f"{path}.znear", low=0.0, low_open=kind == "perspective")
    if "zfar" in spec:
        zfar = c.number(spec["zfar"], f"{path}.zfar", low=0.0, low_open=True)
        if zfar <= znear:
            raise c.fail(path, f"zfar ({zfar:g}) must be greater than znear ({znear:g})")


# -- binary data ---------------------------------------------------------------------------


def _buffer(c: _Checker, i: int, base: Path, bin_chunk: bytes | None) -> bytes:
    buffer = c.doc["buffers"][i]
    where = f"buffers[{i}]"
    uri = buffer.get("uri")
    if uri is None:
        data = bin_chunk if bin_chunk is not None else b""
        if bin_chunk is None:
            raise c.fail(where, "has no uri and the .glb has no BIN chunk")
    elif uri.startswith("data:"):
        header, _, payload = uri.partition(",")
        try:
            data = base64.b64decode(payload, validate=True) if header.endswith(";base64") else \
                unquote(payload).encode("latin-1")
        except (binascii.Error, ValueError, UnicodeEncodeError) as exc:
            raise c.fail(f"{where}.uri", f"the data: URI does not decode ({exc})") from None
    else:
        try:
            data = (base / unquote(uri)).read_bytes()
        except OSError as exc:
            raise c.fail(f"{where}.uri", f"cannot read '{uri}' ({exc.strerror or exc})",
                         hint="keep the .bin file next to the .gltf") from None
    if len(data) < buffer["byteLength"]:
        raise c.fail(where, f"holds {len(data)} bytes, but its byteLength says {buffer['byteLength']}",
                     hint="the .bin file is truncated or belongs to another export; re-export it")
    return data


def check_data(doc: dict[str, Any], path: Path, shown: str, bin_chunk: bytes | None = None) -> None:
    """Check what the document's binary data holds: every buffer as long as it says, and every
    triangle's vertex indices inside its primitive's vertices.

    Call after :func:`check_document`.  ``bin_chunk`` is a ``.glb``'s BIN chunk.

    Raises:
        SceneError: naming the buffer, or the primitive and the first bad index.
    """
    c = _Checker(doc, shown)
    buffers: dict[int, bytes] = {}

    def buffer(i: int) -> bytes:
        if i not in buffers:
            buffers[i] = _buffer(c, i, path.parent, bin_chunk)
        return buffers[i]

    for i in range(len(doc.get("buffers") or [])):
        buffer(i)
    accessors = doc.get("accessors") or []
    views = doc.get("bufferViews") or []
    for m, mesh in enumerate(doc.get("meshes") or []):
        for k, prim in enumerate(mesh["primitives"]):
            if "indices" not in prim or "POSITION" not in prim["attributes"]:
                continue
            acc = accessors[prim["indices"]]
            n_vertices = accessors[prim["attributes"]["POSITION"]]["count"]
            if "bufferView" not in acc or "sparse" in acc:
                continue  # all zeros, or patched by a sparse part: not read here
            view = views[acc["bufferView"]]
            dtype = np.dtype(COMPONENT_TYPES[acc["componentType"]])
            start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
            stride = view.get("byteStride", dtype.itemsize)
            count = acc["count"]
            raw = np.frombuffer(buffer(view["buffer"]), dtype=np.uint8, count=stride * (count - 1) + dtype.itemsize,
                                offset=start)
            elements = np.lib.stride_tricks.as_strided(raw, shape=(count, dtype.itemsize), strides=(stride, 1),
                                                       writeable=False)
            values = elements.copy().view(dtype).reshape(-1)
            bad = values >= n_vertices
            if bad.any():
                first = int(np.argmax(bad))
                raise c.fail(f"meshes[{m}].primitives[{k}].indices",
                             f"accessors[{prim['indices']}] holds vertex index {int(values[first])} (element {first}; "
                             f"{int(bad.sum())} such), but POSITION has {n_vertices} vertices")
