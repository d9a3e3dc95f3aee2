"""Staging a model for a picture: up axis, framing camera, default rig, a ground to stand on.

:func:`stage_model` is what ``rendergraph render MODEL`` renders, and works the same from
Python::

    from rendergraph import Executor, Graph
    from rendergraph.scene.stage import stage_model

    scene = stage_model("spider.glb", up="y", camera="auto", ground=True)
    result = Executor().run(Graph.load("builtin:deferred"), scene=scene)

What it does, in order (``docs/scenes.md``, "Staging a model"):

1. **Load** anything :func:`~rendergraph.scene.load_scene` reads (model files, scene files,
   ``builtin:`` names), saying what the file brought itself
   (:func:`~rendergraph.scene.loader.load_scene_info`).
2. **Up axis**: a file that declares one (glTF: Y; 3MF: Z; Collada: ``<up_axis>``) was turned
   to +Y when loaded; ``up`` says what a file that does not declare one uses (``"y"`` or
   ``"z"``), or overrides the declaration.  Objects, and the file's own camera and lights,
   are turned together.
3. **Lights**: the file's, or the default rig (:func:`~rendergraph.scene.framing.default_lights`)
   when it has none.
4. **Ground** (optional): a square floor under the model's bounds, sized to its footprint
   and height so the default sun's shadow falls on it, in a matte grey, divided into an 8 x 8
   grid (so the wireframe look draws a floor grid, not one diagonal); the shadow passes
   already in a graph make it catch the shadow.
5. **Camera**: ``"auto"`` frames the model (not the ground) with
   :func:`~rendergraph.scene.framing.fit_camera`, so its projected bounds fill ``fill`` of
   the frame at the chosen view, over every turntable angle; ``"file"`` keeps the file's
   camera when it has one (else frames, with a warning).  The default is ``"auto"`` for a
   model file, even one with a camera: that camera was placed for another frame and another
   purpose (one engine's sample rendered cropped), and a turntable needs the model at the
   centre.  A scene file or built-in scene keeps its camera by default (``"file"``): it was
   written for rendergraph, and framing its whole content (its own ground plane included)
   would shrink what it shows.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rendergraph.errors import SceneError
from rendergraph.scene.framing import DEFAULT_FILL, DEFAULT_SUN_DIRECTION, default_lights, fit_camera, orbit_camera
from rendergraph.scene.loader import LoadedScene, load_scene_info
from rendergraph.scene.meshfile import UP_TO_Y
from rendergraph.scene.model import Camera, Light, Material, MeshObject, Scene
from rendergraph.scene.primitives import plane
from rendergraph.scene.validate import SceneWarning

__all__ = ["CAMERA_MODES", "StagingWarning", "UP_AXES", "ground_plane", "stage_model", "stage_scene"]

#: ``camera=`` values: frame the model, or keep the file's camera.
CAMERA_MODES = ("auto", "file")
#: ``up=`` values for files that do not declare their up axis.
UP_AXES = ("y", "z")
#: The ground's material: a matte mid grey, darker than the default material so a model stands out.
GROUND_MATERIAL = Material("ground", diffuse=0.5, specular=0.04, shininess=8.0)
#: Default view of a staged model: three-quarter, from slightly above (as ``builtin:teapot``).
DEFAULT_AZIMUTH, DEFAULT_ELEVATION, DEFAULT_FOV = 25.0, 22.0, 40.0


class StagingWarning(SceneWarning):
    """Staging could not do what was asked exactly (``camera="file"`` for a file without one)."""


def stage_model(source: str | Path, *, up: str | None = None, camera: str | None = None, ground: bool | None = None,
                lights: str = "auto", fill: float = DEFAULT_FILL, size: tuple[int, int] | None = None,
                azimuth_deg: float = DEFAULT_AZIMUTH, elevation_deg: float | None = None,
                fov_y_deg: float = DEFAULT_FOV, orbits_deg: Sequence[float] = (0.0,),
                missing_textures: str | None = None, mesh_cache: Any = None) -> Scene:
    """A model file staged for a picture (see the module docstring).

    Args:
        source: a model file (glTF/GLB, OBJ, PLY, STL, OFF, Collada ``.dae``/``.zae``, 3MF), a
            scene file or ``builtin:NAME``.
        up: ``"y"`` or ``"z"``: the model's up axis; ``None`` takes what the file declares,
            else Y.
        camera: ``"auto"`` (frame the model) or ``"file"`` (the file's own camera); ``None``:
            auto for model files, file for scene files and built-ins.
        ground: add a ground floor under the model; ``None``: for model files, not for scene
            files and built-ins (which bring their own).
        lights: ``"auto"`` (the file's lights, else the default rig) or ``"default"`` (the
            default rig whatever the file says).
        fill: the share of the frame the model's projected bounds span, in (0, 1].
        size: ``(width, height)``; ``None``: 512 x 512, or the file camera's own resolution.
        azimuth_deg, elevation_deg: the framing view (degrees round +Y from +Z toward +X, and
            above the horizon; default 25 and 22).  With ``camera="file"`` an elevation raises
            the file's camera by that much instead.
        fov_y_deg: the framing camera's vertical field of view.
        orbits_deg: the turntable angles the frames will turn the camera by (the scene
            pass's ``orbit_deg``): ``"auto"`` framing keeps the model within ``fill`` in all.
        missing_textures: ``"error"`` or ``"flat"`` (see :func:`~rendergraph.scene.load_scene`).
        mesh_cache: where mesh files' binary copies live (see :func:`~rendergraph.scene.load_scene`).

    Raises:
        SceneError: the file cannot be read, or a value is out of range.
    """
    loaded = load_scene_info(source, missing_textures=missing_textures, lights="default", mesh_cache=mesh_cache)
    is_model = not (str(source).startswith("builtin:") or Path(str(source)).suffix.lower() == ".json")
    if camera is None:  # a scene file's own camera, when it has one; a model file framed
        camera = "file" if not is_model and loaded.camera_from_file else "auto"
    return stage_scene(loaded, up=up, camera=camera, ground=is_model if ground is None else ground, lights=lights,
                       fill=fill, size=size, azimuth_deg=azimuth_deg, elevation_deg=elevation_deg,
                       fov_y_deg=fov_y_deg, orbits_deg=orbits_deg)


def stage_scene(loaded: LoadedScene | Scene, *, up: str | None = None, camera: str = "auto", ground: bool = True,
                lights: str = "auto", fill: float = DEFAULT_FILL, size: tuple[int, int] | None = None,
                azimuth_deg: float = DEFAULT_AZIMUTH, elevation_deg: float | None = None,
                fov_y_deg: float = DEFAULT_FOV, orbits_deg: Sequence[float] = (0.0,)) -> Scene:
    """:func:`stage_model` for a scene already loaded (a :class:`Scene` counts as a Y-up scene
    whose camera and lights are its own)."""
    if camera not in CAMERA_MODES:
        raise SceneError(f"camera must be one of {', '.join(CAMERA_MODES)}, got {camera!r}",
                         hint="auto frames the model; file keeps the file's own camera")
    if up is not None and up not in UP_AXES:
        raise SceneError(f"up must be one of {', '.join(UP_AXES)}, got {up!r}",
                         hint="z for files made Z-up (most STL from CAD and 3D printing)")
    if lights not in ("auto", "default"):
        raise SceneError(f"lights must be 'auto' or 'default', got {lights!r}")
    if isinstance(loaded, Scene):
        loaded = LoadedScene(loaded, True, bool(loaded.lights), "y")
    scene = loaded.scene
    if not scene.objects:
        raise SceneError("there is nothing to stage: the scene has no objects", file=scene.name or None)
    declared = loaded.up_axis or "y"
    wanted = up or declared
    if wanted != declared:  # undo what the loader turned, then turn the way asked
        scene = _turned(scene, UP_TO_Y[wanted] @ np.linalg.inv(UP_TO_Y[declared]), loaded)

    if lights == "default" or not scene.lights:
        scene = scene.with_lights(default_lights())

    model = scene.geometry().positions
    objects, materials = list(scene.objects), list(scene.materials)
    ground_points = None
    if ground:
        g = ground_plane(scene.bounds(), material_index=len(materials), taken={o.name for o in objects})
        objects.append(g)
        materials.append(_fresh_material(GROUND_MATERIAL, {m.name for m in materials}))
        ground_points = g.world_positions

    keep_file_camera = camera == "file" and loaded.camera_from_file
    if camera == "file" and not loaded.camera_from_file:
        warnings.warn(StagingWarning(f"{scene.name or 'the model'}: the file has no camera of its own; framed "
                                     "automatically (as --camera auto)"), stacklevel=3)
    if keep_file_camera:
        cam = scene.camera
        if size is not None:
            cam = cam.with_resolution(*size)
        if elevation_deg:
            cam = orbit_camera(cam, 0.0, elevation_deg)
        if ground_points is not None:
            cam = _far_enough(cam, ground_points)
    else:
        width, height = size or (512, 512)
        cam = fit_camera(model, width=width, height=height, fov_y_deg=fov_y_deg, azimuth_deg=azimuth_deg,
                         elevation_deg=DEFAULT_ELEVATION if elevation_deg is None else elevation_deg, fill=fill,
                         orbits_deg=orbits_deg, extra_points=ground_points)
    return Scene(cam, scene.lights, tuple(objects), tuple(materials), scene.source_files, name=scene.name)


def ground_plane(bounds: np.ndarray, *, material_index: int, taken: Iterable[str] = (), subdivisions: int = 8
                 ) -> MeshObject:
    """A square ground floor just under ``bounds`` (``(2, 3)`` world ``[min, max]``), facing +Y.

    Centred under the bounds' footprint; its half-side is ``1.25 r + h * s`` for footprint
    half-diagonal ``r``, height ``h`` and ``s`` the default sun's horizontal travel per unit
    of descent (0.57), so the shadow of the model's top lands on it (and at least half the
    model's size).  It lies ``1e-4`` of the model's size below the lowest point, so a
    flat-bottomed model does not fight it for depth.
    """
    b = np.asarray(bounds, dtype=np.float64).reshape(2, 3)
    size = float(np.linalg.norm(b[1] - b[0]))
    footprint = float(np.hypot(b[1, 0] - b[0, 0], b[1, 2] - b[0, 2])) / 2.0
    height = float(b[1, 1] - b[0, 1])
    sun = np.asarray(DEFAULT_SUN_DIRECTION, dtype=np.float64)
    slope = float(np.hypot(sun[0], sun[2]) / -sun[1])
    radius = max(1.25 * footprint + height * slope, 0.5 * size)
    mesh = plane(2.0 * radius, subdivisions)
    centre = [(b[0, 0] + b[1, 0]) / 2.0, b[0, 1] - 1e-4 * size, (b[0, 2] + b[1, 2]) / 2.0]
    transform = np.eye(4)
    transform[:3, 3] = centre
    name, k, taken = "ground", 2, set(taken)
    while name in taken:
        name, k = f"ground.{k}", k + 1
    return MeshObject(name, mesh.positions, mesh.faces, mesh.normals, mesh.uv, transform, material_index,
                      "staging")


def _fresh_material(m: Material, taken: set[str]) -> Material:
    name, k = m.name, 2
    while name in taken:
        name, k = f"{m.name}.{k}", k + 1
    return Material(name, diffuse=m.diffuse, specular=m.specular, shininess=m.shininess)


def _turned(scene: Scene, rotation: np.ndarray, loaded: LoadedScene) -> Scene:
    """``scene`` with every object (and the file's own camera and lights) turned by ``rotation``."""
    r = rotation[:3, :3]
    objects = tuple(MeshObject(o.name, o.positions, o.faces, o.normals, o.uv, rotation @ o.transform,
                               o.material_index, o.source) for o in scene.objects)
    lights = tuple(Light(light.kind, light.color, light.intensity,
                         None if light.direction is None else r @ light.direction,
                         None if light.position is None else r @ light.position, light.falloff,
                         light.casts_shadows, light.name, light.inner_angle, light.outer_angle)
                   for light in scene.lights) if loaded.lights_from_file else scene.lights
    cam = scene.camera
    if loaded.camera_from_file:
        cam = Camera(r @ cam.position, r @ cam.target, r @ cam.up, cam.fov_y_deg, cam.near, cam.far, cam.width,
                     cam.height)
    return Scene(cam, lights, objects, scene.materials, scene.source_files, name=scene.name)


def _far_enough(cam: Camera, points: np.ndarray) -> Camera:
    """``cam`` with its far plane moved out to enclose ``points`` (a ground the file did not have)."""
    depth = float(((points - cam.position) @ cam.forward).max())
    if depth * 1.05 <= cam.far:
        return cam
    return Camera(cam.position, cam.target, cam.up, cam.fov_y_deg, cam.near, max(depth * 1.05, cam.near * 2.0),
                  cam.width, cam.height)

