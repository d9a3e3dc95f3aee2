"""JSON scene files: what each section builds, transforms, paths and content keys."""

from __future__ import annotations

import json
import os
import re
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rendergraph.errors import SceneFileNotFoundError
from rendergraph.scene import load_scene, scene_from_json
from rendergraph.scene.loader import MESH_PATH_ENV
from rendergraph.scene.placement import (
    compose,
    rotation_x,
    rotation_xyz,
    rotation_y,
    rotation_z,
    translation,
)

SCENES = Path(__file__).parent / "data" / "scenes"
HEADER = {"format": "rendergraph.scene", "version": 1}


def write_scene(folder: Path, body: dict, name: str = "scene.json") -> Path:
    path = folder / name
    path.write_text(json.dumps(HEADER | body))
    return path


@pytest.fixture(scope="module")
def features():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the fixture is clean: no repair warning
        return load_scene(SCENES / "features.json")


def test_camera_section(features) -> None:
    cam = features.camera
    assert cam.position.tolist() == [4, 3, 6] and cam.target.tolist() == [0, 0.5, 0]
    assert (cam.fov_y_deg, cam.near, cam.far, cam.width, cam.height) == (50, 0.5, 50, 320, 240)
    assert cam.aspect == pytest.approx(4 / 3)


def test_lights_section(features) -> None:
    ambient, sun, bulb = features.lights
    assert ambient.kind == "ambient" and ambient.intensity == 0.2 and not ambient.casts_shadows
    assert sun.kind == "directional" and sun.casts_shadows and sun.name == "sun"
    # The direction is the way the light travels, normalized.
    np.testing.assert_allclose(sun.direction, np.array([-1, -2, -1]) / np.sqrt(6))
    assert bulb.kind == "point" and bulb.falloff == (1.0, 0.1, 0.01)
    assert bulb.attenuation(10.0) == pytest.approx(1 / (1 + 1 + 1))


def test_spot_light(tmp_path) -> None:
    body = {"lights": [{"type": "spot", "name": "lamp", "position": [0, 4, 0], "direction": [0, -1, 0],
                        "inner_angle": 15, "outer_angle": 25, "casts_shadows": True},
                       {"type": "spot", "position": [1, 2, 3], "direction": [0, 0, -1], "falloff": "none"}]}
    lamp, plain = load_scene(write_scene(tmp_path, body)).lights
    assert lamp.kind == "spot" and lamp.name == "lamp" and lamp.casts_shadows
    assert (lamp.inner_angle, lamp.outer_angle) == (15.0, 25.0) and lamp.falloff == (0.0, 0.0, 1.0)
    np.testing.assert_array_equal(lamp.position, [0, 4, 0])
    np.testing.assert_array_equal(lamp.direction, [0, -1, 0])
    # Defaults: glTF's cone (0 and 45 degrees); falloff as for a point light.
    assert (plain.inner_angle, plain.outer_angle) == (0.0, 45.0) and plain.falloff == (1.0, 0.0, 0.0)


def test_materials_section(features) -> None:
    by_name = {m.name: m for m in features.materials}
    clay, gold = by_name["clay"], by_name["gold"]
    assert clay.diffuse.tolist() == [0.7, 0.7, 0.7]  # a factor is grey
    assert clay.ambient.tolist() == [0.7, 0.7, 0.7]  # ambient defaults to diffuse
    assert clay.specular.tolist() == [0.1, 0.1, 0.1] and clay.shininess == 8
    assert gold.ambient.tolist() == [0.2, 0.15, 0.05] and gold.shininess == 80
    # Inline materials are named after their object; objects without one share "default".
    assert by_name["box"].diffuse.tolist() == [0.2, 0.6, 0.2]
    assert features.material_of(features.objects[3]).name == "default"
    # MTL materials are named file:material and keep their values.
    red = by_name["two_parts:red"]
    assert red.ambient.tolist() == [0.1, 0, 0] and red.diffuse.tolist() == [0.8, 0.1, 0.1] and red.shininess == 20


def test_objects_section(features) -> None:
    names = [o.name for o in features.objects]
    assert names == ["ground", "ball", "box", "cylinder", "teapot", "flags/blue", "flags/red"]
    for obj in features.objects:
        assert features.material_of(obj) is features.materials[obj.material_index]
    ground = features.objects[0]
    lo, hi = ground.positions.min(axis=0), ground.positions.max(axis=0)
    np.testing.assert_allclose([lo, hi], [[-5, 0, -3], [5, 0, 3]])
    # OBJ v/vt/vn: one vertex per distinct triple, the file's normals and uvs kept.
    blue = features.objects[5]
    assert blue.uv is not None and len(blue.positions) == 3
    np.testing.assert_allclose(blue.normals, [[1, 0, 0]] * 3)
    assert features.material_of(blue).name == "two_parts:blue"


def test_source_files_list_scene_mesh_and_mtl(features) -> None:
    names = [Path(p).name for p, _ in features.source_files]
    assert names == ["features.json", "two_parts.obj", "two_parts.mtl"]
    assert all(len(h) == 64 for _, h in features.source_files)


def test_transform_translate_rotate_scale_compose_as_T_R_S(features) -> None:
    box = features.objects[2]
    expected = translation([-1, 1, 0]) @ rotation_y(45) @ np.diag([1.0, 1.0, 2.0, 1.0])
    np.testing.assert_allclose(box.transform, expected, atol=1e-15)


def test_transform_matrix_rows_act_on_column_vectors(features) -> None:
    cyl = features.objects[3]
    np.testing.assert_array_equal(cyl.transform[:3, 3], [0, 0.5, 2])


# Each rule of placement.compose, checked on points.

def test_rotations_are_right_handed() -> None:
    x, y, z = np.eye(4)[:, 0], np.eye(4)[:, 1], np.eye(4)[:, 2]
    np.testing.assert_array_equal(rotation_x(90) @ y, z)   # +Y turns towards +Z
    np.testing.assert_array_equal(rotation_y(90) @ z, x)   # +Z turns towards +X
    np.testing.assert_array_equal(rotation_z(90) @ x, y)   # +X turns towards +Y


def test_euler_order_is_x_then_y_then_z() -> None:
    # rotate [90, 90, 0]: X first takes +Y to +Z, then Y takes +Z to +X.
    y = np.array([0.0, 1.0, 0.0, 0.0])
    np.testing.assert_array_equal(rotation_xyz([90, 90, 0]) @ y, [1, 0, 0, 0])
    # The other order would give something else: Y first leaves +Y alone, X then takes it to +Z.
    np.testing.assert_array_equal((rotation_x(90) @ rotation_y(90)) @ y, [0, 0, 1, 0])


def test_scale_happens_before_rotation_and_translation() -> None:
    m = compose(translate=[10, 0, 0], rotate=[0, 0, 90], scale=[2, 1, 1])
    p = m @ np.array([1.0, 0.0, 0.0, 1.0])  # scaled to (2,0,0), rotated to (0,2,0), moved to (10,2,0)
    np.testing.assert_allclose(p, [10, 2, 0, 1], atol=1e-15)


def test_world_geometry_uses_the_object_transform(tmp_path: Path) -> None:
    transform = {"translate": [5, 0, 0], "rotate": [0, 0, 90], "scale": [3, 1, 1]}
    scene = load_scene(write_scene(tmp_path, {"objects": [{"primitive": "box", "size": 2, "transform": transform}]}))
    lo, hi = scene.geometry().bounds()
    # x extent 6 rotated onto y; then moved by +5 in x.
    np.testing.assert_allclose([lo, hi], [[4, -3, -1], [6, 3, 1]], atol=1e-12)


def test_scene_without_camera_is_framed_automatically(tmp_path: Path) -> None:
    sphere = {"primitive": "sphere", "transform": {"translate": [3, 1, 0]}}
    scene = load_scene(write_scene(tmp_path, {"objects": [sphere]}))
    cam = scene.camera
    np.testing.assert_allclose(cam.target, [3, 1, 0])
    clip = scene.geometry().positions @ cam.world_to_clip()[:, :3].T + cam.world_to_clip()[:, 3]
    ndc = clip[:, :3] / clip[:, 3:]
    assert np.all(np.abs(ndc) < 1)


def test_mesh_paths_are_relative_to_the_scene_file(tmp_path: Path) -> None:
    (tmp_path / "meshes").mkdir()
    shutil.copy(SCENES / "tri.obj", tmp_path / "meshes" / "tri.obj")
    (tmp_path / "scenes").mkdir()
    path = write_scene(tmp_path / "scenes", {"objects": [{"mesh": "../meshes/tri.obj"}]})
    scene = load_scene(path)
    assert [o.name for o in scene.objects] == ["tri"]
    assert scene.objects[0].normals.tolist() == [[0, 0, 1]] * 3  # computed: counter-clockwise seen from +Z


def test_textures_are_checked_and_recorded(tmp_path: Path) -> None:
    Image.new("RGB", (2, 2), (10, 200, 30)).save(tmp_path / "wood.png")
    scene = load_scene(write_scene(tmp_path, {"materials": [{"name": "wood", "diffuse_texture": "wood.png"}]}))
    assert scene.materials[0].diffuse_texture == tmp_path / "wood.png"
    assert [Path(p).name for p, _ in scene.source_files] == ["scene.json", "wood.png"]


def test_mtl_textures_are_resolved_next_to_the_mtl(tmp_path: Path) -> None:
    for name in ("mtl_missing_texture.obj", "mtl_missing_texture.mtl"):
        shutil.copy(SCENES / name, tmp_path / name)
    Image.new("RGB", (2, 2)).save(tmp_path / "wood.png")
    scene = load_scene(write_scene(tmp_path, {"objects": [{"mesh": "mtl_missing_texture.obj"}]}))
    material = scene.material_of(scene.objects[0])
    assert material.diffuse_texture == tmp_path / "wood.png"
    assert material.diffuse.tolist() == [0.6, 0.4, 0.2]


def test_missing_file_error_is_a_file_not_found_error(tmp_path: Path) -> None:
    path = write_scene(tmp_path, {"objects": [{"mesh": "gone.obj"}]})
    with pytest.raises(FileNotFoundError, match=r"objects\[0\]\.mesh: mesh file 'gone.obj' not found"):
        load_scene(path)
    with pytest.raises(SceneFileNotFoundError):
        load_scene(path)


# content_key: what changes it and what does not.

def _copy_scene(folder: Path) -> Path:
    for name in ("features.json", "two_parts.obj", "two_parts.mtl"):
        shutil.copy(SCENES / name, folder / name)
    return folder / "features.json"


def test_content_key_is_stable_across_loads(features) -> None:
    again = load_scene(SCENES / "features.json")
    assert again is not features
    assert again.content_key() == features.content_key()


def test_content_key_does_not_depend_on_where_the_files_are(tmp_path: Path, features) -> None:
    assert load_scene(_copy_scene(tmp_path)).content_key() == features.content_key()


def test_content_key_changes_when_a_mesh_file_changes(tmp_path: Path) -> None:
    path = _copy_scene(tmp_path)
    before = load_scene(path).content_key()
    obj = tmp_path / "two_parts.obj"
    obj.write_text(obj.read_text().replace("v 0 0 1", "v 0 0 1.5"))
    assert load_scene(path).content_key() != before


def test_content_key_changes_when_only_a_comment_in_a_mesh_file_changes(tmp_path: Path) -> None:
    # The key covers the bytes of every file read, not just what was parsed from them.
    path = _copy_scene(tmp_path)
    before = load_scene(path).content_key()
    (tmp_path / "two_parts.mtl").write_text((tmp_path / "two_parts.mtl").read_text() + "# edited\n")
    assert load_scene(path).content_key() != before


def test_content_key_changes_with_the_camera(features) -> None:
    assert features.with_resolution(64, 64).content_key() != features.content_key()
    assert features.with_camera(fov_y_deg=30).content_key() != features.content_key()


def test_resolution_override() -> None:
    scene = load_scene(SCENES / "features.json", resolution=(64, 48))
    assert (scene.camera.width, scene.camera.height) == (64, 48)


def test_a_bare_mesh_file_is_a_scene() -> None:
    scene = load_scene(SCENES / "two_parts.obj")
    assert [o.name for o in scene.objects] == ["two_parts/blue", "two_parts/red"]
    assert [m.name for m in scene.materials] == ["two_parts:blue", "two_parts:red"]
    assert [light.kind for light in scene.lights] == ["ambient", "directional"]
    assert [Path(p).name for p, _ in scene.source_files] == ["two_parts.obj", "two_parts.mtl"]
    clip = scene.geometry().positions @ scene.camera.world_to_clip()[:, :3].T + scene.camera.world_to_clip()[:, 3]
    assert (np.abs(clip[:, :3] / clip[:, 3:]) < 1).all()


def test_scene_from_json_without_a_file() -> None:
    scene = scene_from_json(HEADER | {"objects": [{"primitive": "cone"}]})
    assert scene.source_files == () and scene.objects[0].name == "cone"


def test_auto_names_do_not_clash_with_explicit_ones() -> None:
    scene = scene_from_json(HEADER | {"objects": [{"primitive": "box"}, {"name": "box", "primitive": "sphere"},
                                                   {"primitive": "box"}]})
    assert [o.name for o in scene.objects] == ["box.2", "box", "box.3"]


def test_shipped_example_scenes_load() -> None:
    root = Path(__file__).parents[1] / "scenes"
    teapot = load_scene(root / "teapot.json")
    builtin = load_scene("builtin:teapot")
    for a, b in zip(teapot.objects, builtin.objects):
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.transform, b.transform)
    np.testing.assert_allclose(teapot.camera.world_to_clip(), builtin.camera.world_to_clip())
    assert [l.describe() for l in teapot.lights] == [l.describe() for l in builtin.lights]
    assert [m.describe() for m in teapot.materials] == [m.describe() for m in builtin.materials]


ROOT = Path(__file__).parents[1]
#: The workplace's shared test meshes: next to the repository, or (from a worktree) one level further up.
SHARED_MESHES = next((p / "shared" / "data" / "meshes" for p in (ROOT.parent, ROOT.parent.parent)
                      if (p / "shared" / "data" / "meshes").is_dir()), None)


def shared_mesh(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Point $RENDERGRAPH_MESH_PATH at the shared meshes, or skip: they are not shipped."""
    if SHARED_MESHES is None or not (SHARED_MESHES / name).is_file():
        pytest.skip(f"{name} is not here (the shared test meshes are not shipped with rendergraph)")
    monkeypatch.setenv(MESH_PATH_ENV, str(SHARED_MESHES))


def test_bunny_example_scene(monkeypatch) -> None:
    shared_mesh("bunny.obj", monkeypatch)
    scene = load_scene(ROOT / "scenes" / "bunny.json")
    bunny = scene.objects[0]
    assert len(bunny.faces) == 3674
    assert scene.source_files[1][0] == str(SHARED_MESHES / "bunny.obj")  # the file found is the one keyed
    lo, hi = scene.geometry().bounds()
    assert lo[1] == pytest.approx(0.0, abs=0.01) and 3.0 < hi[1] < 3.3  # stands on the ground, teapot-sized


def test_a_scene_whose_mesh_is_not_shipped_says_where_it_is_expected_and_how_to_point_at_it(monkeypatch):
    monkeypatch.delenv(MESH_PATH_ENV, raising=False)
    with pytest.raises(SceneFileNotFoundError) as info:
        load_scene(ROOT / "scenes" / "bunny.json")
    text = str(info.value)
    assert f"mesh file 'bunny.obj' not found (looked for {ROOT / 'scenes' / 'bunny.obj'})" in text
    assert "set RENDERGRAPH_MESH_PATH to the folder that holds it" in text
    monkeypatch.setenv(MESH_PATH_ENV, "/nowhere" + os.pathsep + "/nor/here")
    with pytest.raises(SceneFileNotFoundError, match="looked for .*bunny.obj, /nowhere/bunny.obj, /nor/here/bunny.obj"):
        load_scene(ROOT / "scenes" / "bunny.json")


def test_relative_mesh_paths_are_looked_for_next_to_the_scene_then_along_the_mesh_path(tmp_path, monkeypatch):
    # Rule: the scene file's folder first, then each folder of $RENDERGRAPH_MESH_PATH in order;
    # absolute paths are taken as they are.
    tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
    quad = tri + "v 1 1 0\nf 2 4 3\n"
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "scenes").mkdir()
    (tmp_path / "a" / "m.obj").write_text(tri)
    (tmp_path / "b" / "m.obj").write_text(quad)
    scene_file = tmp_path / "scenes" / "s.json"
    scene_file.write_text(json.dumps({"format": "rendergraph.scene", "version": 1,
                                      "objects": [{"name": "m", "mesh": "m.obj"}]}))
    monkeypatch.setenv(MESH_PATH_ENV, os.pathsep.join(["", str(tmp_path / "b"), str(tmp_path / "a")]))
    assert len(load_scene(scene_file).objects[0].faces) == 2  # b before a
    (tmp_path / "scenes" / "m.obj").write_text(tri)
    assert len(load_scene(scene_file).objects[0].faces) == 1  # beside the scene file wins


def test_seed_teapot_example_scene(monkeypatch) -> None:
    shared_mesh("teapot.obj", monkeypatch)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # its known normal repairs (see its README) warn once
        scene = load_scene(Path(__file__).parents[1] / "scenes" / "seed_teapot.json")
    assert len(scene.objects[0].faces) >= 880  # 896 less the slivers the repair may drop
    lo, hi = scene.geometry().bounds()
    assert lo[1] == pytest.approx(0.0, abs=0.01)


def test_docs_examples_are_valid_scenes() -> None:
    text = (Path(__file__).parents[1] / "docs" / "scenes.md").read_text()
    blocks = re.findall(r"```json\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 5
    loaded = 0
    for block in blocks:
        doc = json.loads(block)
        if '"mesh"' in block or '"gltf"' in block or "_texture" in block:
            continue  # refers to files that are not here
        scene_from_json(doc)
        loaded += 1
    assert loaded >= 4
