"""The inverted hull (``outline``) and ``line_art``: ring widths, closed hulls, noise glued to the object."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from perlin_noise import PerlinNoise

from rendergraph import Executor, Graph, compile_graph
from rendergraph.errors import ParameterError
from rendergraph.passes.line_art import LineArtPass
from rendergraph.passes.outline import OutlinePass
from rendergraph.render.gbuffer import render_gbuffer
from rendergraph.render.line_art import render_line_art
from rendergraph.render.outline import (
    inverted_hull,
    perlin_noise,
    render_outline,
    smooth_normals,
    thickness_factor,
)
from rendergraph.render.raster import rasterize
from rendergraph.render.transforms import transform_points
from rendergraph.scene import Camera, Material, MeshObject, Scene
from rendergraph.scene.primitives import box, sphere

GRAPHS = Path(__file__).parent.parent / "graphs"


def scene_of(mesh, *, eye=(0.0, 0.0, 6.0), size=128, transform=None):
    cam = Camera(position=np.array(eye), target=np.zeros(3), fov_y_deg=40.0, near=0.5, far=50.0, width=size,
                 height=size)
    obj = MeshObject("m", mesh.positions, mesh.faces, mesh.normals,
                     transform=np.eye(4) if transform is None else transform)
    return Scene(camera=cam, objects=(obj,), materials=(Material("m"),))


SPHERE = sphere(1.0, 96, 48)
CUBE = box(2.0)  # flat-shaded: 24 vertices, each corner split three ways


def test_perlin_noise_is_the_package_bit_for_bit(errstate):
    rng = np.random.default_rng(0)
    pts = rng.uniform(-20.0, 20.0, (200, 3))
    pts[:5] = np.round(pts[:5])  # lattice points (noise 0) and cell borders
    for seed, octaves in [(1, 1.0), (77, 1.0), (5, 2.5)]:
        ref = np.array([PerlinNoise(octaves=octaves, seed=seed)(list(p)) for p in pts])
        np.testing.assert_array_equal(perlin_noise(pts, seed=seed, octaves=octaves), ref)
    with pytest.raises(ParameterError, match="seed"):
        perlin_noise(pts, seed=0)  # the package would pick a random seed


@pytest.mark.parametrize("t", [1.0, 2.0, 5.0, 8.0])
def test_ring_round_a_sphere_is_thickness_pixels_wide(t, errstate):
    # Rule: in pixel units, the ring outside the silhouette is t / cos(a) pixels wide, a the
    # sphere's angular radius (here sin a = 1/6, so 1.014 t): within a pixel of t.
    s = scene_of(SPHERE)
    depth = render_gbuffer(s, outputs=("depth",))["depth"]
    ring = render_outline(s, thickness=t, units="pixels", surface_depth=depth)["mask"] & np.isinf(depth[..., 0])
    widths = [ring[64, 64:].sum(), ring[64, :64].sum(), ring[64:, 64].sum(), ring[:64, 64].sum()]
    expected = t / np.cos(np.arcsin(1.0 / 6.0))
    assert all(abs(w - expected) <= 1.0 for w in widths), widths


def test_world_units_ring_on_a_sphere(errstate):
    # Rule: a world thickness d makes a sphere of radius 1 + d: its ring is the difference
    # of the projected radii r(R) = f R / sqrt(D^2 - R^2) in pixels.
    s = scene_of(SPHERE)
    depth = render_gbuffer(s, outputs=("depth",))["depth"]
    ring = render_outline(s, thickness=0.2, units="world", surface_depth=depth)["mask"] & np.isinf(depth[..., 0])
    f = 64.0 / np.tan(np.radians(20.0))
    r = lambda radius: f * radius / np.sqrt(36.0 - radius * radius)  # noqa: E731
    assert abs(ring[64, 64:].sum() - (r(1.2) - r(1.0))) <= 1.0


def test_cube_hull_is_closed(errstate):
    # Rule: with smoothed normals every copy of a split corner moves the same way, so the
    # hull of a cube of half-size h pushed by d is the cube of half-size h + d / sqrt(3):
    # its back faces cover exactly what that cube's do.  Pushing the split vertices along
    # their own face normals instead opens cracks at every edge.
    s = scene_of(CUBE, eye=(3.0, 2.5, 4.0), size=96)
    mvp = s.camera.world_to_clip()

    def back_faces(p, f):
        return rasterize(transform_points(mvp, p), f, 96, 96, cull="front").face_id >= 0

    pos, faces, off = inverted_hull(s, thickness=0.3, units="world")
    assert len(pos) == 8 and np.allclose(off, 0.3)
    big = box(2.0 * (1.0 + 0.3 / np.sqrt(3.0)))
    expected = back_faces(big.positions, big.faces)
    np.testing.assert_array_equal(back_faces(pos, faces), expected)
    cracked = back_faces(CUBE.positions + 0.3 * CUBE.normals, CUBE.faces)
    assert (expected & ~cracked).sum() > 500


def test_smoothed_normals_fall_back_to_faces_where_they_cancel(errstate):
    # Two coincident vertices with opposite normals (like the teapot lid's pole) average to
    # zero; the class then takes its faces' area-weighted normal.  Unit or zero, never NaN.
    pos = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0.0, 0, 0]])
    nrm = np.array([[0.0, 0, 1], [0, 0, 1], [0, 0, 1], [0, 0, -1]])
    faces = np.array([[0, 1, 2], [3, 1, 2]])
    inverse = np.array([0, 1, 2, 0])
    n = smooth_normals(nrm, faces, pos, inverse, 3)
    np.testing.assert_allclose(n, [[0, 0, 1], [0, 0, 1], [0, 0, 1]])
    n = smooth_normals(np.array([[0.0, 0, 1], [0, 0, -1]]), np.zeros((0, 3), int), np.zeros((2, 3)), [0, 0], 1)
    assert n.tolist() == [[0.0, 0.0, 0.0]]


def test_tiny_and_huge_thickness_stay_valid(errstate):
    s = scene_of(SPHERE, size=64)
    depth = render_gbuffer(s, outputs=("depth",))["depth"]
    tiny = render_outline(s, thickness=1e-9, units="world", surface_depth=depth)
    assert tiny["mask"].sum() <= 8  # nothing but the odd pixel at the rim
    for thickness, units in [(20.0, "world"), (200.0, "pixels")]:
        # A hull this big surrounds the camera: its back faces cover the whole view, and
        # show wherever the sphere does not hide them.
        huge = render_outline(s, thickness=thickness, units=units)
        d = huge["depth"][..., 0]
        assert huge["mask"].all() and np.isfinite(d).all() and (d > 0).all()
        shown = render_outline(s, thickness=thickness, units=units, surface_depth=depth)["mask"]
        np.testing.assert_array_equal(shown, np.isinf(depth[..., 0]))
    # Bigger still, the hull lies beyond the far plane (50): clipped away, nothing drawn.
    gone = render_outline(s, thickness=1e5, units="world", surface_depth=depth)
    assert not gone["mask"].any() and np.isinf(gone["depth"]).all()
    zero = render_outline(s, thickness=0.0, units="pixels")
    assert np.isinf(zero["depth"][~zero["mask"]]).all()
    with pytest.raises(ParameterError, match="units"):
        render_outline(s, thickness=1.0, units="inches")


def test_noise_is_deterministic_and_seeded(errstate):
    s = scene_of(SPHERE, size=32)
    a = inverted_hull(s, thickness=0.1, units="world", noise_amount=1.0, noise_scale=0.5, seed=3)[2]
    # A fresh but identical scene (no shared caches) gives the same offsets.
    b = inverted_hull(scene_of(SPHERE, size=32), thickness=0.1, units="world", noise_amount=1.0, noise_scale=0.5,
                      seed=3)[2]
    np.testing.assert_array_equal(a, b)
    c = inverted_hull(s, thickness=0.1, units="world", noise_amount=1.0, noise_scale=0.5, seed=4)[2]
    assert not np.array_equal(a, c)
    # The thickness stays within [t (1 - amount), t (1 + amount)] and actually varies.
    f = thickness_factor(s, noise_amount=0.5, noise_scale=0.5, seed=3)
    assert f.min() >= 0.5 and f.max() <= 1.5 and f.std() > 0.05
    r1 = render_outline(s, thickness=2.0, noise_amount=0.8, seed=9)
    r2 = render_outline(s, thickness=2.0, noise_amount=0.8, seed=9)
    np.testing.assert_array_equal(r1["mask"], r2["mask"])
    np.testing.assert_array_equal(r1["depth"], r2["depth"])


def test_noise_does_not_swim(errstate):
    # Rule: the noise is a function of object-space position only: moving the camera or
    # the object leaves every vertex's world offset unchanged (world units), and the noise
    # factor unchanged (pixel units, where the conversion itself depends on the view).
    kw = dict(thickness=0.1, units="world", noise_amount=1.0, noise_scale=0.7, seed=2)
    s = scene_of(SPHERE)
    base = inverted_hull(s, **kw)[2]
    moved_cam = s.with_camera(position=(4.0, 3.0, -2.0))
    np.testing.assert_array_equal(inverted_hull(moved_cam, **kw)[2], base)
    turned = np.eye(4)
    turned[:3, :3] = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]
    turned[:3, 3] = [0.5, -0.2, 0.1]
    np.testing.assert_array_equal(inverted_hull(scene_of(SPHERE, transform=turned), **kw)[2], base)
    pk = dict(noise_amount=1.0, noise_scale=0.7, seed=2)
    np.testing.assert_array_equal(thickness_factor(moved_cam, **pk), thickness_factor(s, **pk))


def test_outline_pass_outputs(errstate):
    s = scene_of(SPHERE, size=48)
    depth = render_gbuffer(s, outputs=("depth",))["depth"]
    p = OutlinePass.Params(thickness=3.0, noise_amount=0.0, line_color=(1.0, 0.0, 0.0),
                           background_color=(0.0, 0.0, 0.0))
    r = OutlinePass(p).run(scene=s, surface_depth=depth, background=None)
    for name, value in r.items():
        assert OutlinePass.outputs[name].spec.check_array(value) is None, name
    m = r["mask"][..., 0] > 0
    assert m.any() and not m[np.isfinite(depth[..., 0])].any()  # a sphere's ring lies outside it
    np.testing.assert_array_equal(r["color"][m], np.tile([1.0, 0.0, 0.0], (m.sum(), 1)).astype(np.float32))
    # The hull's own depth is behind the sphere's front wherever both exist.
    both = np.isfinite(depth[..., 0]) & np.isfinite(r["depth"][..., 0])
    assert (r["depth"][both] > depth[both]).all()
    # Over a background image (e.g. toon shading), computing only what is asked for.
    bg = np.full((48, 48, 3), 0.5, np.float32)
    r = OutlinePass(p, demanded=frozenset({"color"})).run(scene=s, surface_depth=depth, background=bg)
    assert set(r) == {"color"} and (r["color"][~m] == 0.5).all()


def test_line_art_is_the_outline_over_paper(errstate):
    s = scene_of(SPHERE, size=48)
    hull = dict(thickness=2.0, units="pixels", noise_amount=0.5, noise_scale=1.0, seed=1)
    art = render_line_art(s, line_color=(0.0, 0.0, 0.0), background=(1.0, 1.0, 1.0), **hull)
    depth = render_gbuffer(s, outputs=("depth",))["depth"]
    mask = render_outline(s, surface_depth=depth, **hull)["mask"]
    np.testing.assert_array_equal(art[mask], 0.0)
    np.testing.assert_array_equal(art[~mask], 1.0)
    np.testing.assert_array_equal(render_line_art(s, surface_depth=depth, **hull), art)
    out = LineArtPass(LineArtPass.Params()).run(scene=s, depth=None)
    assert LineArtPass.outputs["color"].spec.check_array(out["color"]) is None


def test_line_art_graph_validates_and_renders():
    data = json.loads((GRAPHS / "line_art.json").read_text())
    assert "line_art" in [n["pass"] for n in data["nodes"]]
    g = Graph.load(GRAPHS / "line_art.json")
    compile_graph(g)
    r = Executor().run(g, overrides=["scene.width=48", "scene.height=48"])
    img = r["tm.image"]
    assert img.shape == (48, 48, 3) and img.min() == 0 and img.max() == 255
    assert (img == 0).all(axis=2).mean() < 0.3  # mostly paper


def test_params_are_shared_between_outline_and_line_art():
    names = {f.name for f in dataclasses.fields(OutlinePass.Params)}
    assert {"thickness", "units", "noise_amount", "noise_scale", "seed"} <= names
    assert names - {"background_color"} <= {f.name for f in dataclasses.fields(LineArtPass.Params)} | {"line_color"}
