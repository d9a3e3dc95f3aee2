"""What a glTF document says beyond trimesh's meshes: its JSON, external files, images and materials.

trimesh reads a glTF's meshes and node hierarchy (:mod:`rendergraph.scene.meshfile`); this
module reads the rest straight from the document: the files it depends on (for content
keys), the PBR factors trimesh rounds to 8 bits, and the ``baseColorTexture`` /
``normalTexture`` images with their samplers' wrap modes.  Both :mod:`~rendergraph.scene.meshfile`
and :mod:`~rendergraph.scene.gltf` use it.
"""

from __future__ import annotations

import base64
import dataclasses
import struct
from pathlib import Path
from typing import Any
from urllib.parse import unquote

import numpy as np

from rendergraph.errors import SceneError, SceneFileNotFoundError
from rendergraph.jsonfile import parse_json
from rendergraph.scene.gltfcheck import check_document
from rendergraph.scene.sniff import check_text
from rendergraph.scene.textures import GLTF_WRAP, Texture, TextureDecodeError, TexturePolicy
from rendergraph.scene.model import Material

__all__ = ["read_gltf_json", "split_glb", "gltf_camera", "gltf_dependencies", "gltf_materials", "node_matrix"]


def split_glb(data: bytes, shown: str) -> tuple[bytes, bytes | None]:
    """A ``.glb``'s JSON chunk and BIN chunk (``None`` without one), its container checked.

    Raises:
        SceneError: not a GLB, a version other than 2, or a header or chunk length the file's
            size cannot hold.
    """
    n = len(data)
    cut = "the file was cut short; re-export it"
    if n < 12:
        raise SceneError(f"truncated GLB: {n} bytes, less than its 12-byte header", file=shown, hint=cut)
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    if magic != b"glTF":
        text = data.lstrip()[:1] == b"{"
        raise SceneError(f"not a GLB file: it starts with {magic!r}, not b'glTF'", file=shown,
                         hint="it looks like a text glTF: rename it to .gltf" if text else
                         "check that it really is a .glb; re-export it")
    if version != 2:
        raise SceneError(f"GLB container version {version}; only glTF 2.0 (version 2) is read", file=shown,
                         hint="convert it to glTF 2.0 (e.g. with Blender)")
    if length > n:
        raise SceneError(f"truncated GLB: its header says {length} bytes, the file has {n}", file=shown, hint=cut)
    if length < 20:
        raise SceneError(f"the GLB has no JSON chunk (its header says {length} bytes)", file=shown, hint=cut)
    json_length, kind = struct.unpack_from("<I4s", data, 12)
    if kind != b"JSON":
        raise SceneError(f"the GLB's first chunk is {kind!r}, not JSON", file=shown, hint="re-export the file")
    if 20 + json_length > length:
        raise SceneError(f"truncated GLB: its JSON chunk says {json_length} bytes, but {length - 20} follow",
                         file=shown, hint=cut)
    chunk = data[20:20 + json_length]
    rest = 20 + json_length
    binary = None
    if rest + 8 <= length:
        bin_length, kind = struct.unpack_from("<I4s", data, rest)
        if kind == b"BIN\x00":
            if rest + 8 + bin_length > length:
                raise SceneError(f"truncated GLB: its BIN chunk says {bin_length} bytes, but {length - rest - 8} "
                                 "follow", file=shown, hint=cut)
            binary = data[rest + 8:rest + 8 + bin_length]
    return chunk, binary


def read_gltf_json(path: Path, shown: str | None = None) -> dict[str, Any]:
    """The checked JSON document of a ``.gltf`` file, or of a ``.glb``'s JSON chunk.

    The text must be UTF-8 JSON (:func:`rendergraph.jsonfile.parse_json`: no NaN, bounded
    nesting) and its structure valid (:func:`rendergraph.scene.gltfcheck.check_document`:
    every index in range).
    """
    shown = shown or str(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SceneError(f"cannot read the file ({exc.strerror or exc})", file=shown) from None
    glb = path.suffix.lower() == ".glb"
    chunk = split_glb(data, shown)[0] if glb else data
    if not chunk.strip():
        raise SceneError("the glTF JSON is empty" + (" (0 bytes)" if not chunk else ""), file=shown,
                         hint="re-export it as glTF 2.0 (.gltf with its .bin, or .glb)")
    text = check_text(chunk, "gltf", shown, offset=20 if glb else 0)
    doc = parse_json(text, source=shown, error=SceneError)
    check_document(doc, shown, glb=glb)
    return doc


def gltf_dependencies(path: Path, shown: str | None = None, doc: dict[str, Any] | None = None) -> list[Path]:
    """External buffer and image files a glTF refers to (``data:`` URIs excluded).

    Every buffer must exist.  Missing images are left out here: a material that uses one
    reports it by name (:func:`gltf_materials`).  ``doc`` is the file's document when it was
    already read.
    """
    shown = shown or str(path)
    doc = doc if doc is not None else read_gltf_json(path, shown)
    out = []
    for kind in ("buffers", "images"):
        for i, item in enumerate(doc.get(kind, []) or []):
            uri = item.get("uri") if isinstance(item, dict) else None
            if not uri or uri.startswith("data:"):
                continue
            dep = path.parent / unquote(uri)
            if not dep.is_file():
                if kind == "images":
                    continue
                raise SceneFileNotFoundError(f"{kind}[{i}] file '{uri}' not found (looked in {path.parent})",
                                             file=shown, hint="keep the .bin and image files next to the .gltf")
            out.append(dep)
    return out


def _uri_bytes(uri: str, base: Path) -> bytes:
    """The bytes behind a glTF ``uri``: a ``data:`` URI or a file next to the glTF."""
    if uri.startswith("data:"):
        header, _, payload = uri.partition(",")
        return base64.b64decode(payload) if header.endswith(";base64") else unquote(payload).encode("latin-1")
    return (base / unquote(uri)).read_bytes()


def _glb_bin_chunk(path: Path) -> bytes:
    binary = split_glb(path.read_bytes(), str(path))[1]
    if binary is None:
        raise ValueError("the .glb has no BIN chunk")
    return binary


def _image_bytes(doc: dict[str, Any], path: Path, index: int) -> tuple[bytes, str]:
    """An image's encoded bytes and a label for messages; raises OSError / ValueError / KeyError."""
    image = doc["images"][index]
    if "uri" in image:
        uri = image["uri"]
        label = f"images[{index}] ('{uri[:40]}...')" if uri.startswith("data:") else f"images[{index}] ('{uri}')"
        return _uri_bytes(uri, path.parent), label
    view = doc["bufferViews"][image["bufferView"]]
    buffer = doc["buffers"][view["buffer"]]
    blob = _uri_bytes(buffer["uri"], path.parent) if "uri" in buffer else _glb_bin_chunk(path)
    start = int(view.get("byteOffset", 0))
    return blob[start:start + int(view["byteLength"])], f"images[{index}] (bufferView {image['bufferView']})"


def _texture(doc: dict[str, Any], path: Path, shown: str, info: Any, *, srgb: bool, label: str,
             policy: TexturePolicy) -> Texture | None:
    """Decode the texture a material's ``textureInfo`` points at, or report why not."""
    try:
        tex = doc["textures"][int(info["index"])]
        source = int(tex["source"])
        sampler = (doc.get("samplers") or [])[tex["sampler"]] if "sampler" in tex else {}
        wrap = (GLTF_WRAP.get(sampler.get("wrapS", 10497), "repeat"), GLTF_WRAP.get(sampler.get("wrapT", 10497),
                                                                                      "repeat"))
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        policy.report(f"{label}: texture {info.get('index') if isinstance(info, dict) else info!r} is not a valid "
                      f"texture reference ({type(exc).__name__}: {exc})", file=shown, missing=False,
                      hint="re-export the file")
        return None
    try:
        data, image_label = _image_bytes(doc, path, source)
    except FileNotFoundError:
        uri = doc["images"][source].get("uri", "")
        policy.report(f"{label}: texture images[{source}] ('{uri}') not found (looked in {path.parent})", file=shown,
                      missing=True, hint="keep the image files next to the .gltf")
        return None
    except (OSError, ValueError, KeyError, IndexError, TypeError, struct.error) as exc:
        policy.report(f"{label}: cannot read texture images[{source}] ({type(exc).__name__}: {exc})", file=shown,
                      missing=False, hint="re-export the file")
        return None
    try:
        return Texture.from_bytes(data, srgb=srgb, normal_map=not srgb, wrap=wrap, name=f"{shown}: {image_label}")
    except TextureDecodeError as exc:
        policy.report(f"{label}: cannot read texture {image_label} ({exc.reason})", file=shown, missing=False,
                      hint="re-save the image as PNG or JPEG")
        return None


def _phong_from_gltf(m: Material, md: dict[str, Any]) -> Material:
    """Refine trimesh's conversion from the JSON (no uint8 rounding; the spec's defaults)."""
    pbr = md.get("pbrMetallicRoughness") or {}
    base = np.asarray(pbr.get("baseColorFactor", [1.0, 1.0, 1.0, 1.0]), dtype=np.float64)[:3]
    # The metallic-roughness texture is not read: with one, the factors scale an unknown
    # texel, and treating the surface as a dielectric is the safer approximation.
    if "metallicRoughnessTexture" in pbr:
        metallic = 0.0
    else:
        metallic = float(pbr.get("metallicFactor", 1.0))
    rough = max(float(pbr.get("roughnessFactor", 1.0)), 0.0)
    specular = 0.04 * (1.0 - metallic) + base * metallic
    shininess = float(np.clip(2.0 / max(rough, 0.05) ** 4 - 2.0, 1.0, 1000.0))
    return dataclasses.replace(m, ambient=np.clip(base * (1.0 - metallic), 0.0, None),
                               diffuse=np.clip(base * (1.0 - metallic), 0.0, None), specular=specular,
                               shininess=shininess)


def gltf_materials(doc: dict[str, Any], path: Path, shown: str, materials: dict[str, Material],
                   policy: TexturePolicy) -> None:
    """Complete the named materials trimesh found from the glTF's JSON, in place.

    Factors are re-read from the JSON (trimesh rounds colours to 8 bits) and
    ``baseColorTexture`` / ``normalTexture`` are decoded.  Only ``TEXCOORD_0`` is used;
    ``KHR_texture_transform``, ``occlusionTexture``, ``emissiveTexture`` and
    ``metallicRoughnessTexture`` are not read.
    """
    for i, md in enumerate(doc.get("materials", []) or []):
        name = md.get("name") if isinstance(md, dict) else None
        if name not in materials:
            continue
        m = _phong_from_gltf(materials[name], md)
        label = f"materials[{i}] ('{name}')"
        changes: dict[str, Any] = {}
        pbr = md.get("pbrMetallicRoughness") or {}
        if isinstance(pbr.get("baseColorTexture"), dict):
            tex = _texture(doc, path, shown, pbr["baseColorTexture"], srgb=True,
                           label=f"{label}.baseColorTexture", policy=policy)
            if tex is not None:
                changes["diffuse_texture"] = tex
        if isinstance(md.get("normalTexture"), dict):
            tex = _texture(doc, path, shown, md["normalTexture"], srgb=False, label=f"{label}.normalTexture",
                           policy=policy)
            if tex is not None:
                changes["normal_texture"] = tex
                changes["normal_scale"] = float(md["normalTexture"].get("scale", 1.0))
        materials[name] = dataclasses.replace(m, **changes) if changes else m


# -- the camera ------------------------------------------------------------------------------


def node_matrix(node: dict[str, Any]) -> np.ndarray:
    """A node's local ``(4, 4)`` matrix: its ``matrix`` (column-major), else ``T @ R @ S`` from
    ``translation``, ``rotation`` (a quaternion ``[x, y, z, w]``, normalised here) and ``scale``."""
    if "matrix" in node:
        return np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T
    m = np.eye(4)
    q = np.asarray(node.get("rotation", [0.0, 0.0, 0.0, 1.0]), dtype=np.float64)
    n = float(np.linalg.norm(q))
    x, y, z, w = q / n if n > 0 else (0.0, 0.0, 0.0, 1.0)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, :3] *= np.asarray(node.get("scale", [1.0, 1.0, 1.0]), dtype=np.float64)[None, :]
    m[:3, 3] = node.get("translation", [0.0, 0.0, 0.0])
    return m


def gltf_camera(doc: dict[str, Any]) -> tuple[dict[str, Any], np.ndarray] | None:
    """The glTF's first perspective camera in its scene, and the camera node's world matrix.

    The scene is ``doc["scene"]`` (else the first); its nodes are walked depth first, in file
    order, and the world matrix is the product of every ancestor's local matrix and the
    node's own -- **parent scales included**, as the glTF specification and the Khronos sample
    viewer place a camera (a camera under a node scaled by 0.01 stands 100 times closer).
    Orthographic cameras are skipped (rendergraph's camera is a pinhole).  ``None`` when the
    scene has no perspective camera.  The document must have been checked
    (:func:`read_gltf_json`): its node hierarchy is a forest of bounded depth.
    """
    nodes = doc.get("nodes") or []
    cameras = doc.get("cameras") or []
    scenes = doc.get("scenes") or []
    if scenes:
        roots = list(scenes[doc.get("scene", 0)].get("nodes", []) or [])
    else:  # no scenes: every node that is nobody's child is a root
        children = {c for n in nodes for c in (n.get("children") or [])}
        roots = [i for i in range(len(nodes)) if i not in children]
    stack = [(i, np.eye(4)) for i in reversed(roots)]
    while stack:
        index, parent = stack.pop()
        node = nodes[index]
        world = parent @ node_matrix(node)
        cam = cameras[node["camera"]] if "camera" in node else None
        if cam is not None and cam.get("type") == "perspective":
            return cam, world
        stack.extend((c, world) for c in reversed(node.get("children") or []))
    return None
