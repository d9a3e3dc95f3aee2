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
import json
import struct
from pathlib import Path
from typing import Any
from urllib.parse import unquote

import numpy as np

from rendergraph.errors import SceneError, SceneFileNotFoundError
from rendergraph.scene.textures import GLTF_WRAP, Texture, TextureDecodeError, TexturePolicy
from rendergraph.scene.model import Material

__all__ = ["read_gltf_json", "gltf_dependencies", "gltf_materials"]


def read_gltf_json(path: Path, shown: str | None = None) -> dict[str, Any]:
    """The JSON document of a ``.gltf`` file, or the JSON chunk of a ``.glb``."""
    shown = shown or str(path)
    data = path.read_bytes()
    try:
        if path.suffix.lower() == ".glb":
            magic, _version, _length = struct.unpack_from("<4sII", data, 0)
            chunk_length, chunk_type = struct.unpack_from("<I4s", data, 12)
            if magic != b"glTF" or chunk_type != b"JSON":
                raise ValueError("no glTF header / JSON chunk")
            data = data[20:20 + chunk_length]
        doc = json.loads(data.decode("utf-8"))
    except (ValueError, struct.error, UnicodeDecodeError) as exc:
        raise SceneError(f"not a valid glTF file ({exc})", file=shown,
                         hint="re-export it as glTF 2.0 (.gltf with its .bin, or .glb)") from None
    if not isinstance(doc, dict):
        raise SceneError("not a valid glTF file (the JSON is not an object)", file=shown)
    return doc


def gltf_dependencies(path: Path, shown: str | None = None) -> list[Path]:
    """External buffer and image files a glTF refers to (``data:`` URIs excluded).

    Every buffer must exist.  Missing images are left out here: a material that uses one
    reports it by name (:func:`gltf_materials`).
    """
    shown = shown or str(path)
    doc = read_gltf_json(path, shown)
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
    data = path.read_bytes()
    json_length = struct.unpack_from("<I", data, 12)[0]
    offset = 20 + json_length
    if len(data) < offset + 8:
        raise ValueError("the .glb has no BIN chunk")
    length, kind = struct.unpack_from("<I4s", data, offset)
    if kind != b"BIN\x00":
        raise ValueError("the .glb's second chunk is not BIN")
    return data[offset + 8:offset + 8 + length]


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
