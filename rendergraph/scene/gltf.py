"""A glTF 2.0 file (``.gltf`` or ``.glb``) as a whole scene: its nodes, materials and camera.

trimesh reads the meshes and flattens the node hierarchy: each mesh instance gets its node's
world transform, which becomes the :class:`~rendergraph.scene.model.MeshObject` transform.
glTF is Y-up, right-handed and metres, like rendergraph's world space, so nothing is
converted.

* **Camera**: the first perspective camera of the file's scene, placed by its node's full
  world transform -- every ancestor's matrix, scales included, as the glTF specification and
  the Khronos sample viewer do (:func:`~rendergraph.scene.gltfdoc.gltf_camera`); the
  rotation is normalised (a scaled parent does not scale the view) and the position kept.
  glTF cameras look down their local -Z with +Y up, as ours do.  ``yfov`` and ``znear`` are
  kept; a missing ``zfar`` (infinite in glTF) becomes a far plane just beyond the scene;
  ``aspectRatio`` sets the height for the default width.  Without a camera,
  :func:`~rendergraph.scene.framing.frame_bounds` frames the scene.
* **Materials** (matched to trimesh's by name): PBR ``baseColorFactor`` /
  ``metallicFactor`` / ``roughnessFactor`` are approximated as Phong (diffuse, specular,
  shininess); ``baseColorTexture`` (sRGB) and ``normalTexture`` (with its ``scale``) are
  decoded, from files, ``data:`` URIs or buffer views, with their sampler's wrap modes.
  ``docs/materials.md`` gives the mapping (:mod:`rendergraph.scene.gltfdoc` reads them).
* **Lights**: trimesh does not read ``KHR_lights_punctual``, so a glTF-only scene gets
  :func:`~rendergraph.scene.framing.default_lights`.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rendergraph.errors import SceneError
from rendergraph.scene.textures import TexturePolicy
from rendergraph.scene.framing import default_lights, frame_bounds
from rendergraph.scene.geometry import world_bounds
from rendergraph.scene.gltfdoc import gltf_camera, gltf_dependencies, gltf_materials, read_gltf_json
from rendergraph.scene.meshfile import read_mesh_file
from rendergraph.scene.model import Camera, Material, MeshObject, Scene, file_sha256
from rendergraph.scene.validate import prepare_mesh, warn_repairs

__all__ = ["GltfContent", "read_gltf", "load_gltf_scene", "gltf_scene", "read_gltf_json", "gltf_dependencies",
           "gltf_materials"]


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
    p = Path(path)
    shown = display or str(path)
    if p.suffix.lower() not in (".gltf", ".glb"):
        raise SceneError(f"not a glTF file (suffix '{p.suffix}')", file=shown, hint="use a .gltf or .glb file")
    mesh_file = read_mesh_file(p, display=shown, textures=textures)
    names = list(mesh_file.materials)
    materials = [mesh_file.materials[n] for n in names]
    default_index = None
    objects = []
    repairs = list(mesh_file.repairs)
    for part in mesh_file.parts:
        if part.material is not None:
            index = names.index(part.material)
        else:
            if default_index is None:
                default_index = len(materials)
                materials.append(Material(_unique("default", names)))
            index = default_index
        name = name_prefix + part.name
        m = prepare_mesh(part.positions, part.faces, part.normals, part.uv, name=name, file=shown, warn=False)
        if m.repairs:
            repairs.append(f"mesh '{name}': " + "; ".join(m.repairs))
        objects.append(MeshObject(name, m.positions, m.faces, m.normals, m.uv, part.transform,
                                  material_offset + index, shown))
    warn_repairs(shown, repairs, stacklevel=2)  # one warning per file, however many meshes
    found = gltf_camera(mesh_file.gltf_doc if mesh_file.gltf_doc is not None else read_gltf_json(p, shown))
    camera = _camera_maker(*found) if found is not None else None
    return GltfContent(objects, materials, camera, mesh_file.files)


def _unique(base: str, taken: list[str]) -> str:
    name, i = base, 1
    while name in taken:
        i += 1
        name = f"{base}{i}"
    return name


def _camera_maker(cam: dict[str, Any], world: np.ndarray) -> Any:
    """``(bounds, width, height) -> Camera`` for a glTF camera whose node has world matrix ``world``."""
    spec = cam.get("perspective", {}) or {}
    yfov = math.degrees(float(spec["yfov"]))
    znear = float(spec["znear"])
    zfar = spec.get("zfar")
    aspect = spec.get("aspectRatio")
    z_axis, y_axis = world[:3, 2], world[:3, 1]
    if not (np.linalg.norm(z_axis) > 0 and np.linalg.norm(y_axis) > 0):
        raise SceneError("the camera's node (or an ancestor) is scaled to zero, so the camera has no view direction",
                         hint="give the camera's node and its parents non-zero scales")
    position = world[:3, 3]
    forward = -z_axis / np.linalg.norm(z_axis)  # the rotation normalised: parent scales move, never zoom
    up = y_axis / np.linalg.norm(y_axis)

    def make(bounds: np.ndarray, width: int, height: int | None) -> Camera:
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
        missing_textures: ``"error"`` or ``"flat"`` (see :class:`~rendergraph.scene.textures.TexturePolicy`).
    """
    return gltf_scene(path, display=display, width=width, height=height, missing_textures=missing_textures,
                      stacklevel=5)[0]


def gltf_scene(path: str | Path, *, display: str | None = None, width: int = 512, height: int | None = None,
               missing_textures: str = "error", stacklevel: int = 4) -> tuple[Scene, bool]:
    """:func:`load_gltf_scene`, and whether the camera is the file's own (``False``: framed)."""
    shown = display or str(path)
    policy = TexturePolicy(missing_textures)
    content = read_gltf(path, display=shown, textures=policy)
    policy.warn(stacklevel=stacklevel)
    bounds = world_bounds(content.objects)
    if content.camera is not None:
        camera = content.camera(bounds, width, height)
    else:
        camera = frame_bounds(bounds, width=width, height=height or width)
    files = tuple((str(f), file_sha256(f)) for f in content.files)
    return Scene(camera, default_lights(), tuple(content.objects), tuple(content.materials), files,
                 name=Path(path).stem), content.camera is not None
