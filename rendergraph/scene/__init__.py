"""Scenes: what the render graph renders, and how it is read from files.

* :mod:`~rendergraph.scene.model` -- :class:`Camera`, :class:`Light`, :class:`Material`,
  :class:`MeshObject`, :class:`Scene` (frozen dataclasses).
* :mod:`~rendergraph.scene.geometry` -- :class:`SceneGeometry`, every object flattened into
  world space for rasterization (``scene.geometry()``); :mod:`~rendergraph.scene.tangents`.
* :mod:`~rendergraph.scene.loader` -- :func:`load_scene` for ``.json`` scene files (format in
  ``docs/scenes.md``), mesh files, ``.gltf``/``.glb`` and ``builtin:teapot``
  (:mod:`~rendergraph.scene.builtin`).
* :mod:`~rendergraph.scene.meshfile` / :mod:`~rendergraph.scene.gltf` -- mesh files via
  trimesh; :mod:`~rendergraph.scene.gltfdoc` -- what a glTF's JSON adds (materials, images).
* :mod:`~rendergraph.scene.textures` -- texture decoding, mip pyramids, the missing-texture
  policy (sampling is render math: :mod:`rendergraph.render.texture`).
* :mod:`~rendergraph.scene.validate` -- mesh checks and repairs, :class:`MeshRepairWarning`.
* :mod:`~rendergraph.scene.primitives`, :mod:`~rendergraph.scene.teapot` -- analytic meshes
  and the Bezier Utah teapot, as :class:`~rendergraph.scene.mesharrays.MeshArrays`.

Nothing here imports a pass or the command line; scene types reach render code only as
arguments (see ``docs/scenes.md``, "Where the code is").
"""

from __future__ import annotations

from rendergraph.scene.builtin import BUILTIN_SCENES, builtin_scene, teapot_scene
from rendergraph.scene.framing import default_lights, frame_bounds
from rendergraph.scene.geometry import SceneGeometry
from rendergraph.scene.loader import load_scene, load_scene_file, scene_from_json
from rendergraph.scene.model import Camera, Light, Material, MeshObject, Scene
from rendergraph.scene.teapot import teapot_mesh
from rendergraph.scene.validate import (
    MeshRepairWarning,
    SceneWarning,
    prepare_mesh,
    smooth_vertex_normals,
)

__all__ = [
    "BUILTIN_SCENES",
    "Camera",
    "Light",
    "Material",
    "MeshObject",
    "MeshRepairWarning",
    "Scene",
    "SceneGeometry",
    "SceneWarning",
    "builtin_scene",
    "default_lights",
    "frame_bounds",
    "load_scene",
    "load_scene_file",
    "prepare_mesh",
    "scene_from_json",
    "smooth_vertex_normals",
    "teapot_mesh",
    "teapot_scene",
]
