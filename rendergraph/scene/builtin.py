"""Scenes that ship with rendergraph and need no files: ``builtin:NAME``."""

from __future__ import annotations

import difflib
from collections.abc import Callable
from typing import Any

from rendergraph.errors import SceneError
from rendergraph.scene.framing import DEFAULT_SUN_DIRECTION
from rendergraph.scene.model import Camera, Light, Material, MeshObject, Scene
from rendergraph.scene.primitives import plane
from rendergraph.scene.teapot import DEFAULT_RESOLUTION, teapot_mesh

__all__ = ["BUILTIN_PREFIX", "BUILTIN_SCENES", "builtin_scene", "teapot_scene"]

BUILTIN_PREFIX = "builtin:"

# Framing (checked in tests/test_scene_teapot.py): 13 units from the teapot's middle, 25 degrees
# round from the front (+Z) towards the spout and 22 degrees above the horizon; with a 40 degree
# fov the teapot spans about 64% of the width.  The sun comes from the upper left, slightly in
# front (framing.DEFAULT_SUN_DIRECTION), so the lit side faces the camera and the shadow lies to
# the right, behind the spout.
_CAMERA_TARGET = (0.3, 1.3, 0.0)
_CAMERA_POSITION = (5.4, 6.2, 10.9)
_CAMERA_FOV = 40.0


def teapot_scene(resolution: int = DEFAULT_RESOLUTION, width: int = 512, height: int = 512) -> Scene:
    """The built-in ``teapot`` scene (Fig. 4.2 of the seed report).

    The teapot stands on a 16 x 16 ground plane, seen in three-quarter view from slightly
    above so it fills about two thirds of the image width; one directional light from the
    upper left casts its shadow to the right of the teapot onto the ground, and a dim ambient
    light fills the shade.

    Args:
        resolution: patch subdivisions (:func:`~rendergraph.scene.teapot.teapot_mesh`).
        width, height: image size in pixels.
    """
    pot = teapot_mesh(resolution)
    ground = plane(16.0)
    materials = (
        Material("porcelain", diffuse=(0.80, 0.78, 0.74), specular=0.6, shininess=64.0),
        Material("ground", diffuse=(0.55, 0.55, 0.58), specular=0.05, shininess=8.0),
    )
    objects = (
        MeshObject("teapot", pot.positions, pot.faces, pot.normals, pot.uv, material_index=0,
                   source="builtin:teapot"),
        MeshObject("ground", ground.positions, ground.faces, ground.normals, ground.uv, material_index=1,
                   source="builtin:teapot"),
    )
    lights = (
        Light("ambient", color=(1.0, 1.0, 1.0), intensity=0.15, name="fill"),
        Light("directional", color=(1.0, 0.97, 0.92), intensity=1.0, direction=DEFAULT_SUN_DIRECTION,
              casts_shadows=True, name="sun"),
    )
    camera = Camera(position=_CAMERA_POSITION, target=_CAMERA_TARGET, up=(0.0, 1.0, 0.0), fov_y_deg=_CAMERA_FOV,
                    near=0.5, far=60.0, width=width, height=height)
    return Scene(camera, lights, objects, materials, name="teapot")


#: name -> factory(**options) -> Scene.
BUILTIN_SCENES: dict[str, Callable[..., Scene]] = {
    "teapot": teapot_scene,
}


def builtin_scene(name: str, **options: Any) -> Scene:
    """A built-in scene by name (with or without the ``builtin:`` prefix).

    Args:
        name: ``"teapot"``.
        options: passed to the factory, e.g. ``resolution=8`` (teapot patch subdivisions),
            ``width``/``height``.

    Raises:
        SceneError: no such built-in (the message suggests the nearest name).
    """
    key = name[len(BUILTIN_PREFIX):] if name.startswith(BUILTIN_PREFIX) else name
    if key not in BUILTIN_SCENES:
        close = difflib.get_close_matches(key, list(BUILTIN_SCENES), n=1, cutoff=0.5)
        raise SceneError(f"unknown built-in scene '{key}'",
                         hint=f"did you mean 'builtin:{close[0]}'?" if close else
                         f"built-in scenes: {', '.join(BUILTIN_PREFIX + k for k in BUILTIN_SCENES)}")
    return BUILTIN_SCENES[key](**options)
