"""Mesh checks and repairs (rendergraph.scene.validate), one rule per test."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from rendergraph.errors import SceneError
from rendergraph.scene import (
    MeshObject,
    MeshRepairWarning,
    load_scene,
    prepare_mesh,
    smooth_vertex_normals,
)
from rendergraph.scene.validate import SceneWarning

TEAPOT_OBJ = Path(__file__).parents[1].parent / "shared" / "data" / "meshes" / "teapot.obj"

QUAD = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float64)
QUAD_FACES = np.array([[0, 1, 2], [0, 2, 3]])


def recorded(fn, *args, **kwargs):
    """Call fn, returning (result, [warnings]) with every warning kept (no once-per-location)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = fn(*args, **kwargs)
    return result, [w for w in caught if issubclass(w.category, SceneWarning)]


def test_clean_mesh_passes_without_warning() -> None:
    m, caught = recorded(prepare_mesh, QUAD, QUAD_FACES, name="quad")
    assert caught == [] and m.repairs == ()
    np.testing.assert_array_equal(m.normals, [[0, 0, 1]] * 4)
    assert m.faces.dtype == np.int32 and m.positions.dtype == np.float64


def test_outputs_are_read_only_copies() -> None:
    positions = QUAD.copy()
    m = prepare_mesh(positions, QUAD_FACES, name="quad")
    assert not m.positions.flags.writeable
    positions[0, 0] = 5.0  # the caller's array is still theirs
    assert m.positions[0, 0] == 0.0


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_vertex_is_an_error(bad: float) -> None:
    pos = QUAD.copy()
    pos[2, 1] = bad
    with pytest.raises(SceneError, match=r"mesh 'q': 1 of 4 vertices have NaN or Inf coordinates \(first: vertex 2"):
        prepare_mesh(pos, QUAD_FACES, name="q", file="q.obj")


@pytest.mark.parametrize("index", [4, 100, -1])
def test_out_of_range_index_is_an_error(index: int) -> None:
    faces = np.array([[0, 1, 2], [0, 2, index]])
    with pytest.raises(SceneError, match=r"1 triangles use vertex indices outside \[0, 4\) \(first: triangle 1"):
        prepare_mesh(QUAD, faces, name="q")


@pytest.mark.parametrize("positions, faces", [(np.zeros((0, 3)), np.zeros((0, 3), int)),
                                              (QUAD, np.zeros((0, 3), int))])
def test_empty_mesh_is_an_error(positions, faces) -> None:
    with pytest.raises(SceneError, match="is empty"):
        prepare_mesh(positions, faces, name="q")


def test_wrong_shapes_are_errors() -> None:
    with pytest.raises(SceneError, match=r"positions must be a \(V, 3\) array"):
        prepare_mesh(QUAD[:, :2], QUAD_FACES, name="q")
    with pytest.raises(SceneError, match="triangulate polygons"):
        prepare_mesh(QUAD, [[0, 1, 2, 3]], name="q")
    with pytest.raises(SceneError, match="normals must have shape"):
        prepare_mesh(QUAD, QUAD_FACES, np.zeros((3, 3)), name="q")


def test_all_degenerate_is_an_error() -> None:
    line = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], dtype=float)
    with pytest.raises(SceneError, match="all 1 triangles have zero area"):
        prepare_mesh(line, [[0, 1, 2]], name="q")


def test_one_summary_warning_for_a_thousand_degenerate_faces() -> None:
    # Rule: all repairs of a mesh are reported in ONE warning, never one per face.
    grid = np.stack(np.meshgrid(np.arange(40.0), np.arange(40.0)), -1).reshape(-1, 2)
    pos = np.column_stack([grid, np.zeros(len(grid))])  # vertex 40*row + col at (col, row, 0)
    good = np.array([[0, 1, 40], [1, 41, 40]])
    repeated = np.column_stack([np.arange(500), np.arange(500), np.arange(500) + 1])  # two equal corners
    collinear = np.array([[40 * r + c, 40 * r + c + 1, 40 * r + c + 2] for r in range(20) for c in range(25)])
    faces = np.concatenate([good, repeated, collinear])
    assert len(faces) == 1002
    m, caught = recorded(prepare_mesh, pos, faces, name="sheet", file="sheet.obj")
    assert len(caught) == 1
    assert issubclass(caught[0].category, MeshRepairWarning) and issubclass(caught[0].category, UserWarning)
    assert str(caught[0].message) == "sheet.obj: mesh 'sheet': dropped 1000 zero-area triangles"
    assert len(m.faces) == 2 and len(m.positions) == 4  # unused vertices are dropped too


def test_one_warning_per_mesh_through_the_loader(tmp_path: Path) -> None:
    lines = ["v 0 0 0", "v 1 0 0", "v 0 1 0", "v 2 0 0", "vn 0 0 0", "f 1//1 2//1 3//1"]
    lines += ["f 1//1 2//1 4//1"] * 1000  # collinear: zero area
    (tmp_path / "m.obj").write_text("\n".join(lines) + "\n")
    (tmp_path / "s.json").write_text('{"format": "rendergraph.scene", "version": 1, "lights": [], "objects": '
                                     '[{"mesh": "m.obj"}, {"name": "again", "mesh": "m.obj"}]}')
    scene, caught = recorded(load_scene, tmp_path / "s.json")
    assert len(caught) == 2  # one per mesh
    assert "dropped 1000 zero-area triangles; replaced 3 zero-length or non-finite normals" in str(caught[0].message)
    np.testing.assert_allclose(scene.objects[0].normals, [[0, 0, 1]] * 3)


def test_zero_length_and_nan_normals_are_replaced_by_smooth_ones() -> None:
    normals = np.array([[0, 0, 1], [0, 0, 0], [np.nan, 0, 0], [0, 0, 2]], dtype=float)
    m, caught = recorded(prepare_mesh, QUAD, QUAD_FACES, normals, name="q")
    assert len(caught) == 1 and "replaced 2 zero-length or non-finite normals" in str(caught[0].message)
    np.testing.assert_array_equal(m.normals, [[0, 0, 1]] * 4)  # and non-unit ones are normalized, silently


def test_normals_against_their_faces_are_replaced() -> None:
    # teapot.obj's knob pole: one corner of a fan carries the opposite normal.
    normals = np.array([[0, 0, 1], [0, 0, 1], [0, 0, -1], [0, 0, 1]], dtype=float)
    m, caught = recorded(prepare_mesh, QUAD, QUAD_FACES, normals, name="q")
    assert "replaced 1 normals facing against their triangles" in str(caught[0].message)
    np.testing.assert_array_equal(m.normals, [[0, 0, 1]] * 4)


def test_winding_is_reversed_when_most_normals_disagree_with_it() -> None:
    normals = np.tile([0.0, 0.0, -1.0], (4, 1))
    m, caught = recorded(prepare_mesh, QUAD, QUAD_FACES, normals, name="q")
    assert "reversed the winding" in str(caught[0].message)
    np.testing.assert_array_equal(m.normals, normals)
    p = m.positions[m.faces]
    assert (np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])[:, 2] < 0).all()


def test_non_finite_uv_is_zeroed() -> None:
    uv = np.array([[0, 0], [1, 0], [np.nan, 1], [0, 1]], dtype=float)
    m, caught = recorded(prepare_mesh, QUAD, QUAD_FACES, uv=uv, name="q")
    assert "zeroed 1 non-finite texture coordinates" in str(caught[0].message)
    assert m.uv[2].tolist() == [0, 0]


def test_smooth_normals_are_area_weighted() -> None:
    # A big triangle in z=0 and a small one in x=0 share vertex 0: its normal leans to the big one.
    pos = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [0, 0, 1], [0, 1, 0]], dtype=float)
    n = smooth_vertex_normals(pos, [[0, 1, 2], [0, 4, 3]])
    big, small = 50.0, 0.5
    np.testing.assert_allclose(n[0], np.array([small, 0, big]) / np.hypot(small, big))


def test_smooth_normals_weld_split_vertices() -> None:
    # A ridge: the two copies of each top vertex get the same (averaged) normal.
    pos = np.array([[0, 0, 0], [1, 1, 0], [0, 0, 1], [1, 1, 0], [2, 0, 0], [2, 0, 1], [1, 1, 1], [1, 1, 1]], float)
    faces = [[0, 2, 1], [3, 5, 4], [1, 2, 6], [3, 7, 5]]
    n = smooth_vertex_normals(pos, faces)
    np.testing.assert_allclose(n[1], n[3])
    np.testing.assert_allclose(n[1], [0, 1, 0], atol=1e-12)


def test_back_to_back_sheets_keep_their_own_normals() -> None:
    # The welded sum cancels; each copy falls back to its own faces.
    pos = np.concatenate([QUAD, QUAD])
    faces = np.concatenate([QUAD_FACES, QUAD_FACES[:, ::-1] + 4])
    n = smooth_vertex_normals(pos, faces)
    np.testing.assert_array_equal(n[:4], [[0, 0, 1]] * 4)
    np.testing.assert_array_equal(n[4:], [[0, 0, -1]] * 4)


def test_mesh_object_from_arrays_repairs_and_plain_constructor_refuses() -> None:
    obj = MeshObject.from_arrays("q", QUAD, QUAD_FACES)
    np.testing.assert_array_equal(obj.normals, [[0, 0, 1]] * 4)
    with pytest.raises(SceneError, match="from_arrays"):
        MeshObject("q", QUAD, QUAD_FACES, np.zeros((4, 3)))


@pytest.mark.skipif(not TEAPOT_OBJ.is_file(), reason="shared teapot.obj not present")
def test_shared_teapot_obj_is_repaired_to_consistent_unit_normals(tmp_path: Path) -> None:
    (tmp_path / "s.json").write_text('{"format": "rendergraph.scene", "version": 1, "lights": [], "objects": '
                                     f'[{{"mesh": "{TEAPOT_OBJ}"}}]}}')  # no lights on purpose: no NoLightsWarning
    scene, caught = recorded(load_scene, tmp_path / "s.json")
    assert len(caught) == 1 and "normals facing against their triangles" in str(caught[0].message)
    pot = scene.objects[0]
    assert len(pot.faces) == 896 and pot.uv is not None
    np.testing.assert_allclose(np.linalg.norm(pot.normals, axis=1), 1.0)
    # Interpolated normals never pass through zero: sample each triangle's barycentric range.
    b = np.array([(i, j, 8 - i - j) for i in range(9) for j in range(9 - i)], dtype=float) / 8
    interpolated = np.einsum("sc,fcj->fsj", b, pot.normals[pot.faces])
    assert np.linalg.norm(interpolated, axis=-1).min() > 0.25  # the spout lip curls sharply: 0.29
    # No triangle faces against all three of its vertex normals (the knob pole's slivers did).
    p = pot.positions[pot.faces]
    face_n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert not (np.einsum("fj,fcj->fc", face_n, pot.normals[pot.faces]) < 0).all(axis=1).any()


@pytest.mark.skipif(not TEAPOT_OBJ.is_file(), reason="shared teapot.obj not present")
def test_shared_teapot_obj_raw_normals_do_pass_through_zero() -> None:
    # The premise of the test above: without repair, some triangle interpolates to ~zero.
    from rendergraph.scene.meshfile import read_mesh_file

    part = read_mesh_file(TEAPOT_OBJ).parts[0]
    n = part.normals / np.linalg.norm(part.normals, axis=1, keepdims=True)
    b = np.array([(i, j, 8 - i - j) for i in range(9) for j in range(9 - i)], dtype=float) / 8
    assert np.linalg.norm(np.einsum("sc,fcj->fsj", b, n[part.faces]), axis=-1).min() < 0.05
