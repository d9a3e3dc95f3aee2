"""Bad input the way real files bring it: each is a clear error naming the file, never a crash."""

from __future__ import annotations

import base64
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from rendergraph.errors import SceneError
from rendergraph.scene import load_scene

SHARED = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "meshes"


def write_gltf(path: Path, positions: np.ndarray, indices: np.ndarray) -> Path:
    """A minimal glTF 2.0 file with one triangle mesh in an embedded buffer."""
    pb = positions.astype("<f4").tobytes()
    ib = indices.astype("<u4").tobytes()
    data = pb + ib
    finite = np.nan_to_num(positions, posinf=1e30, neginf=-1e30)
    doc = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "buffers": [{"byteLength": len(data),
                     "uri": "data:application/octet-stream;base64," + base64.b64encode(data).decode()}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": len(pb)},
                        {"buffer": 0, "byteOffset": len(pb), "byteLength": len(ib)}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": len(positions), "type": "VEC3",
                       "min": finite.min(0).tolist(), "max": finite.max(0).tolist()},
                      {"bufferView": 1, "componentType": 5125, "count": len(indices), "type": "SCALAR"}],
    }
    path.write_text(json.dumps(doc))
    return path


TRI = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def test_gltf_indices_out_of_range(tmp_path):
    path = write_gltf(tmp_path / "oor.gltf", TRI, np.array([0, 1, 5]))
    with pytest.raises(SceneError, match=r"oor.gltf: meshes\[0\].primitives\[0\].indices: accessors\[1\] holds vertex "
                                         r"index 5 .*but POSITION has 3 vertices"):
        load_scene(path)


def test_gltf_infinite_vertex(tmp_path):
    bad = TRI.copy()
    bad[1, 0] = np.inf
    path = write_gltf(tmp_path / "inf.gltf", bad, np.array([0, 1, 2]))
    with pytest.raises(SceneError, match=r"inf.gltf: mesh 'inf': 1 of 3 vertices have NaN or Inf coordinates"):
        load_scene(path)


def test_malformed_obj_lines_are_an_error_naming_the_file(tmp_path):
    path = tmp_path / "bad.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1\nvt abc def\nf 1 2 3\nf 1 2 x\n")
    with pytest.raises(SceneError, match="bad.obj: cannot parse the file"):
        load_scene(path)


def test_unknown_obj_statements_are_ignored_as_the_format_says(tmp_path):
    # OBJ readers skip statements they do not know; the geometry must still be complete.
    path = tmp_path / "extra.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nfoo bar\nf 1 2 3\nf 1 3 4\n")
    assert load_scene(path).geometry().n_faces == 2


@pytest.mark.skipif(not SHARED.exists(), reason="../shared/data/meshes is not present")
@pytest.mark.parametrize("name", ["bunny.obj", "teapot.obj"])
# Rule: the shared real-world meshes load, frame themselves and render with finite normals.
def test_shared_meshes_render_lit(name):
    from rendergraph.render.gbuffer import render_gbuffer

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the shared teapot's known repairs warn once
        scene = load_scene(SHARED / name).with_resolution(48, 48)
    g = render_gbuffer(scene)
    covered = g["mask"][..., 0] > 0
    assert 0.05 < covered.mean() < 0.95  # framed: neither a speck nor a wall
    assert np.isfinite(g["normal"]).all()

