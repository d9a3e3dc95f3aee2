"""The scene limits of :mod:`rendergraph.scene.limits` hold at their ends.

Rule: inside the stated range of lengths the renderer is scale-invariant -- the shipped graphs
give the same image (within one 8-bit level) for the teapot-on-a-plane scene scaled to either
end of the range as at scale 1 -- and just past an end the scene is refused, naming the limit.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rendergraph import Executor, Graph
from rendergraph.errors import SceneError
from rendergraph.scene import load_scene
from rendergraph.scene.limits import MAX_CAMERA_COORDINATE, MAX_COORDINATE, MIN_LENGTH

GRAPHS = Path(__file__).resolve().parents[2] / "graphs"
SHIPPED = ["phong", "deferred", "toon", "shadow", "line_art", "wireframe", "halftone"]
#: The plane reaches +-30 s in x and z; the scene is about 85 s across.
PLANE_REACH = 30.0
ACROSS = 85.0
SCALE_MAX = MAX_COORDINATE / PLANE_REACH / 1.01
SCALE_MIN = MIN_LENGTH / ACROSS * 1.5


def scene_file(folder: Path, scale: float) -> Path:
    path = folder / f"scaled_{scale:g}.json"
    path.write_text(json.dumps({
        "format": "rendergraph.scene", "version": 1,
        "lights": [{"type": "ambient", "intensity": 0.2},
                   {"type": "directional", "direction": [-1, -2, -1], "casts_shadows": True}],
        "objects": [{"primitive": "teapot", "resolution": 6, "transform": {"scale": scale}},
                    {"primitive": "plane", "transform": {"scale": 6 * scale}}]}))
    return path


@pytest.fixture(scope="module")
def images(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, float], np.ndarray]:
    folder = tmp_path_factory.mktemp("scaled")
    ex = Executor()
    out = {}
    for scale in (1.0, SCALE_MIN, SCALE_MAX):
        path = scene_file(folder, scale)
        for name in SHIPPED:
            result = ex.run(Graph.load(GRAPHS / f"{name}.json"), scene=str(path),
                            overrides=["scene.width=24", "scene.height=24"])
            out[name, scale] = np.asarray(result.outputs[str(result.plan.requested[0])], dtype=np.int16)
    return out


@pytest.mark.parametrize("scale", [SCALE_MIN, SCALE_MAX], ids=["smallest", "largest"])
@pytest.mark.parametrize("graph", SHIPPED)
def test_same_image_at_the_ends_of_the_range(images: dict, graph: str, scale: float) -> None:
    reference, scaled = images[graph, 1.0], images[graph, scale]
    diff = np.abs(scaled - reference)
    assert diff.max() <= 1, f"{graph} at scale {scale:g}: {int((diff > 1).sum())} pixels differ by up to {diff.max()}"


def test_just_past_the_largest_coordinate_is_refused(tmp_path: Path) -> None:
    with pytest.raises(SceneError, match=r"mesh 'plane': its transform places it too far out: .*beyond \+-1e\+15"):
        load_scene(scene_file(tmp_path, SCALE_MAX * 1.03))


def test_just_past_the_smallest_length_is_refused(tmp_path: Path) -> None:
    with pytest.raises(SceneError, match=r"scaled_.*\.json: the scene is only .* across, smaller than 1e-30"):
        load_scene(scene_file(tmp_path, SCALE_MIN / 2))


def test_a_uniform_scale_of_1e_5_is_not_singular(tmp_path: Path) -> None:
    # The old absolute determinant test (|det| < 1e-12) refused any uniform scale below 1e-4.
    scene = load_scene(scene_file(tmp_path, 1e-5))
    assert scene.bounds()[1].max() == pytest.approx(30 * 1e-5 * 1.0, rel=1e-12)


def test_camera_at_the_ends_of_its_range_renders_finite(tmp_path: Path) -> None:
    # near at the smallest length, far at the farthest coordinate: a depth range of 1e47.
    path = tmp_path / "camera.json"
    path.write_text(json.dumps({
        "format": "rendergraph.scene", "version": 1,
        "camera": {"position": [3, 2, 4], "target": [0, 0.5, 0], "near": MIN_LENGTH, "far": MAX_CAMERA_COORDINATE},
        "objects": [{"primitive": "sphere", "segments": 12, "rings": 6}]}))
    result = Executor().run(Graph.load(GRAPHS / "phong.json"), scene=str(path),
                            overrides=["scene.width=16", "scene.height=16"], outputs=["gb.normal", "tm.image"])
    normal = result.outputs["gb.normal"]
    assert np.isfinite(normal).all()
    assert len(np.unique(result.outputs["tm.image"].reshape(-1, 3), axis=0)) > 1


@pytest.mark.parametrize("field, value, message", [
    ("position", [MAX_CAMERA_COORDINATE * 2, 0, 0], r"camera position .* is beyond \+-1e\+17"),
    ("far", MAX_CAMERA_COORDINATE * 2, r"camera far 2e\+17 is beyond 1e\+17"),
    ("near", MIN_LENGTH / 2, r"camera near 5e-31 is below 1e-30"),
])
def test_camera_just_past_its_range_is_refused(tmp_path: Path, field: str, value, message: str) -> None:
    camera = {"position": [3, 2, 4], "target": [0, 0.5, 0], field: value}
    path = tmp_path / "camera.json"
    path.write_text(json.dumps({"format": "rendergraph.scene", "version": 1, "camera": camera,
                                "objects": [{"primitive": "box"}]}))
    with pytest.raises(SceneError, match=message):
        load_scene(path)
