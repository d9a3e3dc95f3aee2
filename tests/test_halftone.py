"""Halftone dots against closed forms (area, tone, edges), and the kernel against the reference."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from test_toon import HEAD_ON, sphere_scene

from rendergraph import Executor, Graph
from rendergraph.errors import ParameterError
from rendergraph.passes.halftone import HalftonePass
from rendergraph.render.gbuffer import render_gbuffer
from rendergraph.render.halftone import (
    cell_area_fraction,
    dot_coverage_reference,
    dot_radius,
    dot_radius_table,
    halftone,
    halftone_reference,
    lighting_value_reference,
    screen_distance,
)
from rendergraph.render.lighting import LUMINANCE, pack_lights
from rendergraph.render.phong import shade_phong_reference
from rendergraph.scene import Light, builtin_scene

GRAPHS = Path(__file__).parent.parent / "graphs"

#: One ink band of value 1 on black paper: the output's red channel is the ink coverage.
COVERAGE_ONLY = {"thresholds": (), "shades": (1.0,), "background": (0.0, 0.0, 0.0)}


def wall(height: int, width: int, tone: float) -> tuple[dict[str, np.ndarray], tuple[Light, ...]]:
    """A flat white G-buffer facing a head-on sun whose intensity is the tone (lighting value)."""
    normal = np.zeros((height, width, 3), np.float32)
    normal[..., 2] = 1.0
    g = {"position": np.zeros_like(normal) + np.float32([0, 0, -5]), "normal": normal,
         "albedo": np.ones_like(normal)}
    return g, (Light("directional", direction=[0.0, 0.0, -1.0], intensity=tone),)


def coverage(tone: float, *, size: int = 128, fn=halftone, **kw) -> np.ndarray:
    g, lights = wall(size, size, tone)
    out = fn(g["position"], g["normal"], g["albedo"], lights, np.eye(4), **{**COVERAGE_ONLY, **kw})
    return out[..., 0].astype(np.float64)


# -- the dot: area and radius ------------------------------------------------------------------

def test_cell_area_fraction_matches_a_fine_grid_count(errstate):
    # Rule: F(r) is the area of the disc clipped by the cell's sides; check it against a
    # 1000 x 1000 point count in one cell, across the clipped range too (a lattice count
    # is off by ~ perimeter x spacing^1.5: tolerance 2e-4).
    n = 1000
    t = (np.arange(n) + 0.5) / n - 0.5
    rho = np.hypot(t[:, None], t[None, :])
    for r in (0.1, 0.3, 0.5, 0.55, 0.6, 0.68, 0.7):
        assert cell_area_fraction(np.array([r]), 1.0)[0] == pytest.approx((rho <= r).mean(), abs=2e-4)
    assert cell_area_fraction(np.array([0.0, math.sqrt(0.5), 3.0]), 1.0).tolist() == [0.0, 1.0, 1.0]


@pytest.mark.parametrize("cell", [1.0, 5.0, 8.0, 12.5])
def test_radius_without_antialias_is_area_correct(cell, errstate):
    # Rule: r = cell sqrt(d / pi) while the dot is inside the cell (d <= pi/4); beyond, the
    # clipped-disc area F(r) equals d; d = 1 is the whole cell (r = cell / sqrt 2).
    # Tolerance: the table's linear interpolation moves the area by <= 1 / (4 * 4096) of a cell.
    table = dot_radius_table(cell, 0.0, False)
    knots = np.linspace(0.0, 1.0, table.size)
    inner = knots <= math.pi / 4
    np.testing.assert_allclose(table[inner], cell * np.sqrt(knots[inner] / np.pi), rtol=1e-12)  # exact at knots
    d = np.linspace(0.0, 1.0, 100_001)
    r = dot_radius(d, table)
    np.testing.assert_allclose(cell_area_fraction(r, cell), d, atol=1.0 / (4 * 4096))
    assert table[-1] == pytest.approx(cell / math.sqrt(2.0)) and table[0] == 0.0
    assert (np.diff(table) >= 0).all()


def test_darker_means_larger_dots(errstate):
    # Rule: the radius grows with darkness, with and without antialias, at any angle.
    for aa in (False, True):
        for angle in (0.0, 30.0):
            table = dot_radius_table(8.0, angle, aa)
            assert (np.diff(table) >= 0).all() and table[-1] > table[len(table) // 2] > table[1]


@pytest.mark.parametrize("cell", [4.0, 8.0, 5.5])
@pytest.mark.parametrize("angle", [0.0, 15.0, 45.0, -20.0])
def test_mean_coverage_equals_the_tone_with_antialias(cell, angle, errstate):
    # Rule: over a flat region the ink covers, on average, the darkness 1 - tone.
    # Tolerance 2% (absolute); measured <= 0.5% on 128 x 128 px.
    for tone in (0.05, 0.3, 0.5, 0.7, 0.9, 0.97):
        assert coverage(tone, cell=cell, angle=angle).mean() == pytest.approx(1.0 - tone, abs=0.02)


def test_mean_coverage_without_antialias_is_area_correct_on_a_rotated_screen(errstate):
    # Rule: hard dots of area F^-1(d) cover d of a region where the screen is rotated (pixel
    # centres sample the cell uniformly); tolerance 2%. Axis-aligned hard dots alias (each
    # cell is sampled at the same cell^2 points), documented in docs/stylized.md.
    for tone in (0.1, 0.5, 0.8):
        assert coverage(tone, cell=8.0, angle=15.0, antialias=False).mean() == pytest.approx(1 - tone, abs=0.02)


def test_dot_centres_sit_at_cell_centres(errstate):
    # Rule: at angle 0 the lattice has a point at the image corner, so dot centres are at
    # ((k + 1/2) cell, (m + 1/2) cell); for an odd cell they are pixel centres.
    rho = screen_distance(15, 15, 5.0, 0.0)
    assert rho[2, 2] == 0.0 and rho[7, 12] == 0.0
    assert rho.max() == pytest.approx(math.hypot(2.0, 2.0))
    # 90-degree rotations leave the square lattice in place.
    np.testing.assert_allclose(screen_distance(15, 15, 5.0, 90.0), rho, atol=1e-12)


# -- limits ------------------------------------------------------------------------------------

def test_cell_size_one(errstate):
    # Rule: a 1-pixel cell cannot hold a visible dot; with antialias every pixel of an
    # axis-aligned screen is covered exactly the darkness (a flat tone), and a rotated one
    # keeps the mean. Without antialias the pixel centre is the dot centre: inked for d > 0.
    for tone in (0.2, 0.5, 0.9):
        np.testing.assert_allclose(coverage(tone, size=32, cell=1.0, angle=0.0), 1.0 - tone, atol=1e-3)
        assert coverage(tone, cell=1.0, angle=45.0).mean() == pytest.approx(1.0 - tone, abs=0.02)
        assert (coverage(tone, size=16, cell=1.0, angle=0.0, antialias=False) == 1.0).all()
    assert (coverage(1.0, size=16, cell=1.0, angle=0.0, antialias=False) == 0.0).all()


@pytest.mark.parametrize("antialias", [True, False])
def test_zero_light_fills_every_dot_and_full_light_none(antialias, errstate):
    # Rule: darkness 1 inks the whole cell (dots merge), darkness 0 leaves bare paper.
    for angle in (0.0, 30.0):
        assert (coverage(0.0, size=40, cell=6.0, angle=angle, antialias=antialias) == 1.0).all()
        assert (coverage(1.0, size=40, cell=6.0, angle=angle, antialias=antialias) == 0.0).all()
        assert (coverage(7.0, size=40, cell=6.0, angle=angle, antialias=antialias) == 0.0).all()  # over-white
    s = sphere_scene(32, lights=())
    g = render_gbuffer(s)
    out = halftone(g["position"], g["normal"], g["albedo"], s.lights, s.camera.view_matrix(), mask=g["mask"],
                   antialias=antialias)
    covered = g["mask"][..., 0] > 0
    np.testing.assert_allclose(out[covered], 0.15)  # the darkest ink band times a white albedo
    assert (out[~covered] == 1.0).all()


def test_all_background_image(errstate):
    s = sphere_scene(16).with_camera(target=np.array([0.0, 0.0, 2e3]))
    g = render_gbuffer(s)
    for fn in (halftone, halftone_reference):
        out = fn(g["position"], g["normal"], g["albedo"], s.lights, s.camera.view_matrix(), mask=g["mask"],
                 background=(0.9, 0.8, 0.7))
        assert (g["mask"] == 0).all()
        np.testing.assert_array_equal(out, np.broadcast_to(np.float32([0.9, 0.8, 0.7]), out.shape))


@pytest.mark.parametrize("scale", [1e-3, 1.0, 1e4])
def test_one_by_one_and_scaled_scenes_are_finite(scale, errstate):
    for size in (1, 24):
        s = sphere_scene(size, scale=scale, lights=(Light("ambient", intensity=0.1), *HEAD_ON,
                                                    Light("point", position=[0, 0, 2.0 * scale])))
        g = render_gbuffer(s)
        args = (g["position"], g["normal"], g["albedo"], s.lights, s.camera.view_matrix())
        out = halftone(*args, mask=g["mask"], cell=4.0)
        assert np.isfinite(out).all() and (out >= 0).all()
        np.testing.assert_allclose(out, halftone_reference(*args, mask=g["mask"], cell=4.0), rtol=1e-6, atol=1e-7)


def test_scene_scale_does_not_change_the_image(errstate):
    def render(scale):
        s = sphere_scene(48, scale=scale)
        g = render_gbuffer(s)
        return halftone(g["position"], g["normal"], g["albedo"], s.lights, s.camera.view_matrix(), mask=g["mask"])
    base = render(1.0)
    for scale in (1e-3, 1e4):
        assert np.abs(render(scale) - base).max() < 0.02


# -- lighting value and ink colour -------------------------------------------------------------

def test_lighting_value_is_the_phong_ambient_plus_diffuse_luminance(errstate):
    # Rule: I equals the luminance of Phong's colour for a white, non-specular surface, with
    # the same light packing, attenuation, AO (on the ambient term) and per-light visibility.
    s = builtin_scene("teapot").with_resolution(32, 24)
    lights = (*s.lights, Light("point", color=[1.0, 0.5, 0.2], intensity=8.0, position=[1.0, 2.5, 2.0],
                               falloff=(1.0, 0.5, 0.5), casts_shadows=True))
    g = render_gbuffer(s)
    rng = np.random.default_rng(7)
    ao = rng.uniform(0, 1, (24, 32, 1)).astype(np.float32)
    vis = rng.uniform(0, 1, (24, 32, 2)).astype(np.float32)
    white, zero = np.ones_like(g["albedo"]), np.zeros_like(g["albedo"])
    phong = shade_phong_reference(g["position"], g["normal"], white, zero, g["shininess"], lights,
                                  s.camera.view_matrix(), ao=ao, visibility=vis)
    value = lighting_value_reference(g["position"], g["normal"], pack_lights(lights, s.camera.view_matrix()),
                                     ao=ao, visibility=vis)
    np.testing.assert_allclose(value, phong.astype(np.float64) @ np.array(LUMINANCE), rtol=1e-5, atol=1e-6)


def test_ink_colour_quantizes_the_final_lighting_value(errstate):
    # Rule (seed report 6.3): the band comes from the summed lighting, not from each N.L.
    # Two suns giving 0.35 each sum to 0.7 -> top band (edges 0.2, 0.6), while quantizing
    # each N.L alone would give the middle band twice.
    g, _ = wall(8, 8, 1.0)
    lights = (Light("directional", direction=[0, 0, -1], intensity=0.35),
              Light("directional", direction=[0, 0, -1], intensity=0.35))
    for fn in (halftone, halftone_reference):
        out = fn(g["position"], g["normal"], g["albedo"], lights, np.eye(4), background=(0, 0, 0), cell=4.0,
                 antialias=False)
        inked = out[..., 0] > 0
        assert inked.any()
        np.testing.assert_allclose(out[inked] / out[inked].max(), 1.0)  # a single ink value ...
        assert out.max() == pytest.approx(1.0)  # ... the top shade (1.0) at full coverage


# -- kernel vs reference -----------------------------------------------------------------------

@pytest.mark.parametrize("antialias", [True, False])
def test_kernel_matches_reference_on_teapot(antialias, errstate):
    s = builtin_scene("teapot").with_resolution(48, 40)
    s = s.with_lights((*s.lights, Light("point", intensity=10.0, position=[2.0, 3.0, 2.0], casts_shadows=True)))
    g = render_gbuffer(s)
    rng = np.random.default_rng(5)
    vis = rng.uniform(0.0, 1.0, (40, 48, 1)).astype(np.float32)
    ao = rng.uniform(0.0, 1.0, (40, 48, 1)).astype(np.float32)
    args = (g["position"], g["normal"], g["albedo"], s.lights, s.camera.view_matrix())
    for kw in ({}, {"ao": ao, "visibility": vis, "cell": 5.5, "angle": 15.0, "white": 0.8}):
        fast = halftone(*args, mask=g["mask"], antialias=antialias, **kw)
        ref = halftone_reference(*args, mask=g["mask"], antialias=antialias, **kw)
        np.testing.assert_allclose(fast, ref, rtol=1e-6, atol=1e-7)
        assert np.isfinite(fast).all() and fast.min() < 0.5 < fast.max()


def test_kernel_coverage_matches_the_coverage_reference(errstate):
    # A tone ramp over the image (white ambient light times AO: I = ao) checks the kernel's
    # screen and radius lookup against dot_coverage_reference at every darkness.
    tone = np.linspace(0.0, 1.0, 64 * 64, dtype=np.float32).reshape(64, 64, 1)
    g, _ = wall(64, 64, 1.0)
    for aa in (True, False):
        out = halftone(g["position"], g["normal"], g["albedo"], (Light("ambient"),), np.eye(4), ao=tone, cell=6.0,
                       angle=30.0, antialias=aa, **COVERAGE_ONLY)
        expected = dot_coverage_reference(1.0 - tone[..., 0].astype(np.float64), 6.0, 30.0, aa)
        np.testing.assert_allclose(out[..., 0], expected, atol=1e-6)


# -- parameters and graph ----------------------------------------------------------------------

def test_parameters_are_validated():
    with pytest.raises(ParameterError, match="one more shade"):
        HalftonePass.Params(thresholds=(0.5,), shades=(1.0,))
    g, lights = wall(2, 2, 0.5)
    with pytest.raises(ValueError, match="cell"):
        halftone(g["position"], g["normal"], g["albedo"], lights, np.eye(4), cell=0.0)


def test_halftone_graph_renders_dots():
    r = Executor().run(Graph.load(GRAPHS / "halftone.json"), overrides=["scene.width=64", "scene.height=48"])
    img = r["tm.image"]
    assert img.shape == (48, 64, 3) and img.dtype == np.uint8
    assert img.max() == 255 and img.min() < 100  # paper and ink
