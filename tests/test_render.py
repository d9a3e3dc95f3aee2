"""``rendergraph render``: staging (up axis, framing, the default rig, the ground), turntables run
by one executor, the animated file, and the command line around them."""

from __future__ import annotations

import contextlib
import io
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rendergraph import Executor, Graph
from rendergraph.animation import write_animation
from rendergraph.cli.main import main
from rendergraph.errors import RenderGraphError, SceneError
from rendergraph.frames import (
    FrameJob,
    orbit_angles,
    run_frames,
    scene_nodes,
    turntable_jobs,
    turntable_overrides,
)
from rendergraph.imageio import ImageFileError
from rendergraph.render.gbuffer import render_gbuffer
from rendergraph.scene import Scene, load_scene
from rendergraph.scene.framing import DEFAULT_FILL, default_lights, fit_camera, orbit_camera
from rendergraph.scene.loader import NoLightsWarning
from rendergraph.scene.stage import StagingWarning, stage_model, stage_scene

trimesh = pytest.importorskip("trimesh")


def _cli(*args: str) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main([str(a) for a in args])
    return rc, err.getvalue()


def _write(folder: Path, name: str, mesh) -> Path:  # noqa: ANN001 - a trimesh mesh
    data = mesh.export(file_type=Path(name).suffix[1:])
    path = folder / name
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    return path


def _spider(folder: Path, suffix: str = ".stl", z_up: bool = False) -> Path:
    """A long, low, many-legged model: the kind that came out small under the old framing."""
    parts = [trimesh.creation.icosphere(subdivisions=1, radius=0.4)]
    for k in range(8):
        a = 2 * np.pi * k / 8
        leg = trimesh.creation.box(extents=(2.4, 0.08, 0.08))
        leg.apply_transform(trimesh.transformations.rotation_matrix(a, [0, 1, 0]))
        leg.apply_translation([1.2 * np.cos(a), -0.2, -1.2 * np.sin(a)])
        parts.append(leg)
    mesh = trimesh.util.concatenate(parts)
    if z_up:  # the same model as a Z-up file stores it
        mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    return _write(folder, f"spider{suffix}", mesh)


def _model_mask(scene: Scene) -> np.ndarray:
    """``(H, W) bool``: pixels the model covers (not the ground)."""
    g = render_gbuffer(scene, outputs=["object_id", "mask"])
    model_ids = [i for i, o in enumerate(scene.objects) if o.source != "staging"]
    return np.isin(g["object_id"][..., 0], model_ids) & (g["mask"][..., 0] > 0)


def _share(mask: np.ndarray) -> tuple[float, float, float, float]:
    """The mask's span as a share of the width and of the height, and its centre's offset from
    the image centre (in pixels, x and y)."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    h, w = mask.shape
    span_x, span_y = (cols[-1] - cols[0] + 1) / w, (rows[-1] - rows[0] + 1) / h
    return span_x, span_y, (cols[-1] + cols[0] + 1) / 2 - w / 2, (rows[-1] + rows[0] + 1) / 2 - h / 2


# -- framing ----------------------------------------------------------------------------------


@pytest.mark.parametrize("size", [(256, 256), (320, 180), (150, 300)])
@pytest.mark.parametrize("z_up", [False, True], ids=["y-up", "z-up"])
def test_model_fills_the_stated_share_of_the_frame(tmp_path, size, z_up):
    # Rule: the projected bounds span `fill` of the tighter axis (within a pixel at each edge,
    # the rasteriser's coverage of the extreme vertices) and are centred (within a pixel).
    path = _spider(tmp_path, z_up=z_up)
    scene = stage_model(path, up="z" if z_up else "y", ground=False, size=size)
    span_x, span_y, dx, dy = _share(_model_mask(scene))
    w, h = size
    tighter = max(span_x, span_y)
    assert abs(tighter - DEFAULT_FILL) <= 2.0 / (w if span_x >= span_y else h)
    assert min(span_x, span_y) < tighter + 1e-9
    assert abs(dx) <= 1.0 and abs(dy) <= 1.0


def test_z_up_file_stands_up():
    # Its height (+Z in the file) becomes +Y: the spider's legs spread in X and Z, not in Y.
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        scene = stage_model(_spider(Path(d), z_up=True), up="z", ground=False)
        lying = stage_model(_spider(Path(d), z_up=True), ground=False)  # not told: lies on its side
    extent = np.ptp(scene.bounds(), axis=0)
    assert extent[1] < 0.5 * min(extent[0], extent[2])
    assert np.ptp(lying.bounds(), axis=0)[1] > 2 * extent[1]


def test_old_framing_was_small_and_new_fills(tmp_path):
    # The measurement behind the issue: load_scene's sphere framing leaves a wide model at
    # about 40% of the width; staging fills DEFAULT_FILL.
    path = _spider(tmp_path)
    old = load_scene(path).with_resolution(256, 256)
    old_share = _share(render_gbuffer(old, outputs=["mask"])["mask"][..., 0] > 0)[0]
    new_share = _share(_model_mask(stage_model(path, ground=False, size=(256, 256))))[0]
    assert old_share < 0.6 and abs(new_share - DEFAULT_FILL) < 0.01


def test_turntable_framing_keeps_every_frame_within_fill_and_one_reaches_it(tmp_path):
    path = _spider(tmp_path)
    angles = orbit_angles(8, 360.0)
    scene = stage_model(path, ground=False, size=(200, 200), orbits_deg=angles)
    shares = []
    for a in angles:
        frame = scene.with_camera(orbit_camera(scene.camera, a))
        mask = _model_mask(frame)
        rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
        # Farthest covered pixel from the centre, as a share of the half-frame.
        reach = max(100 - cols[0], cols[-1] + 1 - 100, 100 - rows[0], rows[-1] + 1 - 100) / 100
        shares.append(reach)
    assert max(shares) <= DEFAULT_FILL + 0.01
    assert max(shares) >= DEFAULT_FILL - 0.01


def test_fit_camera_checks_its_arguments():
    pts = np.array([[0.0, 0, 0], [1, 1, 1]])
    with pytest.raises(SceneError, match=r"fill must be in \(0, 1\]"):
        fit_camera(pts, fill=0.0)
    with pytest.raises(SceneError, match="elevation must be strictly between -90 and 90"):
        fit_camera(pts, elevation_deg=90.0)
    with pytest.raises(SceneError, match="smaller than"):
        fit_camera(np.zeros((3, 3)))
    far_ground = np.array([-50.0, 0.0, -50.0])  # in front of the camera, far behind the model
    cam = fit_camera(pts, extra_points=[far_ground])
    assert cam.far > (far_ground - cam.position) @ cam.forward > 10 * fit_camera(pts).far


# -- lights -------------------------------------------------------------------------------------


DOCS_PRIMITIVES = {"format": "rendergraph.scene", "version": 1,
                   "materials": [{"name": "clay", "diffuse": 0.7}],
                   "objects": [{"name": "floor", "primitive": "plane", "size": [20, 10], "material": "clay"},
                               {"primitive": "box", "size": [1, 2, 0.5], "transform": {"translate": [-2, 1, 0]}},
                               {"primitive": "sphere", "radius": 0.75, "transform": {"translate": [2, 0.75, 0]}}]}


def _lit_mean(scene: Scene) -> float:
    r = Executor().run(Graph.load("builtin:phong"), scene=scene.with_resolution(64, 64),
                       outputs=["tm.image", "gb.mask"])
    return float(r["tm.image"][r["gb.mask"][..., 0] > 0].mean())


def test_scene_file_without_lights_warns_naming_the_default_rig(tmp_path):
    (tmp_path / "s.json").write_text(json.dumps(DOCS_PRIMITIVES))
    with pytest.warns(NoLightsWarning) as record:
        dark = load_scene(tmp_path / "s.json")
    text = str(record[0].message)
    assert 's.json: no "lights", so it renders nearly black; add "lights": "default" for the default rig' in text
    assert "ambient 0.2 and a shadow-casting sun of 1 travelling [0.55, -1, -0.15]" in text
    assert dark.lights == () and _lit_mean(dark) == 0.0


def test_lights_default_uses_the_rig_silently_and_an_empty_list_means_none(tmp_path):
    (tmp_path / "d.json").write_text(json.dumps({**DOCS_PRIMITIVES, "lights": "default"}))
    (tmp_path / "e.json").write_text(json.dumps({**DOCS_PRIMITIVES, "lights": []}))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lit = load_scene(tmp_path / "d.json")
        none = load_scene(tmp_path / "e.json")
    assert [light.describe() for light in lit.lights] == [light.describe() for light in default_lights()]
    assert none.lights == ()
    assert _lit_mean(lit) > 100  # the objects, no longer black: mean 8-bit level over them
    with pytest.raises(SceneError, match=r'lights: must be a list of light objects or "default" \(the default rig\), '
                                         r'got "defualt"'):
        (tmp_path / "t.json").write_text(json.dumps({**DOCS_PRIMITIVES, "lights": "defualt"}))
        load_scene(tmp_path / "t.json")


def test_staged_model_gets_the_default_rig_and_a_scene_file_keeps_its_lights(tmp_path):
    scene = stage_model(_spider(tmp_path))
    assert [light.name for light in scene.lights] == ["ambient", "sun"]
    own = {**DOCS_PRIMITIVES, "lights": [{"type": "ambient", "name": "only", "intensity": 0.5}]}
    (tmp_path / "own.json").write_text(json.dumps(own))
    assert [light.name for light in stage_model(tmp_path / "own.json").lights] == ["only"]
    assert [light.name for light in stage_model(tmp_path / "own.json", lights="default").lights] == ["ambient", "sun"]
    (tmp_path / "none.json").write_text(json.dumps(DOCS_PRIMITIVES))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # staging a scene file without lights lights it, silently
        assert [light.name for light in stage_model(tmp_path / "none.json").lights] == ["ambient", "sun"]


# -- the ground --------------------------------------------------------------------------------


def test_ground_lies_under_the_model_and_catches_its_shadow(tmp_path):
    scene = stage_model(_spider(tmp_path), size=(128, 128))
    ground = scene.objects[-1]
    assert ground.name == "ground" and ground.source == "staging"
    model_low = min(o.world_positions[:, 1].min() for o in scene.objects[:-1])
    assert ground.world_positions[:, 1].max() < model_low
    r = Executor().run(Graph.load("builtin:shadow"), scene=scene, outputs=["sun.visibility", "gb.object_id"])
    on_ground = r["gb.object_id"][..., 0] == len(scene.objects) - 1
    shadowed = on_ground & (r["sun.visibility"][..., 0] < 0.5)
    assert on_ground.sum() > 1000 and shadowed.sum() > 100


def test_ground_default_is_on_for_models_and_off_for_scene_files(tmp_path):
    assert stage_model(_spider(tmp_path)).objects[-1].name == "ground"
    (tmp_path / "s.json").write_text(json.dumps({**DOCS_PRIMITIVES, "lights": "default"}))
    assert all(o.source != "staging" for o in stage_model(tmp_path / "s.json").objects)
    assert all(o.source != "staging" for o in stage_model(_spider(tmp_path), ground=False).objects)


# -- the file's camera ----------------------------------------------------------------------------


def test_camera_file_keeps_a_gltf_camera_and_auto_reframes(tmp_path):
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    s = trimesh.Scene(box)
    s.camera_transform = trimesh.transformations.translation_matrix([0.3, 0.2, 6.0])
    (tmp_path / "c.glb").write_bytes(s.export(file_type="glb"))
    own = load_scene(tmp_path / "c.glb").camera
    kept = stage_model(tmp_path / "c.glb", camera="file", ground=False)
    np.testing.assert_allclose(kept.camera.position, own.position)
    framed = stage_model(tmp_path / "c.glb", ground=False, size=(128, 128))
    assert abs(_share(_model_mask(framed))[0] - DEFAULT_FILL) < 0.02


def test_scene_files_keep_their_camera_by_default_and_model_files_are_framed(tmp_path):
    doc = {**DOCS_PRIMITIVES, "lights": "default",
           "camera": {"position": [0, 4, 12], "target": [0, 0.5, 0], "fov_y": 40, "near": 0.5, "far": 60}}
    (tmp_path / "s.json").write_text(json.dumps(doc))
    np.testing.assert_allclose(stage_model(tmp_path / "s.json").camera.position, [0, 4, 12])
    assert not np.allclose(stage_model(tmp_path / "s.json", camera="auto").camera.position, [0, 4, 12])
    np.testing.assert_allclose(stage_model("builtin:teapot").camera.position, load_scene("builtin:teapot").camera.position)


def test_camera_file_without_one_frames_and_says_so(tmp_path):
    with pytest.warns(StagingWarning, match="the file has no camera of its own; framed automatically"):
        stage_model(_spider(tmp_path), camera="file")


def test_stage_scene_refuses_bad_values():
    scene = load_scene("builtin:teapot")
    with pytest.raises(SceneError, match="camera must be one of auto, file"):
        stage_scene(scene, camera="front")
    with pytest.raises(SceneError, match="up must be one of y, z"):
        stage_scene(scene, up="x")


# -- frames through one executor ----------------------------------------------------------------------


def test_orbit_angles_and_jobs():
    assert orbit_angles(4, 360.0) == [0.0, 90.0, 180.0, 270.0]
    assert orbit_angles(3, 720.0) == [0.0, 240.0, 120.0]  # within (-360, 360), as the scene pass takes
    assert turntable_jobs(2, 90.0, nodes=["a", "b"]) == [FrameJob(0, ("a.orbit_deg=0.0", "b.orbit_deg=0.0")),
                                                          FrameJob(1, ("a.orbit_deg=45.0", "b.orbit_deg=45.0"))]
    with pytest.raises(RenderGraphError, match="at least one frame"):
        orbit_angles(0, 360.0)
    assert scene_nodes(Graph.load("builtin:toon")) == ["scene"]


def _camera_dependent(result) -> set[str]:  # noqa: ANN001 - a RunResult
    """Nodes that read the camera, and everything downstream of one."""
    reads = {n.node for n in result.nodes if n.scene_parts and "camera" in n.scene_parts}
    order = [n.id for n in result.plan.order]
    for node in order:
        spec = result.plan.node(node)
        if any(ref.node in reads for ref in spec.inputs.values()):
            reads.add(node)
    return reads


def test_turntable_frames_reuse_what_does_not_read_the_camera(tmp_path):
    scene = stage_model(_spider(tmp_path), size=(64, 64), orbits_deg=orbit_angles(4, 360.0))
    graph = Graph.load("builtin:toon")
    assert turntable_overrides(graph) == ["sun_map.fit=scene", "sun_map.resolution=2048"]
    results = list(run_frames(graph, turntable_jobs(4, 360.0), scene=scene, overrides=turntable_overrides(graph)))
    assert [job.index for job, _ in results] == [0, 1, 2, 3]
    assert all(n.status == "ran" for n in results[0][1].nodes)
    moving = _camera_dependent(results[0][1])
    still = {n.node for n in results[0][1].nodes} - moving - {"scene"}
    assert "sun_map" in still  # fitted to the scene, the fixed sun's shadow map does not read the camera
    for _, r in results[1:]:
        status = {n.node: n.status for n in r.nodes}
        assert all(status[n] == "cached" for n in still), status
        assert all(status[n] == "ran" for n in moving), status
    frames = [r["tm.image"] for _, r in results]
    assert all(not np.array_equal(frames[0], f) for f in frames[1:])  # the camera really moved


def test_animation_files(tmp_path):
    frames = [np.full((6, 8, 3), 40 * i, np.uint8) for i in range(5)]
    for name in ("a.gif", "a.png"):
        write_animation(tmp_path / name, frames, fps=10)
        with Image.open(tmp_path / name) as im:
            assert im.n_frames == 5 and im.size == (8, 6)
    with pytest.raises(ImageFileError, match="name it .gif or .png"):
        write_animation(tmp_path / "a.mp4", frames)
    with pytest.raises(ImageFileError, match="frame 1 is uint8 \\(3, 3, 3\\)"):
        write_animation(tmp_path / "b.gif", [frames[0], np.zeros((3, 3, 3), np.uint8)])
    with pytest.raises(ImageFileError, match="no frames"):
        write_animation(tmp_path / "c.gif", [])


# -- the command line -------------------------------------------------------------------------------


def test_render_a_model_file(tmp_path, monkeypatch):
    _spider(tmp_path, ".obj")
    monkeypatch.chdir(tmp_path)
    rc, err = _cli("render", "spider.obj", "--size", "96x64", "--look", "phong")
    assert rc == 0, err
    assert "wrote spider.png" in err and "spider.obj:" in err
    assert Image.open(tmp_path / "spider.png").size == (96, 64)


def test_render_turntable_writes_numbered_frames_and_an_animation(tmp_path, monkeypatch):
    _spider(tmp_path, ".ply")
    monkeypatch.chdir(tmp_path)
    rc, err = _cli("render", "spider.ply", "--frames", "5", "--orbit", "360", "--size", "48", "-o", "turn.png")
    assert rc == 0, err
    assert sorted(p.name for p in tmp_path.glob("turn_*.png")) == [f"turn_{i:03d}.png" for i in range(5)]
    with Image.open(tmp_path / "turn.png") as apng:
        assert apng.n_frames == 5
    assert err.count("frame ") == 5 and "cached" in err.splitlines()[1]


def test_render_exr_and_other_looks(tmp_path, monkeypatch):
    _spider(tmp_path, ".off")
    monkeypatch.chdir(tmp_path)
    rc, err = _cli("render", "spider.off", "--size", "32", "-o", "s.exr", "-q")
    assert rc == 0, err
    assert (tmp_path / "s.exr").is_file()
    rc, err = _cli("render", "spider.off", "--size", "32", "--look", "gtao", "-o", "ao.png", "-q")
    assert rc == 0, err


@pytest.mark.parametrize("args, expect", [
    (["--orbit", "90"], "--orbit turns the camera over a turntable's frames, and there is one frame"),
    (["--frames", "3", "-o", "t.mp4"], "a turntable is written as an animation, .gif or .png"),
    (["-o", "t.jpg"], "cannot tell the format from .jpg"),
    (["--look", "tooon"], "did you mean 'builtin:toon'"),
])
def test_render_errors_are_one_line(tmp_path, monkeypatch, args, expect):
    _spider(tmp_path)
    monkeypatch.chdir(tmp_path)
    rc, err = _cli("render", "spider.stl", "--size", "16", *args)
    assert rc == 2 and expect in err and "Traceback" not in err


def test_render_missing_model_is_exit_2(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc, err = _cli("render", "nothere.glb")
    assert rc == 2 and "nothere.glb" in err and "not found" in err


def test_render_watch_renders_again_when_a_file_the_model_names_changes(tmp_path, monkeypatch):
    # The model's MTL (not the model itself) is edited: the watch sees it, renders again with
    # the new colour, and Ctrl-C ends it with status 0.
    import time

    import rendergraph.cli.watch as watch_module

    (tmp_path / "m.mtl").write_text("newmtl red\nKd 0.9 0.1 0.1\n")
    (tmp_path / "m.obj").write_text("mtllib m.mtl\nusemtl red\nv -1 0 -1\nv 1 0 -1\nv 1 0 1\nv -1 0 1\nv 0 1.5 0\n"
                                    "f 1 5 2\nf 2 5 3\nf 3 5 4\nf 4 5 1\nf 1 2 3\nf 1 3 4\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(watch_module, "INTERVAL", 0.02)
    pictures: list[np.ndarray] = []
    deadline = time.monotonic() + 120
    state = {"mtime": None}

    def step(seconds):
        time.sleep(seconds)
        png = tmp_path / "m.png"
        mtime = png.stat().st_mtime_ns if png.exists() else None
        if time.monotonic() > deadline or len(pictures) == 2:
            raise KeyboardInterrupt
        if mtime is not None and mtime != state["mtime"]:
            state["mtime"] = mtime
            pictures.append(np.asarray(Image.open(png).convert("RGB")))
            if len(pictures) == 1:
                (tmp_path / "m.mtl").write_text("newmtl red\nKd 0.1 0.1 0.9\n")  # now blue

    monkeypatch.setattr(watch_module, "_sleep", step)
    rc, err = _cli("render", "m.obj", "--size", "48", "--look", "phong", "--no-ground", "--watch", "-o", "m.png")
    assert rc == 0, err
    assert len(pictures) == 2 and "changed: m.mtl" in err
    red, blue = (p.reshape(-1, 3).astype(int) for p in pictures)
    assert (red[:, 0] - red[:, 2]).max() > 50 and (blue[:, 2] - blue[:, 0]).max() > 50
