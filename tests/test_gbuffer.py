"""The G-buffer pass: every channel on scenes with closed-form answers."""

from __future__ import annotations

import numpy as np
import pytest

from rendergraph.render.gbuffer import GBUFFER_PORTS, render_gbuffer
from rendergraph.scene import builtin_scene
from scenes import wall_scene


def test_flat_wall_channels(errstate):
    s = wall_scene(8, 6, z=-5.0)
    g = render_gbuffer(s)
    assert set(g) == set(GBUFFER_PORTS)
    for name, buf in g.items():
        assert buf.ndim == 3 and buf.shape[:2] == (6, 8), name
    # Rule: linear depth of a wall facing the camera is its distance, everywhere.
    np.testing.assert_allclose(g["depth"], 5.0, rtol=1e-6)
    np.testing.assert_allclose(g["position"][..., 2], -5.0, rtol=1e-6)
    np.testing.assert_allclose(g["normal"], np.broadcast_to([0, 0, 1], (6, 8, 3)), atol=1e-7)
    np.testing.assert_allclose(g["albedo"], np.broadcast_to([0.8, 0.6, 0.4], (6, 8, 3)), rtol=1e-7)
    np.testing.assert_allclose(g["ambient"], 0.5)
    np.testing.assert_allclose(g["shininess"], 16.0)
    assert (g["object_id"] == 0).all() and (g["material_id"] == 0).all() and (g["mask"] == 1).all()
    assert g["object_id"].dtype == np.int32


def test_position_matches_pixel_ray(errstate):
    # Rule: the view-space position of pixel (i, j) lies on the ray through its centre.
    s = wall_scene(8, 6, z=-5.0, fov=60.0)
    p = render_gbuffer(s, outputs=["position"])["position"].astype(np.float64)
    t = np.tan(np.radians(30.0))
    jj, ii = np.meshgrid(np.arange(8) + 0.5, np.arange(6) + 0.5)
    x_ndc, y_ndc = jj / 8 * 2 - 1, 1 - ii / 6 * 2
    np.testing.assert_allclose(p[..., 0], x_ndc * t * (8 / 6) * 5.0, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(p[..., 1], y_ndc * t * 5.0, rtol=1e-5, atol=1e-5)


def test_background_values(errstate):
    s = wall_scene(16, 16, cover=False)
    g = render_gbuffer(s)
    empty = g["mask"][..., 0] == 0
    assert empty.any() and (~empty).any()
    assert np.isposinf(g["depth"][empty]).all()
    assert (g["normal"][empty] == 0).all() and (g["object_id"][empty] == -1).all()
    assert np.isfinite(g["depth"][~empty]).all()


def test_computes_only_what_is_asked():
    g = render_gbuffer(wall_scene(4, 4), outputs=["depth", "mask"])
    assert set(g) == {"depth", "mask"}
    with pytest.raises(ValueError, match="unknown G-buffer outputs"):
        render_gbuffer(wall_scene(4, 4), outputs=["depht"])


@pytest.mark.parametrize("w, h", [(1, 1), (7, 3), (3, 7)])
def test_tiny_and_non_square(w, h, errstate):
    g = render_gbuffer(wall_scene(w, h))
    assert g["depth"].shape == (h, w, 1)
    np.testing.assert_allclose(g["depth"], 5.0, rtol=1e-6)


@pytest.mark.parametrize("scale", [1e-4, 1.0, 1e4])
def test_scale_invariance(scale, errstate):
    # Rule: scaling scene, near and far together changes depth by the same factor only.
    ref = render_gbuffer(wall_scene(8, 8, z=-5.0))
    s = wall_scene(8, 8, z=-5.0 * scale, near=0.1 * scale, far=100.0 * scale)
    g = render_gbuffer(s)
    np.testing.assert_allclose(g["depth"] / scale, ref["depth"], rtol=1e-5)
    np.testing.assert_array_equal(g["mask"], ref["mask"])
    np.testing.assert_allclose(g["normal"], ref["normal"], atol=1e-6)


def test_teapot_gbuffer_is_finite_and_unit(errstate):
    s = builtin_scene("teapot").with_resolution(64, 64)
    g = render_gbuffer(s)
    covered = g["mask"][..., 0] > 0
    assert 0.2 < covered.mean() < 0.95
    for name, buf in g.items():
        if name != "depth":
            assert np.isfinite(buf).all(), name
    n = np.linalg.norm(g["normal"][covered].astype(np.float64), axis=1)
    np.testing.assert_allclose(n, 1.0, atol=1e-5)
    # Every visible normal faces the camera (two-sided shading of open seams included).
    facing = np.einsum("ij,ij->i", g["normal"][covered].astype(np.float64), -g["position"][covered])
    assert (facing > -1e-3 * np.linalg.norm(g["position"][covered], axis=1)).mean() > 0.99


def test_ambient_shares_the_albedo_buffer_when_no_material_sets_one():
    s = builtin_scene("teapot").with_resolution(16, 16)
    assert all(np.array_equal(m.ambient, m.diffuse) for m in s.materials)  # ambient defaults to diffuse
    g = render_gbuffer(s, outputs=["albedo", "ambient"])
    assert g["ambient"] is g["albedo"]
    g = render_gbuffer(wall_scene(4, 4))  # ambient 0.5 differs from diffuse: its own buffer
    assert g["ambient"] is not g["albedo"]
    np.testing.assert_allclose(g["ambient"], 0.5)


# -- exact depth on any triangle ----------------------------------------------------------------

def ground_quad_scene(half: float, size: int = 96):
    """A ground quad (a square turned 45 degrees, corners ``half`` from its centre) at y = 0, seen
    from 1.5 units up, looking 8 degrees down: the visible depths (2.5 to the far plane) do not
    depend on ``half``, only the triangles' size does.  Its diagonal runs along the view axis."""
    from rendergraph.scene import Camera, Light, Material, MeshObject, Scene

    q = np.array([[0.0, 0.0, -half], [half, 0.0, 0.0], [0.0, 0.0, half], [-half, 0.0, 0.0]])
    obj = MeshObject.from_arrays("ground", q, np.array([[0, 2, 1], [0, 3, 2]]), np.tile([0.0, 1.0, 0.0], (4, 1)))
    cam = Camera(position=(0.0, 1.5, 0.0), target=(0.0, 1.5 - np.tan(np.radians(8.0)), -1.0), fov_y_deg=50.0,
                 near=0.5, far=662.0, width=size, height=size)
    return Scene(cam, (Light("ambient"),), (obj,), (Material("m"),), name="ground")


def ground_reference(scene) -> tuple[np.ndarray, np.ndarray]:
    """float64 view-space points where each pixel centre's eye ray meets the plane y = 0 (inf where it misses)."""
    cam = scene.camera
    proj, view = cam.projection_matrix(), cam.view_matrix()
    jj, ii = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
    d = np.stack([(2 * jj / cam.width - 1) / proj[0, 0], (1 - 2 * ii / cam.height) / proj[1, 1],
                  -np.ones(jj.shape)], axis=-1)
    n = view[:3, :3] @ [0.0, 1.0, 0.0]  # the plane in view space: n . p = n . (view @ origin)
    with np.errstate(divide="ignore"):
        t = (n @ view[:3, 3]) / (d @ n)
    return t[..., None] * d, t  # depth = -z = t, since d_z = -1


@pytest.mark.parametrize("half", [80.0, 1e4, 1e6])
def test_depth_and_position_are_exact_on_a_huge_ground_quad(half, errstate):
    # Rule: depth and position are the float64 ray/plane point rounded once to float32, so the
    # relative error stays within 2**-24 (half a float32 ulp) plus float64 rounding whatever the
    # triangle's size.  Interpolating with float32 barycentrics was off by 1.6e-2 at 1e6 units.
    s = ground_quad_scene(half)
    g = render_gbuffer(s, outputs=("position", "depth", "mask"))
    ref_p, ref_d = ground_reference(s)
    covered = g["mask"][..., 0] > 0
    both = covered & (ref_d > 0)
    assert both.mean() > 0.3 and ref_d[both].min() < 3.0 and ref_d[both].max() > 50.0
    rel = np.abs(g["depth"][..., 0][both] - ref_d[both]) / ref_d[both]
    assert rel.max() <= 2.0 ** -24 + 1e-9
    err = np.abs(g["position"][both].astype(np.float64) - ref_p[both])
    bound = 2.0 ** -24 * np.abs(ref_p[both]) + 1e-9 * np.linalg.norm(ref_p[both], axis=1, keepdims=True)
    assert (err <= bound).all()


def test_wireframe_hidden_lines_do_not_depend_on_the_quad_size(errstate):
    # Rule: the quad's diagonal lies on the surface, so what the hidden-line test keeps of it
    # cannot depend on how far the quad extends beyond the far plane (with interpolated depth,
    # 29 of the 40 pixels kept at 1e3 units survived at 1e6).  The rows it drops at both sizes,
    # near the horizon, are the line sampler's half-pixel offset on a grazing surface, which
    # its 1% tolerance does not cover (docs/stylized.md).
    from rendergraph.render.wireframe import render_wireframe

    kept = []
    for half in (1e3, 1e6):
        s = ground_quad_scene(half, size=128)
        depth = render_gbuffer(s, outputs=("depth",))["depth"]
        assert render_wireframe(s).sum() > 60
        kept.append(render_wireframe(s, depth=depth))
    assert kept[0].sum() >= 40
    np.testing.assert_array_equal(kept[0], kept[1])


# -- open meshes ---------------------------------------------------------------------------------

def test_default_covers_the_teapot_lid_gap(errstate):
    # Rule (docs/conventions.md): visible back faces are shaded as their front side, so an open
    # mesh has no holes.  The built-in teapot's lid does not close its body: with back faces
    # culled, 51 pixels inside its silhouette at 512 x 512 showed what lies behind.  Reference:
    # a float64 ray through every pixel centre against the triangles (two-sided).
    from rendergraph.render.raytrace import first_hit_distance

    s = builtin_scene("teapot")
    g = render_gbuffer(s, outputs=("depth", "mask", "normal", "position"))
    cam = s.camera
    proj, view = cam.projection_matrix(), cam.view_matrix()
    jj, ii = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
    d_view = np.stack([(2 * jj / cam.width - 1) / proj[0, 0], (1 - 2 * ii / cam.height) / proj[1, 1],
                       -np.ones(jj.shape)], axis=-1).reshape(-1, 3)
    t = first_hit_distance(s.geometry(), np.broadcast_to(cam.position, d_view.shape), d_view @ view[:3, :3],
                           cam.far * 2.0)
    depth_ray = (t / np.linalg.norm(d_view, axis=1)).reshape(cam.height, cam.width)  # d_view has z = -1
    hit = depth_ray <= cam.far
    covered = g["mask"][..., 0] > 0
    assert hit.sum() > 50000
    assert int((hit & ~covered).sum()) == 0 and int((covered & ~hit).sum()) == 0
    # And what covers them is the nearest surface: depth agrees with the ray's.
    np.testing.assert_allclose(g["depth"][..., 0][hit], depth_ray[hit], rtol=1e-5)
    culled = render_gbuffer(s, outputs=("mask",), cull="back")["mask"][..., 0] > 0
    assert int((hit & ~culled).sum()) >= 40  # the hole the old default left
    # The inside seen through the gap faces the camera, like every visible surface.
    facing = np.einsum("ij,ij->i", g["normal"][covered].astype(np.float64), -g["position"][covered])
    assert (facing > -1e-3 * np.linalg.norm(g["position"][covered], axis=1)).mean() > 0.999
