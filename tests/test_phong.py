"""Phong lighting against closed forms, and the numba kernel against the numpy reference."""

from __future__ import annotations

import numpy as np
import pytest

from rendergraph.render.gbuffer import render_gbuffer
from rendergraph.render.phong import shade_phong, shade_phong_reference
from rendergraph.scene import Light, builtin_scene
from scenes import wall_scene


def lit(scene, **kw):
    g = render_gbuffer(scene)
    args = (g["position"], g["normal"], g["albedo"], g["specular"], g["shininess"], scene.lights,
            scene.camera.view_matrix())
    kw.setdefault("ambient_albedo", g["ambient"])
    kw.setdefault("mask", g["mask"])
    return shade_phong(*args, **kw), shade_phong_reference(*args, **kw), g


def test_head_on_light_closed_form(errstate):
    # Rule: a wall lit head-on by a unit directional light has colour
    # ambient*ka + kd*1 + ks*(N.H)^e with N.H = cos(half the angle between L and V).
    s = wall_scene(9, 9, lights=(Light("ambient", intensity=0.2), Light("directional", direction=[0, 0, -1])))
    color, ref, g = lit(s)
    np.testing.assert_array_equal(color, ref)
    p = g["position"][4, 4].astype(np.float64)
    v = -p / np.linalg.norm(p)
    h = (np.array([0, 0, 1.0]) + v) / np.linalg.norm(np.array([0, 0, 1.0]) + v)
    expected = 0.2 * 0.5 + np.array([0.8, 0.6, 0.4]) + 0.3 * h[2] ** 16
    np.testing.assert_allclose(color[4, 4], expected, rtol=1e-6)


def test_no_light_from_behind_and_no_specular_without_diffuse(errstate):
    # Rule: specular only where N.L > 0; a light behind the surface contributes nothing.
    s = wall_scene(5, 5, lights=(Light("directional", direction=[0, 0, 1]),))
    color, ref, _ = lit(s)
    assert (color == 0).all() and (ref == 0).all()


@pytest.mark.parametrize("angle", [0.0, 45.0, 80.0, 89.9, 90.0])
def test_grazing_light_lambert(angle, errstate):
    # Rule: diffuse = kd * cos(angle); at 90 degrees exactly zero, never negative or NaN.
    t = np.radians(angle)
    s = wall_scene(3, 3, lights=(Light("directional", direction=[np.sin(t), 0.0, -np.cos(t)]),))
    s_nospec = s.__class__(camera=s.camera, lights=s.lights, objects=s.objects,
                           materials=(s.materials[0].__class__("m", diffuse=[0.8, 0.6, 0.4], specular=[0, 0, 0]),))
    color, _, _ = lit(s_nospec)
    np.testing.assert_allclose(color[1, 1], np.array([0.8, 0.6, 0.4]) * max(np.cos(t), 0.0), atol=1e-6)


def test_point_light_inverse_square(errstate):
    s = wall_scene(3, 3, lights=(Light("point", position=[0.0, 0.0, -3.0], falloff=(0, 0, 1)),))
    s = s.__class__(camera=s.camera, lights=s.lights, objects=s.objects,
                    materials=(s.materials[0].__class__("m", diffuse=[1, 1, 1], specular=[0, 0, 0]),))
    color, ref, _ = lit(s)
    np.testing.assert_allclose(color[1, 1], 1.0 / 4.0, rtol=1e-5)  # distance 2 on the axis
    np.testing.assert_allclose(color, ref, rtol=1e-6)


def test_point_light_touching_surface_stays_finite(errstate):
    s = wall_scene(3, 3, lights=(Light("point", position=[0.0, 0.0, -5.0]),))
    color, ref, _ = lit(s)
    assert np.isfinite(color).all() and np.isfinite(ref).all()


def test_ao_and_visibility_inputs(errstate):
    s = wall_scene(4, 4, lights=(Light("ambient", intensity=1.0),
                                 Light("directional", direction=[0, 0, -1], casts_shadows=True)))
    base, _, g = lit(s)
    ao = np.full((4, 4, 1), 0.5, np.float32)
    vis = np.zeros((4, 4, 1), np.float32)
    only_ambient, ref, _ = lit(s, ao=ao, visibility=vis)
    np.testing.assert_allclose(only_ambient, ref, rtol=1e-6)
    np.testing.assert_allclose(only_ambient, 0.5 * 0.5, rtol=1e-6)  # ka=0.5 * AO 0.5; sun fully shadowed
    all_mode, ref, _ = lit(s, ao=ao, ao_mode="all")
    np.testing.assert_allclose(all_mode, base * 0.5, rtol=1e-6)
    np.testing.assert_allclose(all_mode, ref, rtol=1e-6)


def test_phong_model_and_background(errstate):
    s = wall_scene(6, 6, cover=False)
    blinn, ref_b, g = lit(s, background=(0.1, 0.2, 0.3))
    phong, ref_p, _ = lit(s, model="phong", background=(0.1, 0.2, 0.3))
    np.testing.assert_allclose(blinn, ref_b, rtol=1e-6)
    np.testing.assert_allclose(phong, ref_p, rtol=1e-6)
    empty = g["mask"][..., 0] == 0
    np.testing.assert_allclose(blinn[empty], np.broadcast_to([0.1, 0.2, 0.3], blinn[empty].shape), rtol=1e-7)


def test_kernel_matches_reference_on_teapot(errstate):
    s = builtin_scene("teapot").with_resolution(48, 40)
    color, ref, _ = lit(s)
    np.testing.assert_allclose(color, ref, rtol=1e-6, atol=1e-7)
    assert np.isfinite(color).all() and color.max() > 0.1
