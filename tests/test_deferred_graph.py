"""The shipped deferred graphs end to end: scene -> gbuffer -> phong -> tonemap."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from rendergraph import Executor, Graph
from rendergraph.cli.main import main
from rendergraph.exr import read_exr
from rendergraph.render.tonemap import tonemap

GRAPHS = Path(__file__).parent.parent / "graphs"


def small(path, size=48):
    return [f"scene.width={size}", f"scene.height={size}"]


def test_phong_graph_renders_a_lit_teapot():
    r = Executor().run(Graph.load(GRAPHS / "phong.json"), overrides=small("phong"))
    img = r["tm.image"]
    assert img.shape == (48, 48, 3) and img.dtype == np.uint8
    assert img.std() > 10 and img.max() > 150  # lit, with shading variation


def test_gbuffer_debug_dumps_every_channel(tmp_path):
    r = Executor().run(Graph.load(GRAPHS / "gbuffer_debug.json"), overrides=small("gb"), dump_dir=tmp_path)
    im = read_exr(tmp_path / "gb.exr")
    names = list(im.channels)
    for expected in ["position.X", "normal.Z", "depth.Z", "albedo.R", "specular.B", "shininess.Y", "object_id.Y",
                     "material_id.Y", "mask.Y", "uv.U", "uv.V"]:
        assert expected in names
    assert im.dtypes["object_id.Y"] == np.float32  # exact integers, -1 background (read by any tool)
    np.testing.assert_array_equal(im.channels["object_id.Y"], r["gb.object_id"][..., 0])
    np.testing.assert_array_equal(im.channels["depth.Z"], r["gb.depth"][..., 0])


def test_scene_override_and_precedence(tmp_path):
    g = Graph.load(GRAPHS / "phong.json")
    scene_file = tmp_path / "one.json"
    scene_file.write_text(json.dumps({
        "format": "rendergraph.scene", "version": 1,
        "camera": {"position": [0, 0, 5], "target": [0, 0, 0], "fov_y": 45, "near": 0.1, "far": 100,
                   "resolution": [16, 12]},
        "lights": [{"type": "directional", "direction": [0, 0, -1]}],
        "objects": [{"name": "ball", "primitive": "sphere", "radius": 1.0}],
    }))
    r = Executor().run(g, scene=str(scene_file))
    assert r["tm.image"].shape == (12, 16, 3)


def test_rerun_with_changed_lighting_keeps_gbuffer():
    ex = Executor()
    g = Graph.load(GRAPHS / "phong.json")
    ex.run(g, overrides=small("phong"))
    r = ex.run(g, overrides=small("phong") + ["lit.model=phong"])
    assert r.ran() == ["lit", "tm"]


def test_cli_renders_png(tmp_path, capsys):
    out = tmp_path / "teapot.png"
    assert main(["run", str(GRAPHS / "phong.json"), "-o", str(out), "--set", "scene.width=32", "--set",
                 "scene.height=24", "-q"]) == 0
    from rendergraph.imageio import read_png

    assert read_png(out).shape == (24, 32, 3)


def test_tonemap_exposure_and_reinhard():
    c = np.array([[[0.0, 0.5, 4.0]]], np.float32)
    assert tonemap(c).tolist() == [[[0, 188, 255]]]
    assert tonemap(c, exposure=-3.0)[0, 0, 2] == tonemap(np.array([[[0.5, 0.5, 0.5]]], np.float32))[0, 0, 0]
    r = tonemap(c, operator="reinhard")
    assert r[0, 0, 2] < 255 and r[0, 0, 1] < 188


def test_tonemap_kernel_matches_exact_encoder():
    from rendergraph.imageio import encode_srgb8
    from rendergraph.render.tonemap import SRGB8_THRESHOLDS

    rng = np.random.default_rng(1)
    x = np.concatenate([rng.random(5000) * 1.2 - 0.1, [0.0, 1.0, np.nan, np.inf, -np.inf, 1e-12]])
    # Values near every code boundary, but not within rounding distance of it.
    x = np.concatenate([x, SRGB8_THRESHOLDS * (1 + 1e-9), SRGB8_THRESHOLDS * (1 - 1e-9)])
    img = x.reshape(1, -1, 1).repeat(3, axis=2)
    np.testing.assert_array_equal(tonemap(img.astype(np.float64)), encode_srgb8(img.astype(np.float64)))


def test_scene_is_reloaded_only_when_a_file_changes(tmp_path):
    import os
    import time

    mesh = tmp_path / "tri.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    g = Graph.load(GRAPHS / "phong.json")
    ex = Executor()
    r1 = ex.run(g, scene=str(mesh), overrides=small("phong"))
    assert r1.ran() == ["scene", "gb", "lit", "tm"]
    assert ex.run(g, scene=str(mesh), overrides=small("phong")).ran() == []  # same content: all cached
    mesh.write_text("v 0 0 0\nv 2 0 0\nv 0 1 0\nf 1 2 3\n")  # same size, new content
    os.utime(mesh, ns=(time.time_ns(), time.time_ns() + 10_000_000))
    assert ex.run(g, scene=str(mesh), overrides=small("phong")).ran() == ["scene", "gb", "lit", "tm"]


def test_tonemap_counts_thresholds_exactly_at_every_boundary():
    # The look-up table must give exactly the number of thresholds <= x, also for x on a
    # threshold, one ulp either side of it, and on the edges of the look-up buckets.
    from rendergraph.render.tonemap import SRGB8_BUCKET_COUNT, SRGB8_THRESHOLDS

    t = SRGB8_THRESHOLDS
    edges = np.arange(SRGB8_BUCKET_COUNT + 1) / SRGB8_BUCKET_COUNT
    x = np.concatenate([t, np.nextafter(t, -np.inf), np.nextafter(t, np.inf), edges, np.nextafter(edges, -np.inf),
                        np.nextafter(edges, np.inf), [0.0, -0.0, 5e-324, -1.0, 1.0, 2.0, 1e300, np.inf]])
    expected = np.searchsorted(t, x, side="right")
    got = tonemap(x.reshape(1, -1, 1).astype(np.float64))[0, :, 0]
    np.testing.assert_array_equal(got, expected)
