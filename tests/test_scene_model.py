"""The scene dataclasses: validation, matrices, flattening, caching and keys."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rendergraph.errors import SceneError
from rendergraph.render import transforms
from rendergraph.scene import Camera, Light, Material, MeshObject, Scene, SceneGeometry
from rendergraph.scene.placement import compose, rotation_y, scaling
from rendergraph.scene.primitives import box, sphere

CAM = Camera(position=(0, 0, 5), target=(0, 0, 0))


def obj(name: str, mesh=None, transform=None, material_index: int = 0) -> MeshObject:
    m = mesh or box(1.0)
    return MeshObject(name, m.positions, m.faces, m.normals, m.uv,
                      np.eye(4) if transform is None else transform, material_index)


def test_camera_matrices_match_transforms_module() -> None:
    cam = Camera((1, 2, 3), (0, 1, 0), (0, 1, 0), 60, 0.5, 20, 640, 480)
    np.testing.assert_array_equal(cam.view_matrix(), transforms.look_at((1, 2, 3), (0, 1, 0), (0, 1, 0)))
    np.testing.assert_array_equal(cam.projection_matrix(), transforms.perspective(60, 4 / 3, 0.5, 20))
    assert cam.aspect == 4 / 3
    np.testing.assert_allclose(cam.forward, -np.array([1, 1, 3]) / np.sqrt(11))


def test_camera_arrays_are_read_only_and_the_dataclass_frozen() -> None:
    with pytest.raises(ValueError):
        CAM.position[0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        CAM.fov_y_deg = 30  # type: ignore[misc]


@pytest.mark.parametrize("changes, fragment", [
    ({"fov_y_deg": 0}, "fov_y must be in (0, 180)"),
    ({"fov_y_deg": 180}, "fov_y must be in (0, 180)"),
    ({"near": 0}, "0 < near < far"),
    ({"near": 5, "far": 5}, "0 < near < far"),
    ({"width": 0}, "width must be a positive integer"),
    ({"height": 2.5}, "height must be a positive integer"),
    ({"target": (0, 0, 5)}, "position and target are the same point"),
    ({"position": (0, np.nan, 5)}, "camera position must be finite"),
])
def test_camera_validation(changes: dict, fragment: str) -> None:
    with pytest.raises(SceneError) as info:
        dataclasses.replace(CAM, **changes)
    assert fragment in str(info.value)


def test_light_kinds() -> None:
    sun = Light("directional", direction=(0, -2, 0), casts_shadows=True)
    np.testing.assert_array_equal(sun.direction, [0, -1, 0])  # normalized; travels downwards
    assert sun.position is None and sun.attenuation(7.0) == 1.0
    bulb = Light("point", position=(0, 3, 0), intensity=2.0, color=0.5)
    np.testing.assert_array_equal(bulb.radiance, [1, 1, 1])  # a scalar colour is grey
    assert bulb.attenuation(2.0) == 0.25  # inverse-square by default
    assert Light("point", position=(0, 0, 0), falloff=(1, 0, 0)).attenuation(100.0) == 1.0


def test_spot_light() -> None:
    spot = Light("spot", position=(0, 3, 0), direction=(0, -2, 0), inner_angle=10, outer_angle=30)
    np.testing.assert_array_equal(spot.direction, [0, -1, 0])  # normalized, like a sun's
    assert (spot.inner_angle, spot.outer_angle) == (10.0, 30.0)
    assert spot.attenuation(2.0) == 0.25  # the point light's falloff; the cone is separate
    d = spot.describe()
    assert (d["type"], d["inner_angle"], d["outer_angle"], d["position"]) == ("spot", 10.0, 30.0, [0, 3, 0])
    # glTF's defaults: no inner cone, 45 degrees outer.
    default = Light("spot", position=(0, 3, 0), direction=(0, -1, 0))
    assert (default.inner_angle, default.outer_angle) == (0.0, 45.0)
    assert Light("spot", position=(0, 0, 0), direction=(1, 0, 0), inner_angle=90, outer_angle=90).outer_angle == 90
    # Only a spot carries cone angles, so the other kinds' descriptions (and scene keys) are unchanged.
    assert "outer_angle" not in Light("point", position=(0, 3, 0)).describe()


@pytest.mark.parametrize("kwargs, fragment", [
    ({"kind": "area"}, "kind must be"),
    ({"kind": "directional"}, "needs a direction"),
    ({"kind": "directional", "direction": (0, 0, 0)}, "zero vector"),
    ({"kind": "point"}, "needs a position"),
    ({"kind": "ambient", "direction": (0, -1, 0)}, "only directional and spot lights have a direction"),
    ({"kind": "directional", "direction": (0, -1, 0), "position": (0, 1, 0)},
     "only point and spot lights have a position"),
    ({"kind": "spot", "position": (0, 1, 0)}, "a spot light needs a direction"),
    ({"kind": "spot", "direction": (0, -1, 0)}, "a spot light needs a position"),
    ({"kind": "spot", "position": (0, 1, 0), "direction": (0, -1, 0), "inner_angle": 40, "outer_angle": 30},
     "0 <= inner_angle <= outer_angle <= 90"),
    ({"kind": "spot", "position": (0, 1, 0), "direction": (0, -1, 0), "outer_angle": 0}, "outer_angle > 0"),
    ({"kind": "spot", "position": (0, 1, 0), "direction": (0, -1, 0), "outer_angle": 120}, "<= 90 degrees"),
    ({"kind": "spot", "position": (0, 1, 0), "direction": (0, -1, 0), "inner_angle": -5}, "0 <= inner_angle"),
    ({"kind": "spot", "position": (0, 1, 0), "direction": (0, -1, 0), "outer_angle": float("nan")}, "cone angles"),
    ({"kind": "point", "position": (0, 1, 0), "outer_angle": 30}, "only spot lights have cone angles"),
    ({"kind": "ambient", "casts_shadows": True}, "cannot cast shadows"),
    ({"kind": "ambient", "intensity": -1}, "intensity must be"),
    ({"kind": "ambient", "color": (1, -1, 1)}, "must be non-negative"),
    ({"kind": "point", "position": (0, 0, 0), "falloff": (0, 0, 0)}, "not all zero"),
])
def test_light_validation(kwargs: dict, fragment: str) -> None:
    with pytest.raises(SceneError) as info:
        Light(**kwargs)
    assert fragment in str(info.value)


def test_material_factors_and_ambient_default() -> None:
    m = Material("m", diffuse=0.5, specular=(1, 0.5, 0))
    np.testing.assert_array_equal(m.diffuse, [0.5, 0.5, 0.5])
    np.testing.assert_array_equal(m.ambient, m.diffuse)
    with pytest.raises(SceneError, match="shininess must be"):
        Material("m", shininess=0)


def test_mesh_object_validation() -> None:
    b = box(1.0)
    with pytest.raises(SceneError, match="must be affine"):
        MeshObject("b", b.positions, b.faces, b.normals, transform=np.ones((4, 4)))
    with pytest.raises(SceneError, match="singular"):
        MeshObject("b", b.positions, b.faces, b.normals, transform=scaling([1, 0, 1]))
    with pytest.raises(SceneError, match=r"face indices must be in \[0, 24\)"):
        MeshObject("b", b.positions, b.faces + 1, b.normals)


def test_scene_validation() -> None:
    with pytest.raises(SceneError, match="two objects are named 'a'"):
        Scene(CAM, (), (obj("a"), obj("a")), (Material("m"),))
    with pytest.raises(SceneError, match="material_index 1 is out of range"):
        Scene(CAM, (), (obj("a", material_index=1),), (Material("m"),))


def test_normals_use_the_inverse_transpose_and_stay_unit_under_non_uniform_scale() -> None:
    # A sphere squashed 4x in y: its world normals are those of the ellipsoid, not scaled normals.
    s = sphere(1.0, 24, 12)
    m = compose(rotate=[0, 30, 0], scale=[1, 0.25, 1])
    scene = Scene(CAM, (), (obj("e", s, m),), (Material("m"),))
    g = scene.geometry()
    np.testing.assert_allclose(np.linalg.norm(g.normals, axis=1), 1.0, atol=1e-12)
    # In the ellipsoid's own (unrotated) frame e = S p lies on ex^2 + (ey/0.25)^2 + ez^2 = 1,
    # whose gradient is (ex, 16 ey, ez) = (px, 4 py, pz) for the unit-sphere point p.
    p = transforms.transform_points(np.linalg.inv(m), g.positions)[:, :3]
    grad = p * [1, 4, 1]
    expected = transforms.transform_normals(rotation_y(30), grad)
    np.testing.assert_allclose(g.normals, expected, atol=1e-9)
    # The naive M @ n would be wrong here (it tilts normals towards the squashed axis).
    naive = transforms.transform_points(m, s.normals)[:, :3] - m[:3, 3]
    naive /= np.linalg.norm(naive, axis=1, keepdims=True)
    assert np.abs(naive - g.normals).max() > 0.3


def test_normals_stay_perpendicular_to_world_triangles() -> None:
    b = box([1, 2, 3])
    m = compose(translate=[1, 2, 3], rotate=[10, 20, 30], scale=[1, 3, 0.5])
    g = Scene(CAM, (), (obj("b", b, m),), (Material("m"),)).geometry()
    p = g.positions[g.faces]
    face_n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    face_n /= np.linalg.norm(face_n, axis=1, keepdims=True)
    for corner in range(3):  # a flat box: every corner normal equals its face normal
        np.testing.assert_allclose(g.normals[g.faces[:, corner]], face_n, atol=1e-12)


def test_mirroring_transform_keeps_front_faces_counter_clockwise() -> None:
    b = box(1.0)
    g = Scene(CAM, (), (obj("m", b, scaling([-1, 1, 1])),), (Material("m"),)).geometry()
    p = g.positions[g.faces]
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert (np.einsum("fj,fcj->fc", cross, g.normals[g.faces]) > 0).all()


def test_geometry_concatenates_objects_with_global_indices() -> None:
    a, b = box(1.0), sphere(1.0, 8, 4)
    objs = (obj("a", a), obj("b", b, compose(translate=[5, 0, 0]), material_index=1))
    g = Scene(CAM, (), objs, (Material("m0"), Material("m1"))).geometry()
    assert isinstance(g, SceneGeometry)
    assert g.n_vertices == len(a.positions) + len(b.positions) and g.n_faces == len(a.faces) + len(b.faces)
    assert g.faces.dtype == np.int32 and g.face_object.dtype == np.int32 and g.face_material.dtype == np.int32
    np.testing.assert_array_equal(g.faces[len(a.faces):], b.faces + len(a.positions))
    np.testing.assert_array_equal(np.bincount(g.face_object), [len(a.faces), len(b.faces)])
    np.testing.assert_array_equal(g.face_material, g.face_object)
    np.testing.assert_allclose(g.positions[len(a.positions):], b.positions + [5, 0, 0])
    assert g.object_names == ("a", "b")
    assert not g.positions.flags.writeable and not g.faces.flags.writeable


def test_uv_flags_and_zeros_for_objects_without_uv() -> None:
    a, b = box(1.0), box(1.0)
    no_uv = MeshObject("n", b.positions, b.faces, b.normals, None)
    g = Scene(CAM, (), (obj("a", a), no_uv), (Material("m"),)).geometry()
    n_a = len(a.positions)
    assert g.has_uv[:n_a].all() and not g.has_uv[n_a:].any()
    assert g.face_has_uv.tolist() == [True] * len(a.faces) + [False] * len(b.faces)
    np.testing.assert_array_equal(g.uv[n_a:], 0.0)
    assert g.uv.dtype == np.float64


def test_geometry_is_cached_and_survives_camera_changes() -> None:
    scene = Scene(CAM, (), (obj("a"),), (Material("m"),))
    g = scene.geometry()
    assert scene.geometry() is g
    assert scene.with_resolution(32, 32).geometry() is g
    assert scene.with_camera(fov_y_deg=20).geometry() is g


def test_with_camera_and_with_resolution() -> None:
    scene = Scene(CAM, (), (obj("a"),), (Material("m"),))
    wider = scene.with_resolution(640, 360)
    assert (wider.camera.width, wider.camera.height) == (640, 360) and scene.camera.width == 512
    moved = scene.with_camera(position=(0, 1, 9))
    assert moved.camera.position.tolist() == [0, 1, 9] and moved.camera.fov_y_deg == CAM.fov_y_deg
    other = Camera((3, 3, 3), (0, 0, 0))
    assert scene.with_camera(other).camera is other


def test_content_key_is_deterministic_and_sensitive() -> None:
    def build(offset: float = 0.0, name: str = "m") -> Scene:
        return Scene(CAM, (Light("ambient"),), (obj("a", transform=compose(translate=[offset, 0, 0])),),
                     (Material(name),))

    assert build().content_key() == build().content_key()
    assert len(build().content_key()) == 64
    assert build(1e-9).content_key() != build().content_key()
    assert build(name="other").content_key() != build().content_key()
    base = build()
    assert base.with_lights([Light("ambient", intensity=0.5)]).content_key() != base.content_key()
