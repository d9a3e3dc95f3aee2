"""Small hand-built scenes for pass tests."""

from __future__ import annotations

import numpy as np

from rendergraph.scene import Camera, Light, Material, MeshObject, Scene


def quad(z: float = -5.0, half: float = 10.0):
    """A square facing +z (toward a camera at the origin looking down -z)."""
    pos = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]])
    return pos, np.array([[0, 1, 2], [0, 2, 3]]), np.tile([0.0, 0.0, 1.0], (4, 1))


def wall_scene(width=8, height=6, *, z=-5.0, lights=None, fov=60.0, near=0.1, far=100.0, shininess=16.0,
               cover=True):
    """Camera at the origin looking down -z at a wall (covering the view when ``cover``)."""
    pos, faces, normals = quad(z, (100.0 if cover else 0.5) * abs(z) / 5.0)  # same angular size at any z
    obj = MeshObject.from_arrays("wall", pos, faces, normals)
    mat = Material("m", ambient=np.full(3, 0.5), diffuse=np.array([0.8, 0.6, 0.4]), specular=np.full(3, 0.3),
                   shininess=shininess)
    cam = Camera(position=np.zeros(3), target=np.array([0.0, 0.0, -1.0]), fov_y_deg=fov, near=near, far=far,
                 width=width, height=height)
    if lights is None:
        lights = (Light("ambient", intensity=0.2), Light("directional", direction=np.array([0.0, 0.0, -1.0])))
    return Scene(camera=cam, lights=tuple(lights), objects=(obj,), materials=(mat,), name="wall")
