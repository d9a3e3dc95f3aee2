"""A glTF 2.0 file (``.gltf`` or ``.glb``) as a whole scene: its nodes, materials and camera.

trimesh reads the meshes and flattens the node hierarchy: each mesh instance gets its node's
world transform, which becomes the :class:`~rendergraph.scene.model.MeshObject` transform.
glTF is Y-up, right-handed and metres, like rendergraph's world space, so nothing is
converted.

* **Camera**: the first perspective camera trimesh finds (a camera node that is a child of
  the scene root).  glTF cameras look down their local -Z with +Y up, as ours do.  ``yfov``
  and ``znear`` are kept; a missing ``zfar`` (infinite in glTF) becomes a far plane just
  beyond the scene; ``aspectRatio`` sets the height for the default width.  Without a
  camera, :func:`~rendergraph.scene.framing.frame_bounds` frames the scene.
* **Materials** (matched to trimesh's by name): PBR ``baseColorFactor`` /
  ``metallicFactor`` / ``roughnessFactor`` are approximated as Phong (diffuse, specular,
  shininess); ``baseColorTexture`` (sRGB) and ``normalTexture`` (with its ``scale``) are
  decoded, from files, ``data:`` URIs or buffer views, with their sampler's wrap modes.
  ``docs/materials.md`` gives the mapping.
* **Lights**: trimesh does not read ``KHR_lights_punctual``, so a glTF-only scene gets
  :func:`~rendergraph.scene.framing.default_lights`.
"""

from __future__ import annotations

import base64
import dataclasses
import itertools
import json
import math
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import unquote

import numpy as np

from rendergraph.errors import SceneError, SceneFileNotFoundError
from rendergraph.scene.model import Camera, Material, MeshObject, Scene, file_sha256

if TYPE_CHECKING:
    from rendergraph.render.texture import Texture, TexturePolicy

__all__ = ["GltfContent", "read_gltf", "load_gltf_scene", "read_gltf_json", "gltf_dependencies", "gltf_materials"]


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
    from rendergraph.render.texture import GLTF_WRAP, Texture, TextureDecodeError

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


@dataclass
class GltfContent:
    """What a glTF contributes to a scene.

    Attributes:
        objects: one per mesh instance, transforms baked from the node hierarchy; their
            ``material_index`` counts from ``material_offset`` given to :func:`read_gltf`.
        materials: the materials those indices refer to (a default one is included when some
            primitive has none).
        camera: a function ``(bounds, width, height) -> Camera`` when the file has a camera,
            else ``None``.
        files: every file read (the glTF first).
    """

    objects: list[MeshObject]
    materials: list[Material]
    camera: Any = None
    files: list[Path] = field(default_factory=list)


def read_gltf(path: str | Path, *, display: str | None = None, material_offset: int = 0,
              name_prefix: str = "", textures: TexturePolicy | None = None) -> GltfContent:
    """Read a glTF file's meshes, materials and camera (see the module docstring).

    Raises:
        SceneFileNotFoundError, SceneError: as :func:`~rendergraph.scene.meshfile.read_mesh_file`.
    """
    from rendergraph.scene.meshfile import read_mesh_file
    from rendergraph.scene.validate import prepare_mesh

    p = Path(path)
    shown = display or str(path)
    if p.suffix.lower() not in (".gltf", ".glb"):
        raise SceneError(f"not a glTF file (suffix '{p.suffix}')", file=shown, hint="use a .gltf or .glb file")
    mesh_file = read_mesh_file(p, display=shown, textures=textures)
    names = list(mesh_file.materials)
    materials = [mesh_file.materials[n] for n in names]
    default_index = None
    objects = []
    for part in mesh_file.parts:
        if part.material is not None:
            index = names.index(part.material)
        else:
            if default_index is None:
                default_index = len(materials)
                materials.append(Material(_unique("default", names)))
            index = default_index
        name = name_prefix + part.name
        m = prepare_mesh(part.positions, part.faces, part.normals, part.uv, name=name, file=shown)
        objects.append(MeshObject(name, m.positions, m.faces, m.normals, m.uv, part.transform,
                                  material_offset + index, shown))
    camera = None
    scene = mesh_file.trimesh_scene
    if getattr(scene, "has_camera", False):
        doc = read_gltf_json(p, shown)
        camera = _camera_maker(scene, doc)
    return GltfContent(objects, materials, camera, mesh_file.files)


def _unique(base: str, taken: list[str]) -> str:
    name, i = base, 1
    while name in taken:
        i += 1
        name = f"{base}{i}"
    return name


def _camera_maker(scene: Any, doc: dict[str, Any]) -> Any:
    tm_camera = scene.camera
    transform = np.asarray(scene.camera_transform, dtype=np.float64)
    spec: dict[str, Any] = {}
    for cam in doc.get("cameras", []) or []:
        if isinstance(cam, dict) and cam.get("type") == "perspective":
            if not spec or cam.get("name") == tm_camera.name:
                spec = cam.get("perspective", {}) or {}
    yfov = math.degrees(float(spec["yfov"])) if "yfov" in spec else float(tm_camera.fov[1])
    znear = float(spec.get("znear", tm_camera.z_near))
    zfar = spec.get("zfar")
    aspect = spec.get("aspectRatio")

    def make(bounds: np.ndarray, width: int, height: int | None) -> Camera:
        position = transform[:3, 3]
        forward = -transform[:3, 2] / np.linalg.norm(transform[:3, 2])
        up = transform[:3, 1]
        corners = np.array(list(itertools.product(*np.asarray(bounds).T)))  # (8, 3)
        depths = (corners - position) @ forward
        centre_depth = float((bounds.mean(axis=0) - position) @ forward)
        far = float(zfar) if zfar else max(float(depths.max()) * 1.5, znear * 2.0)
        target = position + forward * (centre_depth if centre_depth > znear else 1.0)
        h = height if height is not None else (max(1, round(width / float(aspect))) if aspect else width)
        return Camera(position, target, up, yfov, znear, far, width, h)

    return make


def load_gltf_scene(path: str | Path, *, display: str | None = None, width: int = 512,
                    height: int | None = None, missing_textures: str = "error") -> Scene:
    """A glTF file as a whole :class:`Scene`: its objects, materials and camera, default lights.

    Args:
        path: ``.gltf`` or ``.glb`` file.
        display: how to name the file in messages.
        width, height: resolution; ``height=None`` follows the glTF camera's aspect ratio
            (square without one).
        missing_textures: ``"error"`` or ``"flat"`` (see :class:`~rendergraph.render.texture.TexturePolicy`).
    """
    from rendergraph.render.texture import TexturePolicy
    from rendergraph.scene.framing import default_lights, frame_bounds
    from rendergraph.scene.geometry import flatten

    shown = display or str(path)
    policy = TexturePolicy(missing_textures)
    content = read_gltf(path, display=shown, textures=policy)
    policy.warn(stacklevel=4)
    bounds = flatten(content.objects).bounds()
    if content.camera is not None:
        camera = content.camera(bounds, width, height)
    else:
        camera = frame_bounds(bounds, width=width, height=height or width)
    files = tuple((str(f), file_sha256(f)) for f in content.files)
    return Scene(camera, default_lights(), tuple(content.objects), tuple(content.materials), files,
                 name=Path(path).stem)
