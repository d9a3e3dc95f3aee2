"""glTF as a whole scene: files written with trimesh's exporter in the test, then loaded back."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from rendergraph.errors import SceneError, SceneFileNotFoundError
from rendergraph.scene import load_scene
from rendergraph.scene.placement import compose


def _tm_scene(with_camera: bool) -> trimesh.Scene:
    scene = trimesh.Scene()
    box = trimesh.creation.box(extents=[1.0, 2.0, 3.0])
    box.visual = trimesh.visual.TextureVisuals(
        uv=np.zeros((len(box.vertices), 2)),
        material=trimesh.visual.material.PBRMaterial(name="red", baseColorFactor=[204, 25, 25, 255],
                                                     roughnessFactor=0.5, metallicFactor=0.0))
    ball = trimesh.creation.icosphere(subdivisions=1, radius=0.5)
    scene.add_geometry(box, node_name="crate", geom_name="box", transform=compose(translate=[1, 2, 3]))
    scene.add_geometry(ball, node_name="ball_a", geom_name="ball", transform=compose(scale=2.0))
    scene.add_geometry(ball, node_name="ball_b", geom_name="ball",
                       transform=compose(translate=[-4, 0, 0], rotate=[0, 90, 0]))
    if with_camera:
        scene.camera = trimesh.scene.Camera(name="cam", resolution=(640, 480), fov=(60.0 * 4 / 3, 60.0))
        scene.camera_transform = compose(translate=[0, 1, 12])
    return scene


@pytest.fixture(scope="module")
def glb_with_camera(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("gltf") / "scene.glb"
    path.write_bytes(_tm_scene(True).export(file_type="glb"))
    return path


def test_node_transforms_become_object_transforms(glb_with_camera: Path) -> None:
    scene = load_scene(glb_with_camera)
    by_name = {o.name: o for o in scene.objects}
    assert set(by_name) == {"crate", "ball_a", "ball_b"}
    np.testing.assert_allclose(by_name["crate"].transform, compose(translate=[1, 2, 3]), atol=1e-12)
    np.testing.assert_allclose(by_name["ball_a"].transform, compose(scale=2.0), atol=1e-12)
    np.testing.assert_allclose(by_name["ball_b"].transform, compose(translate=[-4, 0, 0], rotate=[0, 90, 0]),
                               atol=1e-12)
    lo, hi = scene.geometry().bounds()
    np.testing.assert_allclose(hi, [1.5, 3.0, 4.5], atol=1e-9)  # the crate's far corner
    # The exporter writes no normals: they are computed, unit everywhere.
    np.testing.assert_allclose(np.linalg.norm(scene.geometry().normals, axis=1), 1.0)


def test_camera_is_read_from_the_file(glb_with_camera: Path) -> None:
    cam = load_scene(glb_with_camera).camera
    np.testing.assert_allclose(cam.position, [0, 1, 12])
    np.testing.assert_allclose(cam.forward, [0, 0, -1], atol=1e-12)  # glTF cameras look down local -Z
    np.testing.assert_allclose(cam.up / np.linalg.norm(cam.up), [0, 1, 0], atol=1e-12)
    assert cam.fov_y_deg == pytest.approx(60.0)
    assert cam.width == 512 and cam.height == 384  # aspectRatio 4:3 at the default width
    assert cam.near == pytest.approx(0.01) and cam.far > 12.0


def test_materials_are_approximated_as_phong(glb_with_camera: Path) -> None:
    scene = load_scene(glb_with_camera)
    crate = next(o for o in scene.objects if o.name == "crate")
    red = scene.material_of(crate)
    assert red.name == "red"
    np.testing.assert_allclose(red.diffuse, [0.8, 25 / 255, 25 / 255], atol=1e-6)
    assert red.shininess == pytest.approx(2 / 0.5**4 - 2)
    ball = next(o for o in scene.objects if o.name == "ball_a")
    assert scene.material_of(ball).name == "default"


def test_gltf_scene_gets_default_lights_and_records_its_file(glb_with_camera: Path) -> None:
    scene = load_scene(glb_with_camera)
    assert [light.kind for light in scene.lights] == ["ambient", "directional"]
    assert scene.source_files[0][0] == str(glb_with_camera)


def test_without_camera_the_scene_is_framed(tmp_path: Path) -> None:
    path = tmp_path / "nocam.glb"
    path.write_bytes(_tm_scene(False).export(file_type="glb"))
    scene = load_scene(path)
    clip = scene.geometry().positions @ scene.camera.world_to_clip()[:, :3].T + scene.camera.world_to_clip()[:, 3]
    assert (np.abs(clip[:, :3] / clip[:, 3:]) < 1).all()


def test_gltf_with_external_buffer(tmp_path: Path) -> None:
    files = _tm_scene(True).export(file_type="gltf")  # {name: bytes}, the .gltf plus its .bin buffers
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    scene = load_scene(tmp_path / "model.gltf")
    assert len(scene.objects) == 3
    names = [Path(p).name for p, _ in scene.source_files]
    assert names[0] == "model.gltf" and any(n.endswith(".bin") for n in names)


def test_missing_gltf_buffer_is_reported(tmp_path: Path) -> None:
    files = _tm_scene(False).export(file_type="gltf")
    for name, data in files.items():
        if name.endswith(".gltf"):
            (tmp_path / name).write_bytes(data)
    with pytest.raises(SceneFileNotFoundError, match=r"buffers\[0\] file '.*\.bin' not found"):
        load_scene(tmp_path / "model.gltf")


def test_broken_glb_is_reported(tmp_path: Path) -> None:
    (tmp_path / "broken.glb").write_bytes(b"glTF\x02\x00\x00\x00garbage")
    with pytest.raises(SceneError, match="broken.glb: truncated GLB: its header says 1651663207 bytes, the file has"):
        load_scene(tmp_path / "broken.glb")


def test_gltf_key_in_a_json_scene(glb_with_camera: Path, tmp_path: Path) -> None:
    doc = {"format": "rendergraph.scene", "version": 1, "gltf": str(glb_with_camera),
           "lights": [{"type": "ambient"}],
           "objects": [{"name": "ground", "primitive": "plane", "size": 20}]}
    (tmp_path / "s.json").write_text(json.dumps(doc))
    scene = load_scene(tmp_path / "s.json")
    assert [o.name for o in scene.objects] == ["ground", "crate", "ball_a", "ball_b"]
    np.testing.assert_allclose(scene.camera.position, [0, 1, 12])  # the glTF's camera
    for o in scene.objects:
        scene.material_of(o)  # every index valid after merging
    assert [light.kind for light in scene.lights] == ["ambient"]  # the JSON's lights, not defaults
    # A camera in the JSON wins over the file's.
    doc["camera"] = {"position": [5, 5, 5], "target": [0, 0, 0]}
    (tmp_path / "s.json").write_text(json.dumps(doc))
    assert load_scene(tmp_path / "s.json").camera.position.tolist() == [5, 5, 5]


def test_gltf_mesh_as_an_object_keeps_its_node_transforms(glb_with_camera: Path, tmp_path: Path) -> None:
    doc = {"format": "rendergraph.scene", "version": 1,
           "objects": [{"name": "set", "mesh": str(glb_with_camera), "transform": {"translate": [0, 10, 0]}}]}
    (tmp_path / "s.json").write_text(json.dumps(doc))
    scene = load_scene(tmp_path / "s.json")
    crate = next(o for o in scene.objects if o.name == "set/crate")
    np.testing.assert_allclose(crate.transform, compose(translate=[1, 12, 3]), atol=1e-12)
    assert math.isclose(scene.camera.target[1], scene.geometry().bounds().mean(axis=0)[1])
