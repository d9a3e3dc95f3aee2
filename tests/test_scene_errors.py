"""Bad scene files, one tiny fixture each, against the message they must produce.

Every message names the file and the place in it; most end with a fix (after ``;``).
"""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import pytest

from rendergraph.errors import SceneError, SceneFileNotFoundError
from rendergraph.scene import load_scene

SCENES = Path(__file__).parent / "data" / "scenes"

CASES = [
    # (fixture, exception, fragments that must all appear in the message)
    ("syntax_error.json", SceneError, ["line 5, column 5", "invalid JSON", "missing comma"]),
    ("duplicate_key.json", SceneError, ["key 'objects' appears twice"]),
    ("unknown_key.json", SceneError, ["camera: unknown key 'positon'", "did you mean 'position'?"]),
    ("unknown_top_key.json", SceneError, ["unknown key 'objcts'", "did you mean 'objects'?"]),
    ("unknown_object_key.json", SceneError, ["objects[0] ('ball'): unknown key 'radios'", "did you mean 'radius'?"]),
    ("negative_fov.json", SceneError, ["camera.fov_y: must be in (0, 180), got -10"]),
    ("near_far.json", SceneError, ["camera: near (10) must be less than far (5)"]),
    ("bad_resolution.json", SceneError, ["camera.resolution[1]: must be in [1, 16384], got 0"]),
    ("bad_vector.json", SceneError, ["camera.position: must be a list of 3 numbers"]),
    ("string_number.json", SceneError, ["lights[0].intensity: must be a finite number, got \"0.5\""]),
    ("missing_format.json", SceneError, ["missing 'format'", '"format": "rendergraph.scene"']),
    ("graph_not_scene.json", SceneError, ["this is a graph file"]),
    ("future_version.json", SceneError, ["version 2 is not supported", "upgrade rendergraph"]),
    ("bad_light_type.json", SceneError, ["unknown light type \"directonal\"", "did you mean 'directional'?"]),
    ("zero_direction.json", SceneError, ["lights[0].direction: must not be the zero vector"]),
    ("ambient_shadows.json", SceneError, ["ambient light cannot cast shadows"]),
    ("bad_falloff.json", SceneError, ["unknown falloff \"inverse_sqare\"", "did you mean 'inverse_square'?"]),
    ("spot_no_direction.json", SceneError, ["lights[0]: missing 'direction'"]),
    ("spot_inner_wider.json", SceneError, ["lights[0] ('lamp').inner_angle: must not exceed outer_angle (20), got 30",
                                           "fades to 0 at outer_angle"]),
    ("spot_too_wide.json", SceneError, ["lights[0].outer_angle: must be in (0, 90], got 120"]),
    ("point_cone_angle.json", SceneError, ["lights[0]: unknown key 'outer_angle'", "allowed keys"]),
    ("unknown_material.json", SceneError, ["objects[0].material: material 'chrom' is not defined",
                                           "did you mean 'chrome'?"]),
    ("duplicate_material.json", SceneError, ["materials[1] ('red')", "already defined"]),
    ("negative_colour.json", SceneError, ["materials[0] ('red').diffuse[1]: must be in [0, inf), got -0.5"]),
    ("bad_shininess.json", SceneError, ["materials[0] ('red').shininess: must be in (0, inf), got 0"]),
    ("duplicate_object.json", SceneError, ["objects[1] ('a')", "already named 'a'"]),
    ("unknown_primitive.json", SceneError, ["unknown primitive \"spere\"", "did you mean 'sphere'?"]),
    ("mesh_and_primitive.json", SceneError, ["exactly one of 'mesh'"]),
    ("no_geometry.json", SceneError, ["objects[0] ('nothing'): needs a 'mesh' file or a 'primitive'"]),
    ("bad_primitive_param.json", SceneError, ["objects[0]", "sphere radius must be positive"]),
    ("matrix_and_translate.json", SceneError, ["either 'matrix' or translate/rotate/scale"]),
    ("transposed_matrix.json", SceneError, ["must be affine", "is the matrix transposed?"]),
    ("zero_scale.json", SceneError, ["transform: is singular"]),
    ("missing_mesh.json", SceneFileNotFoundError, ["objects[0] ('pot').mesh: mesh file 'meshes/no_such_teapot.obj' "
                                                   "not found", "looked for next to the scene file"]),
    ("missing_texture.json", SceneFileNotFoundError, ["materials[0] ('wood').diffuse_texture: texture "
                                                      "'textures/wood.png' not found"]),
    ("missing_gltf.json", SceneFileNotFoundError, ["gltf: glTF file 'nowhere.glb' not found"]),
    ("unsupported_mesh.json", SceneError, ["tri.fbx: unsupported mesh format '.fbx'", "convert"]),
    ("nan_vertex.json", SceneError, ["nan_vertex.obj: mesh 'spiky': 1 of 4 vertices have NaN or Inf",
                                     "vertex 2"]),
    ("out_of_range.json", SceneError, ["out_of_range.obj: line 5: face index out of range: v index 9, "
                                       "but only 3"]),
    ("out_of_range_off.json", SceneError, ["out_of_range.off", "face index"]),
    ("empty_mesh.json", SceneError, ["empty.obj: the mesh is empty: no triangles"]),
    ("points_only.json", SceneError, ["points_only.obj: the mesh is empty", "only points"]),
    ("unparseable.json", SceneError, ["garbage.ply: truncated binary PLY", "re-export"]),
    ("missing_mtl.json", SceneFileNotFoundError, ["missing_mtl.obj: material library 'missing.mtl' not found"]),
    ("mtl_missing_texture.json", SceneFileNotFoundError, ["mtl_missing_texture.mtl: line 3: material 'wood': "
                                                          "texture 'wood.png' not found"]),
    ("collapsed.json", SceneError, ["collapsed.obj: mesh 'collapsed': all 1 triangles have zero area"]),
]


@pytest.mark.parametrize("fixture, exc_type, fragments", CASES, ids=[c[0] for c in CASES])
def test_bad_scene_file_reports_where_and_why(fixture: str, exc_type: type, fragments: list[str]) -> None:
    path = SCENES / fixture
    with pytest.raises(exc_type) as info, warnings.catch_warnings():
        warnings.simplefilter("error")  # a bad file fails; it does not also warn
        load_scene(path)
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, f"{fragment!r} not in {message!r}"
    # The scene file (or, for mesh problems, the mesh file) is named in the message.
    assert str(SCENES) in message


def test_every_fixture_is_used() -> None:
    used = {c[0] for c in CASES}
    scene_files = {p.name for p in SCENES.glob("*.json")}
    unused = scene_files - used - {"features.json"}
    assert not unused, f"fixtures without a test case: {sorted(unused)}"


def test_errors_are_catchable_as_builtins() -> None:
    with pytest.raises(FileNotFoundError):
        load_scene(SCENES / "missing_mesh.json")
    with pytest.raises(ValueError):
        load_scene(SCENES / "negative_fov.json")


def test_missing_scene_file() -> None:
    with pytest.raises(SceneFileNotFoundError, match="scene file not found"):
        load_scene(SCENES / "no_such_scene.json")
    with pytest.raises(SceneFileNotFoundError, match="scene file not found"):
        load_scene(SCENES / "no_such_scene.glb")
    with pytest.raises(SceneFileNotFoundError, match="mesh file not found"):
        load_scene(SCENES / "no_such_mesh.obj")


def test_unsupported_scene_format() -> None:
    with pytest.raises(SceneError, match=r"tri.fbx: unsupported scene format '\.fbx'; use a rendergraph scene"):
        load_scene(SCENES / "tri.fbx")


def test_unknown_builtin_suggests_the_nearest() -> None:
    with pytest.raises(SceneError, match=r"unknown built-in scene 'teapt'; did you mean 'builtin:teapot'\?"):
        load_scene("builtin:teapt")


def test_error_carries_the_file_as_an_attribute(tmp_path: Path) -> None:
    shutil.copy(SCENES / "negative_fov.json", tmp_path / "s.json")
    with pytest.raises(SceneError) as info:
        load_scene(tmp_path / "s.json")
    assert info.value.file == str(tmp_path / "s.json")
    assert info.value.extra["where"] == "camera.fov_y"
