"""Toon shading against closed forms, and the numba kernel against the numpy reference."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rendergraph import Executor, Graph, compile_graph
from rendergraph.errors import ParameterError
from rendergraph.passes.toon import ToonPass
from rendergraph.render.gbuffer import render_gbuffer
from rendergraph.render.toon import (
    band_index,
    check_bands,
    shade_toon,
    shade_toon_reference,
)
from rendergraph.scene import Camera, Light, Material, MeshObject, Scene, builtin_scene
from rendergraph.scene.primitives import sphere

GRAPHS = Path(__file__).parent.parent / "graphs"
HEAD_ON = (Light("directional", direction=[0.0, 0.0, -1.0]),)


def sphere_scene(size: int = 96, *, scale: float = 1.0, lights=HEAD_ON, segments: int = 128, rings: int = 64,
                 distance: float = 1000.0) -> Scene:
    """A white sphere of radius ``scale`` filling ~90% of a square image, seen from ``distance * scale``.

    The camera sits on +z looking at the origin with a fov just wide enough for the sphere,
    so the projection is nearly orthographic and the view-space normal's z is ~ N.L for a
    light travelling along -z.
    """
    m = sphere(scale, segments, rings)
    obj = MeshObject("ball", m.positions, m.faces, m.normals, m.uv)
    d = distance * scale
    cam = Camera(position=np.array([0.0, 0.0, d]), target=np.zeros(3),
                 fov_y_deg=2.0 * math.degrees(math.atan(1.1 * scale / d)), near=d - 2.0 * scale,
                 far=d + 2.0 * scale, width=size, height=size)
    return Scene(cam, tuple(lights), (obj,), (Material("white", diffuse=1.0, specular=0.0),), name="ball")


def toon(scene: Scene, reference: bool = False, **kw):
    g = render_gbuffer(scene)
    fn = shade_toon_reference if reference else shade_toon
    kw.setdefault("mask", g["mask"])
    return fn(g["position"], g["normal"], g["albedo"], scene.lights, scene.camera.view_matrix(), **kw), g


def flat(n_z: np.ndarray) -> dict[str, np.ndarray]:
    """A (1, N) G-buffer of white pixels whose normals have z component ``n_z`` (float32-exact)."""
    z = np.asarray(n_z, dtype=np.float32).reshape(1, -1)
    normal = np.stack([np.sqrt(1.0 - z.astype(np.float64) ** 2).astype(np.float32), np.zeros_like(z), z], -1)
    return {"position": np.zeros_like(normal) + np.float32([0, 0, -5]), "normal": normal,
            "albedo": np.ones_like(normal)}


def bands_of(color: np.ndarray, shades) -> np.ndarray:
    """Band index of each pixel of a white, ambient-free, unit-light toon image."""
    return np.abs(color[..., :1] - np.asarray(shades, np.float32)).argmin(-1)


# -- closed forms ------------------------------------------------------------------------------

@pytest.mark.parametrize("thresholds", [(0.2, 0.6), (0.3, 0.5, 0.7, 0.9), (0.5,)])
def test_sphere_band_areas_follow_one_minus_t_squared(thresholds, errstate):
    # Rule: on a sphere lit along the view axis N.L = n_z = sqrt(1 - rho^2), so the fraction
    # of the disc with N.L >= t is 1 - t^2 and band [t_i, t_{i+1}) covers t_{i+1}^2 - t_i^2.
    # Tolerance 0.5 / R: a quarter-pixel ring along a boundary circle, relative to the disc
    # area (perimeter / area); measured <= 0.16 / R at R = 29 and 44 px.
    shades = tuple(np.linspace(0.1, 1.0, len(thresholds) + 1))
    s = sphere_scene(96)
    color, g = toon(s, thresholds=thresholds, shades=shades)
    covered = g["mask"][..., 0] > 0
    radius_px = math.sqrt(covered.sum() / math.pi)
    assert radius_px > 40
    fractions = np.bincount(bands_of(color, shades)[covered], minlength=len(shades)) / covered.sum()
    edges = np.array((0.0, *thresholds, 1.0))
    np.testing.assert_allclose(fractions, np.diff(edges ** 2), atol=0.5 / radius_px)


@pytest.mark.parametrize("scale", [1e-3, 1e4])
def test_band_areas_do_not_depend_on_scene_scale(scale, errstate):
    # Rule: scaling the whole scene (sphere, camera distance, clip planes) changes nothing.
    base, _ = toon(sphere_scene(64))
    scaled, g = toon(sphere_scene(64, scale=scale))
    assert np.isfinite(scaled).all()
    assert (bands_of(scaled, (0.15, 0.6, 1.0)) != bands_of(base, (0.15, 0.6, 1.0))).sum() <= 2


def test_value_on_a_band_edge_goes_to_the_band_above(errstate):
    # Rule: bands are [t_i, t_{i+1}): v == t_i is in band i (the upper side of the edge).
    thresholds, shades = (0.25, 0.5), (0.1, 0.5, 1.0)
    below = np.nextafter(np.float32(0.25), np.float32(0))
    g = flat([0.0, below, 0.25, 0.5, 1.0])
    for fn in (shade_toon, shade_toon_reference):
        out = fn(g["position"], g["normal"], g["albedo"], HEAD_ON, np.eye(4), thresholds=thresholds, shades=shades)
        np.testing.assert_array_equal(out[0, :, 0], np.float32([0.1, 0.1, 0.5, 1.0, 1.0]))
    np.testing.assert_array_equal(band_index(np.array([0.25, 0.5, 0.4999]), thresholds), [1, 2, 1])


def test_visibility_and_ao_on_band_edges(errstate):
    # Rule: the band is picked from max(N.L, 0) * visibility; AO goes through the same table
    # and multiplies the ambient term; a value on an edge goes up in both.
    thresholds, shades = (0.25, 0.5), (0.0, 0.5, 1.0)
    g = flat([1.0, 1.0, 1.0])
    sun = (Light("directional", direction=[0, 0, -1], casts_shadows=True),)
    vis = np.float32([0.5, 0.25, 0.0]).reshape(1, 3, 1)
    for fn in (shade_toon, shade_toon_reference):
        out = fn(g["position"], g["normal"], g["albedo"], sun, np.eye(4), visibility=vis, thresholds=thresholds,
                 shades=shades)
        np.testing.assert_array_equal(out[0, :, 0], np.float32([1.0, 0.5, 0.0]))
    amb = (Light("ambient", intensity=0.4),)
    ao = np.float32([0.5, 0.25, 0.2]).reshape(1, 3, 1)
    for fn in (shade_toon, shade_toon_reference):
        banded = fn(g["position"], g["normal"], g["albedo"], amb, np.eye(4), ao=ao, thresholds=thresholds,
                    shades=shades)
        np.testing.assert_allclose(banded[0, :, 0], [0.4 * 1.0, 0.4 * 0.5, 0.0], rtol=1e-7)
        smooth = fn(g["position"], g["normal"], g["albedo"], amb, np.eye(4), ao=ao, thresholds=thresholds,
                    shades=shades, quantize_ao=False)
        np.testing.assert_allclose(smooth[0, :, 0], 0.4 * ao[0, :, 0], rtol=1e-7)


def test_colour_is_ambient_plus_band_shade_times_albedo_and_radiance(errstate):
    # Rule: colour = albedo * (ambient + sum_k shade_k * radiance_k): two coloured suns
    # from the same side each contribute their own band.
    g = flat([0.7])
    g["albedo"] = np.float32([0.5, 1.0, 0.25]).reshape(1, 1, 3)
    lights = (Light("ambient", color=[1.0, 0.5, 0.5], intensity=0.2),
              Light("directional", color=[1.0, 0.0, 0.0], direction=[0, 0, -1]),
              Light("directional", color=[0.0, 1.0, 1.0], intensity=2.0, direction=[0, 0, 1]))  # from behind
    expected = np.array([0.5, 1.0, 0.25]) * (0.2 * np.array([1.0, 0.5, 0.5]) + 1.0 * np.array([1.0, 0, 0])
                                             + 0.15 * 2.0 * np.array([0, 1.0, 1.0]))
    for fn in (shade_toon, shade_toon_reference):
        out = fn(g["position"], g["normal"], g["albedo"], lights, np.eye(4))
        np.testing.assert_allclose(out[0, 0], expected, rtol=1e-6)


# -- degenerate inputs -------------------------------------------------------------------------

def test_zero_light_is_black_and_background_elsewhere(errstate):
    s = sphere_scene(24, lights=())
    color, g = toon(s, background=(0.1, 0.2, 0.3))
    covered = g["mask"][..., 0] > 0
    assert covered.any() and (~covered).any()
    assert (color[covered] == 0).all()
    assert (color[~covered] == np.float32([0.1, 0.2, 0.3])).all()


def test_all_background_image(errstate):
    # The camera looks away from the sphere: nothing is covered.
    s = sphere_scene(16)
    s = s.with_camera(target=np.array([0.0, 0.0, 2e3]))
    for ref in (False, True):
        color, g = toon(s, reference=ref, background=(0.5, 0.5, 0.5))
        assert (g["mask"] == 0).all()
        assert (color == np.float32(0.5)).all()


def test_one_by_one_image(errstate):
    s = sphere_scene(1)
    color, g = toon(s)
    ref, _ = toon(s, reference=True)
    assert color.shape == (1, 1, 3) and g["mask"][0, 0, 0] == 1
    np.testing.assert_array_equal(color, ref)
    np.testing.assert_array_equal(color[0, 0], [1.0, 1.0, 1.0])  # centre: N.L = 1, top band


def test_point_light_at_the_surface_and_far_away_stays_finite(errstate):
    s = sphere_scene(16, lights=(Light("point", position=[0.0, 0.0, 1.0]), Light("point", position=[0, 0, 1e6])))
    color, _ = toon(s)
    ref, _ = toon(s, reference=True)
    assert np.isfinite(color).all()
    np.testing.assert_allclose(color, ref, rtol=1e-6)


# -- kernel vs reference -----------------------------------------------------------------------

def test_kernel_matches_reference_on_teapot(errstate):
    s = builtin_scene("teapot").with_resolution(48, 40)
    lights = (*s.lights, Light("point", color=[0.3, 0.6, 1.0], intensity=20.0, position=[2.0, 3.0, 2.0],
                               falloff=(1.0, 0.0, 1.0), casts_shadows=True),
              Light("directional", direction=[1.0, -0.5, 0.2], casts_shadows=True))
    s = s.with_lights(lights)
    g = render_gbuffer(s)
    rng = np.random.default_rng(3)
    vis = rng.uniform(0.0, 1.0, (40, 48, 2)).astype(np.float32)
    ao = rng.uniform(0.0, 1.0, (40, 48, 1)).astype(np.float32)
    one_channel = np.ascontiguousarray(vis[..., :1])
    for kw in ({}, {"visibility": vis, "ao": ao}, {"visibility": one_channel, "ao": ao, "quantize_ao": False},
               {"thresholds": (), "shades": (0.7,)}):
        args = (g["position"], g["normal"], g["albedo"], s.lights, s.camera.view_matrix())
        fast = shade_toon(*args, mask=g["mask"], **kw)
        ref = shade_toon_reference(*args, mask=g["mask"], **kw)
        np.testing.assert_allclose(fast, ref, rtol=1e-6, atol=1e-7)
        assert np.isfinite(fast).all() and fast.max() > 0.1


def test_mismatched_buffer_sizes_are_refused():
    g = flat([1.0, 1.0])
    with pytest.raises(ValueError, match="albedo"):
        shade_toon(g["position"], g["normal"], g["albedo"][:, :1], HEAD_ON, np.eye(4))


# -- parameters and graph ----------------------------------------------------------------------

@pytest.mark.parametrize("thresholds, shades, why", [
    ((0.2, 0.6), (0.1, 1.0), "one more shade"),
    ((0.6, 0.2), (0.1, 0.5, 1.0), "strictly increasing"),
    ((0.5, 0.5), (0.1, 0.5, 1.0), "strictly increasing"),
])
def test_band_table_is_validated(thresholds, shades, why):
    assert why in check_bands(thresholds, shades)
    with pytest.raises(ParameterError, match=why):
        ToonPass.Params(thresholds=thresholds, shades=shades)
    with pytest.raises(ValueError, match=why):
        shade_toon(*flat([1.0]).values(), HEAD_ON, np.eye(4), thresholds=thresholds, shades=shades)


def test_graph_rejects_inconsistent_bands():
    g = Graph.load(GRAPHS / "toon.json")
    g.set_param("toon", "shades", [0.5, 1.0])
    with pytest.raises(ParameterError, match="one more shade"):
        compile_graph(g)


def test_toon_graph_renders_flat_bands():
    r = Executor().run(Graph.load(GRAPHS / "toon.json"), overrides=["scene.width=48", "scene.height=40"])
    img = r["tm.image"]
    assert img.shape == (40, 48, 3) and img.dtype == np.uint8
    # Flat shading: a handful of colours (bands x materials), not a gradient.
    assert len(np.unique(img.reshape(-1, 3), axis=0)) <= 16
