"""The Bezier teapot and the built-in teapot scene (framed like Fig. 4.2 of the seed report)."""

from __future__ import annotations

import numpy as np
import pytest

from rendergraph.errors import SceneError
from rendergraph.render import transforms
from rendergraph.scene import builtin_scene, load_scene, teapot_mesh
from rendergraph.scene.teapot import DEFAULT_RESOLUTION


@pytest.fixture(scope="module")
def scene():
    return builtin_scene("teapot")


def _ndc(camera, points: np.ndarray) -> np.ndarray:
    clip = transforms.transform_points(camera.world_to_clip(), points)
    assert (clip[:, 3] > 0).all(), "a point is behind the camera"
    return clip[:, :3] / clip[:, 3:]


@pytest.mark.parametrize("n", [2, 5, 16])
def test_triangle_and_vertex_counts(n: int) -> None:
    m = teapot_mesh(n)
    assert m.positions.shape == (32 * (n + 1) ** 2, 3)
    assert m.faces.shape == (64 * n * n - 8 * n, 3)  # 8 patches lose one triangle per cell at their pole


def test_default_resolution_triangle_count() -> None:
    assert DEFAULT_RESOLUTION == 16 and len(teapot_mesh().faces) == 16256


@pytest.mark.parametrize("n", [1, 3, 16, 33])
def test_normals_are_finite_and_unit_everywhere(n: int) -> None:
    with np.errstate(all="raise"):
        m = teapot_mesh(n)
    assert np.isfinite(m.normals).all()
    np.testing.assert_allclose(np.linalg.norm(m.normals, axis=1), 1.0, atol=1e-12)


def test_pole_normals_point_along_the_axis() -> None:
    m = teapot_mesh(8)
    p = m.positions
    knob_top = (np.abs(p[:, 0]) < 1e-12) & (np.abs(p[:, 2]) < 1e-12) & np.isclose(p[:, 1], 3.15)
    bottom = np.abs(p).max(axis=1) < 1e-12
    assert knob_top.sum() == 4 * 9 and bottom.sum() == 4 * 9  # one pole vertex per v sample of 4 patches
    np.testing.assert_allclose(m.normals[knob_top], [[0, 1, 0]] * knob_top.sum(), atol=1e-12)
    np.testing.assert_allclose(m.normals[bottom], [[0, -1, 0]] * bottom.sum(), atol=1e-12)


def test_no_degenerate_triangles_and_winding_matches_normals() -> None:
    m = teapot_mesh(8)
    p = m.positions[m.faces]
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert np.linalg.norm(cross, axis=1).min() > 1e-9
    assert (np.einsum("fj,fcj->fc", cross, m.normals[m.faces]) > 0).all()


def test_surface_faces_outwards() -> None:
    # Signed volume (divergence theorem) is positive for outward winding; the teapot's body,
    # lid and base enclose about 26 cubic units (the spout and handle add little).
    m = teapot_mesh(16)
    p = m.positions[m.faces]
    volume = np.einsum("fj,fj->f", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6
    assert 25 < volume < 27


def test_bounding_box_is_the_y_up_teapot() -> None:
    m = teapot_mesh(32)
    lo, hi = m.positions.min(axis=0), m.positions.max(axis=0)
    np.testing.assert_allclose(lo, [-3.0, 0.0, -2.0], atol=1e-9)  # handle at -X, standing on y = 0
    np.testing.assert_allclose(hi[1:], [3.15, 2.0], atol=1e-9)
    assert 3.42 < hi[0] < 3.44  # spout tip towards +X


def test_uv_comes_from_patch_parameters() -> None:
    m = teapot_mesh(4)
    assert m.uv.min() == 0.0 and m.uv.max() == 1.0
    np.testing.assert_array_equal(np.unique(m.uv), np.linspace(0, 1, 5))


def test_resolution_is_checked() -> None:
    for bad in (0, 257, 2.5, True):
        with pytest.raises(SceneError, match="teapot resolution"):
            teapot_mesh(bad)


def test_scene_contents(scene) -> None:
    assert [o.name for o in scene.objects] == ["teapot", "ground"]
    kinds = sorted((light.kind, light.casts_shadows) for light in scene.lights)
    assert kinds == [("ambient", False), ("directional", True)]
    assert (scene.camera.width, scene.camera.height) == (512, 512)
    assert scene.source_files == ()  # nothing read from disk


def test_builtin_and_load_scene_agree(scene) -> None:
    assert load_scene("builtin:teapot").content_key() == scene.content_key()


def test_camera_sees_the_whole_teapot(scene) -> None:
    teapot = scene.objects[0]
    lo, hi = teapot.positions.min(axis=0), teapot.positions.max(axis=0)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    ndc = _ndc(scene.camera, corners)
    assert (np.abs(ndc) < 1).all()


def test_teapot_fills_about_two_thirds_of_the_width(scene) -> None:
    ndc = _ndc(scene.camera, scene.objects[0].world_positions)
    width = (ndc[:, 0].max() - ndc[:, 0].min()) / 2
    assert 0.6 <= width <= 0.7
    assert abs(ndc[:, 0].max() + ndc[:, 0].min()) < 0.15  # roughly centred
    assert abs(ndc[:, 1].max() + ndc[:, 1].min()) < 0.15


def test_three_quarter_view_from_slightly_above(scene) -> None:
    cam = scene.camera
    d = cam.position - cam.target
    elevation = np.degrees(np.arctan2(d[1], np.hypot(d[0], d[2])))
    azimuth = np.degrees(np.arctan2(d[0], d[2]))
    assert 15 < elevation < 35 and 15 < abs(azimuth) < 45


def test_shadow_falls_on_visible_ground(scene) -> None:
    sun = next(light for light in scene.lights if light.kind == "directional")
    assert sun.direction[1] < 0  # travels downwards
    pot = scene.objects[0].world_positions
    # Cast each teapot vertex along the light onto y = 0: that is the shadow's outline.
    t = -pot[:, 1] / sun.direction[1]
    shadow = pot + t[:, None] * sun.direction
    ground = scene.objects[1].world_positions
    assert (shadow[:, [0, 2]].min(axis=0) > ground[:, [0, 2]].min(axis=0)).all()
    assert (shadow[:, [0, 2]].max(axis=0) < ground[:, [0, 2]].max(axis=0)).all()
    ndc = _ndc(scene.camera, shadow)
    assert (np.abs(ndc[:, :2]) < 1).mean() > 0.99
    # ... and it reaches out beside the teapot, not only behind or beneath it.
    pot_ndc = _ndc(scene.camera, pot)
    assert ndc[:, 0].max() > pot_ndc[:, 0].max() + 0.05


def test_lit_side_faces_the_camera(scene) -> None:
    sun = next(light for light in scene.lights if light.kind == "directional")
    to_light = -sun.direction
    to_camera = scene.camera.position - scene.camera.target
    assert np.dot(to_light, to_camera / np.linalg.norm(to_camera)) > 0


def test_options_pass_through() -> None:
    small = builtin_scene("teapot", resolution=4, width=64, height=32)
    assert len(small.objects[0].faces) == 64 * 16 - 32
    assert small.camera.aspect == 2.0
