"""Model files the way people bring them: Collada and 3MF, MTL files written on Windows or with
another case, missing MTL libraries and textures, glTF cameras under scaled parents."""

from __future__ import annotations

import io
import json
import struct
import sys
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rendergraph import Executor, Graph
from rendergraph.cli.main import main
from rendergraph.errors import SceneError, SceneFileNotFoundError
from rendergraph.imageio import srgb_to_linear
from rendergraph.render.gbuffer import render_gbuffer
from rendergraph.scene import load_scene
from rendergraph.scene.filerefs import find_file, normalise_reference
from rendergraph.scene.gltfdoc import gltf_camera, node_matrix
from rendergraph.scene.textures import TextureFallbackWarning

trimesh = pytest.importorskip("trimesh")

QUAD_UV_OBJ = ("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n"
               "usemtl wood\nf 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n")


def _recorded(fn, *args, **kwargs):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = fn(*args, **kwargs)
    return out, caught


def _png(path: Path, rgb: tuple[int, int, int]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.full((4, 4, 3), rgb, np.uint8)).save(path)


def _box(extents=(1.0, 2.0, 3.0)):
    return trimesh.creation.box(extents=extents)


def _extent(scene) -> np.ndarray:
    b = scene.bounds()
    return b[1] - b[0]


def _cli(*args: str) -> tuple[int, str]:
    import contextlib

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(list(args))
    return rc, err.getvalue()


# -- Collada and 3MF ---------------------------------------------------------------------------


def test_collada_loads_and_renders(tmp_path, monkeypatch):
    pytest.importorskip("collada", reason="pycollada (the formats extra) reads Collada")
    (tmp_path / "box.dae").write_bytes(_box().export(file_type="dae"))
    scene = load_scene(tmp_path / "box.dae")
    assert sum(len(o.faces) for o in scene.objects) == 12
    np.testing.assert_allclose(_extent(scene), [1.0, 2.0, 3.0], atol=1e-6)  # Y up: no <up_axis> means Y_UP
    monkeypatch.chdir(tmp_path)
    rc, err = _cli("render", "box.dae", "--size", "64x48", "-o", "dae.png")
    assert rc == 0, err
    assert np.asarray(Image.open(tmp_path / "dae.png")).std() > 5


def test_collada_z_up_is_turned_to_y_up(tmp_path):
    pytest.importorskip("collada")
    text = _box().export(file_type="dae")
    text = text if isinstance(text, str) else text.decode()
    assert "<up_axis>Y_UP</up_axis>" in text  # trimesh's exporter says Y
    text = text.replace("<up_axis>Y_UP</up_axis>", "<up_axis>Z_UP</up_axis>", 1)
    (tmp_path / "z.dae").write_text(text)
    np.testing.assert_allclose(_extent(load_scene(tmp_path / "z.dae")), [1.0, 3.0, 2.0], atol=1e-6)


def test_zipped_collada(tmp_path):
    pytest.importorskip("collada")
    with zipfile.ZipFile(tmp_path / "box.zae", "w") as z:
        z.writestr("box.dae", _box().export(file_type="dae"))
        z.writestr("manifest.xml", '<?xml version="1.0"?><dae_root>box.dae</dae_root>')
    np.testing.assert_allclose(_extent(load_scene(tmp_path / "box.zae")), [1.0, 2.0, 3.0], atol=1e-6)


def test_3mf_loads_z_up_as_its_specification_says(tmp_path):
    pytest.importorskip("lxml", reason="lxml (the formats extra) reads 3MF")
    (tmp_path / "box.3mf").write_bytes(_box().export(file_type="3mf"))
    scene = load_scene(tmp_path / "box.3mf")
    assert sum(len(o.faces) for o in scene.objects) == 12
    np.testing.assert_allclose(_extent(scene), [1.0, 3.0, 2.0], atol=1e-6)  # its Z (3) is our Y


def test_3mf_renders_from_the_command_line(tmp_path, monkeypatch):
    pytest.importorskip("lxml")
    (tmp_path / "box.3mf").write_bytes(_box().export(file_type="3mf"))
    monkeypatch.chdir(tmp_path)
    rc, err = _cli("render", "box.3mf", "--size", "48", "-o", "b.png")
    assert rc == 0, err
    assert Image.open(tmp_path / "b.png").size == (48, 48)


@pytest.mark.parametrize("suffix, module, package", [(".dae", "collada", "pycollada"), (".3mf", "lxml", "lxml")])
def test_missing_optional_reader_names_the_package(tmp_path, monkeypatch, suffix, module, package):
    path = tmp_path / f"m{suffix}"
    path.write_bytes(b"<COLLADA/>" if suffix == ".dae" else b"PK\x03\x04" + bytes(40))
    monkeypatch.setitem(sys.modules, module, None)  # import fails
    with pytest.raises(SceneError, match=rf"needs {package}, which is not installed; pip install "
                                         r"'rendergraph\[formats\]'"):
        load_scene(path)


@pytest.mark.parametrize("name, data, expect", [
    ("x.dae", b"solid ascii stl", r"not a Collada file: it starts with b'solid ascii '"),
    ("x.zae", b"<COLLADA/>", r"not a zipped Collada file: it starts with b'<COLLADA', not a zip archive's 'PK'"),
    ("x.3mf", b"PK\x03\x04garbage", r"not a readable zip archive"),
])
def test_damaged_collada_and_3mf_say_what_is_wrong(tmp_path, name, data, expect):
    pytest.importorskip("collada")
    pytest.importorskip("lxml")
    (tmp_path / name).write_bytes(data)
    with pytest.raises(SceneError, match=expect):
        load_scene(tmp_path / name)


# -- files an OBJ names ---------------------------------------------------------------------------


def test_find_file_rules(tmp_path):
    _png(tmp_path / "tex.jpg", (1, 2, 3))
    _png(tmp_path / "Maps" / "Wood.PNG", (1, 2, 3))
    assert normalise_reference(r".\maps\a.png") == "maps/a.png"
    assert normalise_reference(r"C:\Users\me\a.png") == "/Users/me/a.png"
    assert find_file(tmp_path, "tex.jpg") == tmp_path / "tex.jpg"                      # as written
    assert find_file(tmp_path, r".\tex.jpg") == tmp_path / "tex.jpg"                   # Windows separators
    assert find_file(tmp_path, "TEX.JPG") == tmp_path / "tex.jpg"                      # another case
    assert find_file(tmp_path, r"maps\wood.png") == tmp_path / "Maps" / "Wood.PNG"     # both, in a folder
    assert find_file(tmp_path, r"C:\Users\me\model\tex.jpg") == tmp_path / "tex.jpg"   # another machine's path
    assert find_file(tmp_path, "/home/someone/tex.jpg") == tmp_path / "tex.jpg"
    assert find_file(tmp_path, "gone.jpg") is None
    assert find_file(tmp_path, "") is None


def test_find_file_refuses_an_ambiguous_case_match(tmp_path):
    _png(tmp_path / "a.png", (0, 0, 0))
    _png(tmp_path / "A.png", (0, 0, 0))
    if len(list(tmp_path.iterdir())) < 2:
        pytest.skip("the file system ignores case")
    assert find_file(tmp_path, "a.PNG") is None  # two candidates: no guess


def _albedo(scene) -> np.ndarray:
    g = render_gbuffer(scene.with_resolution(8, 8), outputs=["albedo", "mask"])
    return g["albedo"][g["mask"][..., 0] > 0]


def test_windows_and_case_mismatched_mtl_paths_resolve(tmp_path):
    _png(tmp_path / "textures" / "wood.jpg", (200, 100, 50))
    (tmp_path / "model.mtl").write_text("newmtl wood\nKd 1 1 1\nmap_Kd -s 1 1 1 .\\Textures\\WOOD.jpg\n")
    (tmp_path / "quad.obj").write_text("mtllib Model.MTL\n" + QUAD_UV_OBJ)
    scene, caught = _recorded(load_scene, tmp_path / "quad.obj")
    assert not caught, [str(w.message) for w in caught]
    (material,) = scene.materials
    assert material.name == "quad:wood" and Path(material.diffuse_texture) == tmp_path / "textures" / "wood.jpg"
    assert any(p.endswith("model.mtl") for p, _ in scene.source_files)
    texels = np.asarray(Image.open(tmp_path / "textures" / "wood.jpg").convert("RGB"), dtype=np.float64) / 255.0
    expected = srgb_to_linear(texels).reshape(-1, 3).mean(axis=0)  # JPEG moves the colour a little
    np.testing.assert_allclose(_albedo(scene).mean(axis=0), expected, rtol=1e-3)


def test_mtl_texture_names_with_spaces_after_options(tmp_path):
    _png(tmp_path / "my wood.png", (10, 200, 10))
    (tmp_path / "m.mtl").write_text("newmtl wood\nmap_Kd -blendu on -s 2 2 1 my wood.png\n")
    (tmp_path / "quad.obj").write_text("mtllib m.mtl\n" + QUAD_UV_OBJ)
    scene = load_scene(tmp_path / "quad.obj")
    assert Path(scene.materials[0].diffuse_texture).name == "my wood.png"


def test_missing_mtl_library_renders_the_default_material_with_one_warning(tmp_path):
    (tmp_path / "m.obj").write_text("mtllib gone.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nusemtl red\nf 1 2 3\n"
                                    "usemtl blue\nf 2 4 3\n")
    scene, caught = _recorded(load_scene, tmp_path / "m.obj")
    assert len(caught) == 1 and issubclass(caught[0].category, TextureFallbackWarning)
    text = str(caught[0].message)
    assert "material library 'gone.mtl' not found" in text and "'blue', 'red'" in text
    assert "faces render with the default material" in text
    assert [m.name for m in scene.materials] == ["default"]
    with pytest.raises(SceneFileNotFoundError, match="material library 'gone.mtl' not found"):
        load_scene(tmp_path / "m.obj", missing_textures="error")


def test_missing_mtl_through_the_command_line_warns_once_and_strict_refuses(tmp_path, monkeypatch):
    (tmp_path / "m.obj").write_text("mtllib gone.mtl\nusemtl red\n" + QUAD_UV_OBJ.replace("usemtl wood\n", ""))
    monkeypatch.chdir(tmp_path)
    rc, err = _cli("render", "m.obj", "--size", "32", "-o", "m.png")
    assert rc == 0, err
    warned = [line for line in err.splitlines() if line.startswith("rendergraph: warning:")]
    assert len(warned) == 1 and "gone.mtl" in warned[0], err
    assert (tmp_path / "m.png").is_file()
    for flag in (["--strict"], ["--missing-textures", "error"]):
        rc, err = _cli("render", "m.obj", "--size", "32", "-o", "strict.png", *flag)
        assert rc == 2 and "material library 'gone.mtl' not found" in err and "Traceback" not in err
        assert not (tmp_path / "strict.png").exists()


def test_missing_texture_in_a_found_mtl(tmp_path):
    (tmp_path / "m.mtl").write_text("newmtl wood\nKd 0.2 0.4 0.6\nmap_Kd gone.png\n")
    (tmp_path / "quad.obj").write_text("mtllib m.mtl\n" + QUAD_UV_OBJ)
    scene, caught = _recorded(load_scene, tmp_path / "quad.obj")
    assert len(caught) == 1 and "texture 'gone.png' not found" in str(caught[0].message)
    np.testing.assert_allclose(scene.materials[0].diffuse, [0.2, 0.4, 0.6])
    assert scene.materials[0].diffuse_texture is None


# -- glTF cameras ----------------------------------------------------------------------------------


def _gltf_with_camera(folder: Path, nodes: list[dict], cameras: list[dict], mesh_node: int = 1) -> Path:
    """A 100-unit box (mesh 0) and the given nodes (``nodes[0]`` the root) and cameras."""
    box = _box((100.0, 100.0, 100.0))
    pos = box.vertices.astype("<f4")
    idx = box.faces.astype("<u4").ravel()
    blob = pos.tobytes() + idx.tobytes()
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": nodes, "cameras": cameras,
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
           "buffers": [{"byteLength": len(blob), "uri": "m.bin"}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": pos.nbytes},
                           {"buffer": 0, "byteOffset": pos.nbytes, "byteLength": idx.nbytes}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": len(pos), "type": "VEC3",
                          "min": pos.min(0).tolist(), "max": pos.max(0).tolist()},
                         {"bufferView": 1, "componentType": 5125, "count": len(idx), "type": "SCALAR"}]}
    (folder / "m.bin").write_bytes(blob)
    (folder / "m.gltf").write_text(json.dumps(doc))
    return folder / "m.gltf"


PERSPECTIVE = {"type": "perspective", "perspective": {"yfov": 0.6, "znear": 0.1, "zfar": 100.0}}


def test_camera_under_a_scaled_parent_is_placed_by_its_world_transform(tmp_path):
    # The Khronos Duck's layout: the mesh and the camera are children of a node scaled by 0.01.
    path = _gltf_with_camera(tmp_path, [{"scale": [0.01, 0.01, 0.01], "children": [1, 2]}, {"mesh": 0},
                                        {"camera": 0, "translation": [0, 0, 400]}], [PERSPECTIVE])
    scene = load_scene(path)
    np.testing.assert_allclose(scene.camera.position, [0, 0, 4], atol=1e-12)  # 400 * 0.01, not 400
    np.testing.assert_allclose(scene.camera.forward, [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(_extent(scene), [1, 1, 1], atol=1e-6)
    r = Executor().run(Graph.load("builtin:phong"), scene=scene, outputs=["gb.mask"])
    # The box's front face, 1 unit tall, 3.5 units from a 34.4-degree lens: 1 / (2 * 3.5 * tan(17.2 deg))
    # = 0.46 of the height (placed at 400 units it would be 0.004: two pixels).
    covered = r["gb.mask"][..., 0] > 0
    rows = np.flatnonzero(covered.any(axis=1))
    assert 0.44 < (rows[-1] - rows[0] + 1) / covered.shape[0] < 0.48


def test_camera_world_transform_composes_rotation_translation_and_scale(tmp_path):
    # Parent: turned 90 degrees about Y and moved; scaled 2 (non-uniformly).  The camera looks
    # down its local -Z; in the world that is -X, from (5 + 2*3, 1, 0).
    q = [0.0, np.sin(np.pi / 4), 0.0, np.cos(np.pi / 4)]
    nodes = [{"translation": [5, 1, 0], "rotation": q, "scale": [2, 2, 3], "children": [1, 2]},
             {"mesh": 0, "scale": [0.01, 0.01, 0.01]}, {"camera": 0, "translation": [0, 0, 1]}]
    found = gltf_camera(json.loads(_gltf_with_camera(tmp_path, nodes, [PERSPECTIVE]).read_text()))
    assert found is not None
    cam, world = found
    np.testing.assert_allclose(world[:3, 3], [5 + 3, 1, 0], atol=1e-12)
    scene = load_scene(tmp_path / "m.gltf")
    np.testing.assert_allclose(scene.camera.position, [8, 1, 0], atol=1e-12)
    np.testing.assert_allclose(scene.camera.forward, [-1, 0, 0], atol=1e-12)  # normalised, not scaled
    np.testing.assert_allclose(np.linalg.norm(scene.camera.up), 1.0)


def test_node_matrix_column_major_and_trs():
    m = node_matrix({"matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 7, 8, 9, 1]})
    np.testing.assert_allclose(m[:3, 3], [7, 8, 9])
    m = node_matrix({"rotation": [0, 0, 0, 2.0], "scale": [1, 2, 3]})  # a non-unit quaternion is normalised
    np.testing.assert_allclose(m, np.diag([1, 2, 3, 1]))


def test_orthographic_camera_is_skipped_for_the_next_perspective_one(tmp_path):
    ortho = {"type": "orthographic", "orthographic": {"xmag": 1, "ymag": 1, "znear": 0.1, "zfar": 10}}
    nodes = [{"children": [1, 2, 3]}, {"mesh": 0, "scale": [0.01, 0.01, 0.01]},
             {"camera": 0, "translation": [0, 0, 9]}, {"camera": 1, "translation": [0, 0, 5]}]
    scene = load_scene(_gltf_with_camera(tmp_path, nodes, [ortho, PERSPECTIVE]))
    np.testing.assert_allclose(scene.camera.position, [0, 0, 5])


def test_camera_scaled_to_zero_is_an_error(tmp_path):
    nodes = [{"children": [1, 2]}, {"mesh": 0, "scale": [0.01] * 3}, {"scale": [0, 0, 0], "children": [3]},
             {"camera": 0}]
    with pytest.raises(SceneError, match="scaled to zero"):
        load_scene(_gltf_with_camera(tmp_path, nodes, [PERSPECTIVE]))


def test_glb_camera_under_scaled_parent(tmp_path):
    # The same through a .glb container (the Duck ships as Duck.glb).
    gltf = _gltf_with_camera(tmp_path, [{"scale": [0.01] * 3, "children": [1, 2]}, {"mesh": 0},
                                        {"camera": 0, "translation": [0, 0, 400]}], [PERSPECTIVE])
    doc = json.loads(gltf.read_text())
    blob = (tmp_path / "m.bin").read_bytes()
    del doc["buffers"][0]["uri"]
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    blob += b"\0" * (-len(blob) % 4)
    glb = (struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(text) + 8 + len(blob))
           + struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(blob), b"BIN\0") + blob)
    (tmp_path / "Duck.glb").write_bytes(glb)
    np.testing.assert_allclose(load_scene(tmp_path / "Duck.glb").camera.position, [0, 0, 4], atol=1e-12)
