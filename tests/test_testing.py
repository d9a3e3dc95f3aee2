"""rendergraph.testing: run_node, assert_buffers_close and check_golden, one rule per test."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from rendergraph import BufferSpec, Executor, Graph, Input, Output, Pass, param, register_pass
from rendergraph.buffers import AO, COLOR, DEPTH, MASK, NORMAL_VIEW, OBJECT_ID, POSITION_VIEW, SRGB8, TANGENT_VIEW
from rendergraph.errors import ParameterError, PassExecutionError
from rendergraph.imageio import read_png
from rendergraph.registry import available_names, get_pass
from rendergraph.testing import (
    OUTPUT_ENV,
    RunNodeError,
    Tolerance,
    assert_buffers_close,
    check_golden,
    run_node,
)

SCALAR = BufferSpec("float32", 1, "scalar")


def _ramp(h=4, w=5, c=1):
    return np.arange(h * w * c, dtype=np.float32).reshape(h, w, c)


def _rotate_z(v, degrees):
    t = math.radians(degrees)
    rot = np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])
    return (v.astype(np.float64) @ rot.T).astype(np.float32)


# -- assert_buffers_close --------------------------------------------------------------------------


def test_identical_buffers_pass_with_no_tolerance(tmp_path):
    assert_buffers_close(_ramp(), _ramp(), SCALAR, out_dir=tmp_path)
    assert not list(tmp_path.iterdir())  # images only on failure


def test_normals_compare_by_angle_in_degrees(tmp_path):
    n = np.zeros((2, 3, 3), np.float32)
    n[..., 0] = 1.0
    turned = _rotate_z(n, 0.5)
    assert_buffers_close(turned, n, NORMAL_VIEW, atol=0.51)
    with pytest.raises(AssertionError, match=r"6 of 6 pixels differ beyond 0.4 degrees.*largest difference 0.5\d* degrees"):
        assert_buffers_close(turned, n, NORMAL_VIEW, atol=0.4, out_dir=tmp_path)


def test_normals_ignore_length_but_not_emptiness(tmp_path):
    n = np.zeros((1, 2, 3), np.float32)
    n[0, 0] = (0, 0, 1)
    assert_buffers_close(n * 2, n, NORMAL_VIEW)  # same direction: angle 0; zero meets zero at [0, 1]
    hole = n.copy()
    hole[0, 0] = 0
    with pytest.raises(AssertionError, match="largest difference inf degrees at pixel \\(x=0, y=0\\)"):
        assert_buffers_close(hole, n, NORMAL_VIEW, atol=179, out_dir=tmp_path)


def test_tangent_handedness_must_match(tmp_path):
    t = np.zeros((1, 1, 4), np.float32)
    t[..., 0], t[..., 3] = 1, 1
    flipped = t.copy()
    flipped[..., 3] = -1
    with pytest.raises(AssertionError, match="by angle"):
        assert_buffers_close(flipped, t, TANGENT_VIEW, atol=10, out_dir=tmp_path)


def test_normals_refuse_rtol():
    n = np.ones((1, 1, 3), np.float32)
    with pytest.raises(ValueError, match="rtol has no meaning for normals"):
        assert_buffers_close(n, n, NORMAL_VIEW, rtol=0.1)


def test_depth_is_relative_and_background_exact(tmp_path):
    e = np.array([[[1.0], [100.0], [np.inf]]], np.float32)
    a = np.array([[[1.0005], [100.05], [np.inf]]], np.float32)
    assert_buffers_close(a, e, DEPTH, rtol=1e-3)
    far = a.copy()
    far[0, 2] = 1e30  # a finite depth where the expected pixel is empty
    with pytest.raises(AssertionError, match=r"1 of 3 pixels differ.*largest difference inf \(relative\) at pixel \(x=2"):
        assert_buffers_close(far, e, DEPTH, rtol=1.0, out_dir=tmp_path)
    with pytest.raises(AssertionError, match=r"relative error.*largest difference 0.05\d* \(relative\)"):
        assert_buffers_close(np.float32(1.05) * e, e, DEPTH, rtol=1e-3, out_dir=tmp_path)


def test_position_compares_by_distance(tmp_path):
    e = np.zeros((1, 1, 3), np.float32)
    a = np.array([[[0.3, 0.4, 0.0]]], np.float32)  # 0.5 away, 0.4 per channel at most
    assert_buffers_close(a, e, POSITION_VIEW, atol=0.5001)
    with pytest.raises(AssertionError, match="by distance"):
        assert_buffers_close(a, e, POSITION_VIEW, atol=0.45, out_dir=tmp_path)


def test_ids_and_masks_are_exact_unless_told_otherwise(tmp_path):
    ids = np.arange(6, dtype=np.int32).reshape(2, 3, 1)
    with pytest.raises(AssertionError, match="1 of 6 pixels differ"):
        assert_buffers_close(ids + (ids == 4), ids, OBJECT_ID, out_dir=tmp_path)
    m = np.full((2, 2, 1), 0.5, np.float32)
    with pytest.raises(AssertionError):
        assert_buffers_close(m + np.float32(1e-6), m, MASK, out_dir=tmp_path)
    assert_buffers_close(m + np.float32(1e-6), m, MASK, atol=1e-5)


def test_colour_is_absolute_per_channel(tmp_path):
    e = np.full((1, 2, 3), 0.5, np.float32)
    a = e.copy()
    a[0, 1, 2] += 0.02
    assert_buffers_close(a, e, COLOR, atol=0.021)
    with pytest.raises(AssertionError, match=r"largest difference 0.02\d* at pixel \(x=1, y=0\): got \[0.5, 0.5, 0.52"):
        assert_buffers_close(a, e, COLOR, atol=0.01, out_dir=tmp_path)


def test_nan_never_matches_and_equal_infinities_do(tmp_path):
    e = np.array([[[np.nan], [np.inf], [-np.inf]]], np.float32)
    with pytest.raises(AssertionError, match="1 of 3 pixels differ"):
        assert_buffers_close(e, e, SCALAR, atol=1e30, out_dir=tmp_path)


def test_pixels_outside_the_mask_are_ignored(tmp_path):
    e = np.zeros((2, 2, 1), np.float32)
    a = e.copy()
    a[1, 1] = 9
    mask = np.ones((2, 2), bool)
    mask[1, 1] = False
    assert_buffers_close(a, e, AO, mask=mask)
    assert_buffers_close(a, e, AO, mask=mask[..., None].astype(np.float32))  # a coverage buffer works too
    with pytest.raises(AssertionError, match="the mask selects no pixel"):
        assert_buffers_close(a, e, AO, mask=np.zeros((2, 2)))


def test_max_fraction_allows_a_few_differing_pixels(tmp_path):
    e = np.zeros((10, 10, 1), np.float32)
    a = e.copy()
    a[3, 7] = 1
    assert_buffers_close(a, e, AO, max_fraction=0.01)
    with pytest.raises(AssertionError, match=r"1 of 100 pixels differ .*\(1.000%; at most 0.500% may\)"):
        assert_buffers_close(a, e, AO, max_fraction=0.005, out_dir=tmp_path)


def test_failure_writes_got_expected_and_difference_images(tmp_path):
    e = np.zeros((4, 6, 3), np.float32)
    a = e.copy()
    a[2, 5] = (1.0, 0.0, 0.0)
    mask = np.ones((4, 6), bool)
    mask[0, 0] = False
    with pytest.raises(AssertionError) as info:
        assert_buffers_close(a, e, COLOR, atol=0.1, mask=mask, name="lit/color", out_dir=tmp_path)
    message = str(info.value)
    assert "1 of 23 pixels differ" in message and "at pixel (x=5, y=2)" in message
    files = {p.name for p in tmp_path.iterdir()}
    assert files == {"lit_color.got.png", "lit_color.expected.png", "lit_color.diff.png"}
    for name in files:
        assert str(tmp_path / name) in message
    diff = read_png(tmp_path / "lit_color.diff.png")
    assert diff[2, 5].tolist() == [255, 0, 0]  # beyond tolerance: red
    assert diff[0, 0].tolist() == [0, 0, 96]  # ignored by the mask: dark blue
    assert diff[1, 1].tolist() == [0, 0, 0]  # equal: black
    got = read_png(tmp_path / "lit_color.got.png")
    assert got[2, 5].tolist() == [255, 0, 0] and got[0, 0].tolist() == [0, 0, 0]


def test_failure_images_go_to_the_environment_directory(tmp_path, monkeypatch):
    monkeypatch.setenv(OUTPUT_ENV, str(tmp_path / "out"))
    with pytest.raises(AssertionError, match=re.escape(str(tmp_path / "out" / "ao.diff.png"))):
        assert_buffers_close(np.ones((1, 1, 1), np.float32), np.zeros((1, 1, 1), np.float32), AO, name="ao")


def test_failure_images_default_to_the_tests_temporary_directory(tmp_path):
    # The pytest plugin points failures of this test into pytest's base temporary directory.
    with pytest.raises(AssertionError) as info:
        assert_buffers_close(np.ones((1, 1, 1), np.float32), np.zeros((1, 1, 1), np.float32), AO, name="ao")
    written = Path(re.search(r"images: (\S+)\.got\.png", str(info.value)).group(1)).parent
    assert written.parent == tmp_path.parent and written.name.startswith("rendergraph-test_failure_images")


def test_shapes_must_agree():
    with pytest.raises(AssertionError, match=r"shape \(2, 3, 1\) does not match the expected \(3, 2, 1\)"):
        assert_buffers_close(np.zeros((2, 3)), np.zeros((3, 2)), SCALAR)


def test_bad_tolerances_are_refused():
    z = np.zeros((1, 1, 1))
    for kw in ({"atol": -1}, {"rtol": float("nan")}, {"max_fraction": 2}):
        with pytest.raises(ValueError):
            assert_buffers_close(z, z, SCALAR, **kw)


def test_comparison_raises_no_floating_point_error(errstate, tmp_path):
    e = np.array([[[np.inf, 0.0, np.nan]]], np.float32)
    a = np.array([[[-np.inf, np.inf, 1.0]]], np.float32)
    for spec in (SCALAR, BufferSpec("float32", 3, "normal", "view"), BufferSpec("float32", 3, "position", "view")):
        with pytest.raises(AssertionError, match="1 of 1 pixels differ"):
            assert_buffers_close(a, e, spec, out_dir=tmp_path)


# -- run_node ---------------------------------------------------------------------------------------


def test_run_node_runs_one_node_on_arrays():
    a = _ramp()
    out = run_node("toy_add", inputs={"a": a, "b": np.ones_like(a)}, params={"k": 2.0})
    assert list(out) == ["out"]
    np.testing.assert_array_equal(out["out"], a + 2)
    assert out.specs["out"] == SCALAR and out.report.status == "ran" and out.report.node == "toy_add"
    a[0, 0, 0] = 7  # the caller's arrays stay theirs: the executor froze views, not them


def test_run_node_leaves_no_pass_registered():
    before = set(available_names())
    run_node("toy_add", inputs={"a": _ramp()})
    assert set(available_names()) == before


def test_run_node_validates_parameters():
    with pytest.raises(ParameterError, match=r"node 'toy_add' \(toy_add\): parameter 'k' .* must be <= 100"):
        run_node("toy_add", inputs={"a": _ramp()}, params={"k": 1000.0})


def test_run_node_checks_inputs_against_the_declared_spec():
    with pytest.raises(RunNodeError, match=r"input 'a' is not a valid float32x1 scalar/none: expected dtype float32, "
                                           r"got float64.*no silent casts"):
        run_node("toy_add", inputs={"a": _ramp().astype(np.float64)})
    with pytest.raises(RunNodeError, match="input 'a' is not a valid.*1 NaN or Inf"):
        run_node("toy_add", inputs={"a": np.array([[[np.nan]]], np.float32)})


def test_run_node_names_unknown_and_missing_inputs():
    with pytest.raises(RunNodeError, match="has no input 'aa'; did you mean 'a'"):
        run_node("toy_add", inputs={"aa": _ramp()})
    with pytest.raises(RunNodeError, match="required input\\(s\\) 'a' of pass 'toy_add' got no value"):
        run_node("toy_add", inputs={"b": _ramp()})


def test_run_node_gives_open_inputs_an_explicit_spec():
    coverage = BufferSpec("float32", 1, "mask")
    out = run_node("toy_add", inputs={"a": (np.ones((2, 2, 1), np.float32), coverage)})
    assert out.result.plan.node("given").output_specs["a"] == coverage
    with pytest.raises(Exception, match="expects float32x1 any/any, got float32x3"):
        run_node("toy_add", inputs={"a": (np.ones((2, 2, 3), np.float32), COLOR)})


@dataclass(frozen=True)
class _HalfParams:
    scale: float = param(1.0, range=(0.0, None))


class Divide(Pass):
    """x / scale: NaN for 0 / 0 -- the kind of bug the executor's output check catches."""

    x = Input(BufferSpec("float32", 1, "any", "any"))
    out = Output(SCALAR)
    Params = _HalfParams

    def run(self, x):
        with np.errstate(all="ignore"):
            return {"out": (x / np.float32(self.params.scale)).astype(np.float32)}


def test_run_node_takes_an_unregistered_class_and_applies_the_output_check():
    out = run_node(Divide, inputs={"x": np.ones((1, 2, 1), np.float32)}, params={"scale": 2.0})
    assert out["out"].tolist() == [[[0.5], [0.5]]]
    with pytest.raises(PassExecutionError, match="output 'out' is not a valid float32x1 scalar/none: 1 NaN or Inf"):
        run_node(Divide, inputs={"x": np.zeros((1, 1, 1), np.float32)}, params={"scale": 0.0})
    assert Divide.name == "" and "testing_divide" not in available_names()


def test_run_node_on_a_dump(tmp_path):
    g = Graph("d")
    g.add("src", "toy_source", width=3, height=2, value=1.0)
    g.request("src.out")
    Executor().run(g, dump_dir=tmp_path)
    out = run_node("toy_add", dump=tmp_path / "src.exr", inputs={"a": "out"}, params={"k": 0.0})
    np.testing.assert_array_equal(out["out"], np.arange(6, dtype=np.float32).reshape(2, 3, 1) + 1)
    with pytest.raises(RunNodeError, match="names dump port 'ou', which the dump\\(s\\) do not have; the dump ports are: out"):
        run_node("toy_add", dump=tmp_path / "src.exr", inputs={"a": "ou"})


def test_run_node_from_a_dumped_gbuffer_matches_the_full_graph(tmp_path):
    """The scene is loaded at the size of the dumped buffers, so the camera agrees."""
    g = Graph.load(Path(__file__).parent.parent / "graphs" / "ssao.json")
    sets = ["scene.width=24", "scene.height=20", "ao.samples=4"]
    full = Executor().run(g, overrides=sets, outputs=["ao.ao"], dump_dir=tmp_path, dump_nodes=["gb"])
    out = run_node("ssao", dump=tmp_path / "gb.exr", scene="builtin:teapot", params={"samples": 4}, node_id="ao")
    assert out.report.node == "ao"
    np.testing.assert_array_equal(out["ao"], full["ao.ao"])


def test_run_node_with_a_loaded_scene_and_chosen_outputs():
    scene = run_node("scene", params={"path": "builtin:teapot", "width": 8, "height": 6})["scene"]
    out = run_node("gbuffer", scene=scene, outputs=["depth", "mask"])
    assert set(out) == {"depth", "mask"} and out["depth"].shape == (6, 8, 1)
    assert out.specs["depth"] == DEPTH


def test_run_node_scene_parameters_as_a_mapping():
    out = run_node("gbuffer", scene={"path": "builtin:teapot", "width": 5, "height": 4}, outputs=["mask"])
    assert out["mask"].shape == (4, 5, 1)


# -- check_golden -----------------------------------------------------------------------------------


def test_golden_round_trip_and_change(tmp_path):
    ao = np.random.default_rng(0).random((8, 8, 1)).astype(np.float32)
    paths = check_golden(tmp_path / "ref", ao, AO, update=True)
    assert [p.name for p in paths] == ["ref.exr"]
    check_golden(tmp_path / "ref", ao, AO)  # half storage: its rounding is allowed for, nothing more
    with pytest.raises(AssertionError, match=r"golden comparison failed:\n- .*ref.exr: ref \(float32x1 ao/none"):
        check_golden(tmp_path / "ref", ao + np.float32(1e-3), AO, out_dir=tmp_path / "fail")
    assert (tmp_path / "fail" / "ref.diff.png").exists()


def test_golden_half_allowance_is_only_the_rounding(tmp_path):
    ao = np.full((1, 1, 1), 0.7, np.float32)
    check_golden(tmp_path / "ref", ao, AO, update=True)
    half = float(np.float16(0.7))
    # the reference is 0.7 in half; anything within 2**-11 relative of it passes, beyond fails
    check_golden(tmp_path / "ref", np.full((1, 1, 1), half * (1 + 2 ** -12), np.float32), AO)
    with pytest.raises(AssertionError):
        check_golden(tmp_path / "ref", np.full((1, 1, 1), half * (1 + 2 ** -10), np.float32), AO, out_dir=tmp_path)


def test_golden_float_precision_is_exact(tmp_path):
    depth = np.array([[[1.0], [70000.0], [np.inf]]], np.float32)
    check_golden(tmp_path / "d", depth, DEPTH, update=True, precision="float")
    check_golden(tmp_path / "d", depth, DEPTH)
    with pytest.raises(AssertionError):
        check_golden(tmp_path / "d", np.nextafter(depth, np.float32(0)), DEPTH, out_dir=tmp_path)


def test_golden_values_beyond_half_range_are_stored_as_float(tmp_path):
    depth = np.array([[[70000.5], [np.inf]]], np.float32)
    check_golden(tmp_path / "d", depth, DEPTH, update=True)  # half would make 70000.5 infinite
    check_golden(tmp_path / "d", depth, DEPTH, tolerance=Tolerance())


def test_golden_8bit_is_png_and_ids_are_exact(tmp_path):
    image = (np.arange(4 * 5 * 3) % 256).astype(np.uint8).reshape(4, 5, 3)
    ids = np.array([[[-1], [3]]], np.int32)
    values = {"tm.image": image, "gb.object_id": ids}
    specs = {"tm.image": SRGB8, "gb.object_id": OBJECT_ID}
    paths = check_golden(tmp_path / "g", values, specs, update=True)
    assert sorted(p.name for p in paths) == ["g.gb.object_id.exr", "g.tm.image.png"]
    assert read_png(tmp_path / "g.tm.image.png").tolist() == image.tolist()
    check_golden(tmp_path / "g", values, specs)
    with pytest.raises(AssertionError, match="g.gb.object_id"):
        check_golden(tmp_path / "g", {**values, "gb.object_id": ids + 1}, specs, out_dir=tmp_path)


def test_golden_rules_all_hold(tmp_path):
    e = np.zeros((10, 10, 3), np.uint8)
    check_golden(tmp_path / "img", e, SRGB8, update=True)
    rules = [Tolerance(max_fraction=0.02), Tolerance(atol=1)]
    one_level = e.copy()
    one_level[0, :2] = 1
    check_golden(tmp_path / "img", one_level, SRGB8, tolerance=rules)
    with pytest.raises(AssertionError, match="3 of 100 pixels differ beyond atol=0"):
        one_level[0, 2] = 1
        check_golden(tmp_path / "img", one_level, SRGB8, tolerance=rules, out_dir=tmp_path)
    two_levels = e.copy()
    two_levels[5, 5] = 2
    with pytest.raises(AssertionError, match="beyond atol=1"):
        check_golden(tmp_path / "img", two_levels, SRGB8, tolerance=rules, out_dir=tmp_path)


def test_golden_reports_missing_and_mismatched_references(tmp_path):
    ao = np.ones((2, 2, 1), np.float32)
    with pytest.raises(AssertionError, match="no golden reference; create it with pytest --rendergraph-update-golden"):
        check_golden(tmp_path / "none", ao, AO)
    check_golden(tmp_path / "ref", ao, AO, update=True)
    with pytest.raises(AssertionError, match="holds float32x1 ao/none, the output is float32x1 visibility/none"):
        check_golden(tmp_path / "ref", ao, BufferSpec("float32", 1, "visibility"))
    with pytest.raises(AssertionError, match=r"the reference is \(2, 2, 1\), the output \(3, 2, 1\)"):
        check_golden(tmp_path / "ref", np.ones((3, 2, 1), np.float32), AO)


def test_golden_of_a_run_result_with_a_mask_by_name(tmp_path):
    g = Graph.load(Path(__file__).parent.parent / "graphs" / "shadow.json")
    r = Executor().run(g, overrides=["scene.width=16", "scene.height=12"])
    check_golden(tmp_path / "shadow", r, update=True)
    vis = r["sun.visibility"].copy()
    outside = r["gb.mask"][..., 0] == 0
    vis[outside] = 1 - vis[outside]  # change only the background
    changed = {"sun.visibility": vis, "gb.mask": r["gb.mask"]}
    specs = {k: r.plan.node(k.split(".")[0]).output_specs[k.split(".")[1]] for k in changed}
    check_golden(tmp_path / "shadow", changed, specs, mask="gb.mask")
    with pytest.raises(AssertionError):
        check_golden(tmp_path / "shadow", changed, specs, out_dir=tmp_path / "f")


def test_golden_refuses_invalid_buffers(tmp_path):
    with pytest.raises(TypeError, match="not a valid float32x1 ao/none: 1 NaN"):
        check_golden(tmp_path / "x", np.full((1, 1, 1), np.nan, np.float32), AO, update=True)


def test_registry_is_untouched_by_importing_testing():
    with pytest.raises(Exception):
        get_pass("testing_given")


@register_pass("toy_testing_brighten")
class _Brighten(Pass):
    """Registered class, passed as a class."""

    x = Input(AO)
    out = Output(AO)

    def run(self, x):
        return {"out": np.minimum(x * np.float32(2), np.float32(1))}


def test_run_node_takes_a_registered_class():
    out = run_node(_Brighten, inputs={"x": np.full((1, 1, 1), 0.25, np.float32)})
    assert out["out"].item() == 0.5 and get_pass("toy_testing_brighten") is _Brighten
