"""SSAO: kernel, noise and tangent frames; the numba kernel against the numpy reference;
closed forms (open plane, 90-degree V-groove); degenerate inputs.

The plane and groove scene builders here are shared with test_raytraced_ao.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from rendergraph import Executor, Graph
from rendergraph.errors import ParameterError
from rendergraph.render.gbuffer import render_gbuffer
from rendergraph.render.ssao import (
    reach_px,
    ssao,
    ssao_kernel,
    ssao_noise,
    ssao_reference,
    tbn_frame,
)
from rendergraph.scene import Camera, Material, MeshObject, Scene, builtin_scene
from rendergraph.scene.primitives import plane

SQRT_HALF = float(np.sqrt(0.5))


def plane_scene(angle_deg: float, n: int = 48, *, scale: float = 1.0) -> Scene:
    """A 400 x 400 floor (y = 0, facing +y) seen from 5 units away, the view axis at
    ``angle_deg`` from the floor's normal.

    The floor is subdivided into 40 x 40 quads, so the tangent-plane lookup sees the plane's
    own vertices in every neighbourhood (two huge triangles cover the same pixels:
    ``tests/test_raster.py::test_huge_triangles_crossing_the_near_plane_cover_what_their_subdivision_covers``).
    """
    m = plane(400.0, 40)
    obj = MeshObject.from_arrays("floor", m.positions * scale, m.faces, m.normals)
    t = np.radians(angle_deg)
    eye = np.array([0.0, 5.0 * np.cos(t), 5.0 * np.sin(t)]) * scale
    up = np.array([0.0, 0.0, -1.0]) if angle_deg == 0 else np.array([0.0, 1.0, 0.0])
    cam = Camera(position=eye, target=np.zeros(3), up=up, fov_y_deg=40.0, near=0.01 * scale, far=1000.0 * scale,
                 width=n, height=n)
    return Scene(camera=cam, objects=(obj,), materials=(Material("m"),))


def groove_scene(n: int = 65, *, scale: float = 1.0, depth: float = 10.0, extent: float = 4.0,
                 length: float = 50.0) -> Scene:
    """A 90-degree V-groove opening toward a camera at the origin looking down -z.

    The crease runs along x at ``(y, z) = (0, -depth)``; the faces rise at 45 degrees to
    ``|y| = extent``, so the bisector of the groove is the view axis.  With ``n`` odd, row
    ``n // 2`` has its pixel centres exactly on the crease.  Everything scales by ``scale``.
    """
    d, s, half = depth, extent, length
    a = np.array([[-half, 0, -d], [half, 0, -d], [half, s, -d + s], [-half, s, -d + s]]) * scale
    b = np.array([[-half, 0, -d], [half, 0, -d], [half, -s, -d + s], [-half, -s, -d + s]]) * scale
    fa = MeshObject.from_arrays("upper", a, [[0, 1, 2], [0, 2, 3]], np.tile([0.0, -SQRT_HALF, SQRT_HALF], (4, 1)))
    fb = MeshObject.from_arrays("lower", b, [[0, 2, 1], [0, 3, 2]], np.tile([0.0, SQRT_HALF, SQRT_HALF], (4, 1)))
    cam = Camera(position=np.zeros(3), target=np.array([0.0, 0.0, -1.0]), fov_y_deg=60.0, near=0.1 * scale,
                 far=100.0 * scale, width=n, height=n)
    return Scene(camera=cam, objects=(fa, fb), materials=(Material("m"),))


def gbuf(scene: Scene) -> dict[str, np.ndarray]:
    return render_gbuffer(scene, outputs=("position", "normal", "depth"), cull="none")


def crease_buffers(scene: Scene) -> tuple[dict[str, np.ndarray], int]:
    """The groove's G-buffer with the crease row set to the exact crease point and the
    bisector normal (the rasterizer gives that row one face's normal)."""
    g = {k: v.copy() for k, v in gbuf(scene).items()}
    c = scene.camera.height // 2
    z = g["position"][c, :, 2].mean()
    g["position"][c, :, 1] = 0.0
    g["position"][c, :, 2] = z
    g["normal"][c] = [0.0, 0.0, 1.0]
    return g, c


def run_ssao(scene, g=None, **kw):
    g = g if g is not None else gbuf(scene)
    return ssao(g["position"], g["normal"], scene.camera.projection_matrix(), depth=g["depth"], **kw)


# -- kernel, noise, frames ----------------------------------------------------------------


def test_kernel_in_hemisphere_and_concentrated(errstate):
    # Rule: kernel points lie in the unit +z hemisphere, point i no longer than lerp(0.1, 1, (i/N)^2).
    k = ssao_kernel(64, seed=3)
    length = np.linalg.norm(k, axis=1)
    scale = 0.1 + 0.9 * (np.arange(64) / 64) ** 2
    assert (k[:, 2] >= 0).all() and (length <= scale + 1e-12).all()
    assert length[:16].mean() < length[-16:].mean()
    np.testing.assert_array_equal(k, ssao_kernel(64, seed=3))
    assert not np.array_equal(k, ssao_kernel(64, seed=4))


def test_noise_is_unit_and_in_plane(errstate):
    r = ssao_noise(4, seed=0)
    assert r.shape == (4, 4, 3)
    assert (r[..., 2] == 0).all()
    np.testing.assert_allclose(np.linalg.norm(r, axis=-1), 1.0, rtol=1e-12)


def test_tbn_is_orthonormal_and_right_handed(errstate):
    rng = np.random.default_rng(0)
    n = rng.normal(size=(500, 3))
    noise = ssao_noise(4, 1).reshape(-1, 3)[rng.integers(0, 16, 500)]
    f = tbn_frame(n, noise)
    np.testing.assert_allclose(f @ np.swapaxes(f, -1, -2), np.broadcast_to(np.eye(3), (500, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(f), 1.0, atol=1e-12)
    np.testing.assert_allclose(f[:, 2], n / np.linalg.norm(n, axis=1, keepdims=True), atol=1e-15)


@pytest.mark.parametrize("normal", [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.6, 0.8, 0.0]])
def test_tbn_when_noise_is_parallel_to_the_normal(normal, monkeypatch, errstate):
    # Rule: Gram-Schmidt of a noise vector parallel to N leaves nothing; the frame must still
    # be orthonormal (built from a coordinate axis instead), in numpy and in the kernel.
    n = np.array([normal])
    f = tbn_frame(n, n.copy())
    np.testing.assert_allclose(f[0] @ f[0].T, np.eye(3), atol=1e-12)
    assert np.linalg.det(f[0]) == pytest.approx(1.0)
    # Kernel and reference fed a noise tile equal to the normal: identical and finite.
    import rendergraph.render.ssao as mod

    monkeypatch.setattr(mod, "ssao_noise", lambda size, seed: np.array([[normal]], dtype=np.float64))
    s = builtin_scene("teapot").with_resolution(16, 12)
    g = render_gbuffer(s, outputs=("position", "normal", "depth"))
    nrm = np.where(np.isfinite(g["depth"]), np.array(normal, np.float32), 0).astype(np.float32)
    args = (g["position"], nrm, s.camera.projection_matrix())
    out = ssao(*args, samples=8, noise_size=1, depth=g["depth"])
    np.testing.assert_array_equal(out, ssao_reference(*args, samples=8, noise_size=1, depth=g["depth"]))
    assert np.isfinite(out).all()


# -- kernel == reference ------------------------------------------------------------------


@pytest.mark.parametrize("lookup", ["plane", "pixel"])
@pytest.mark.parametrize("range_check", [True, False])
def test_kernel_matches_reference_on_teapot(lookup, range_check, errstate):
    s = builtin_scene("teapot").with_resolution(48, 40)
    g = render_gbuffer(s, outputs=("position", "normal", "depth"))
    args = (g["position"], g["normal"], s.camera.projection_matrix())
    kw = dict(samples=12, radius=0.6, bias=0.02, noise_size=3, seed=5, range_check=range_check, lookup=lookup,
              depth=g["depth"])
    out, ref = ssao(*args, **kw), ssao_reference(*args, **kw)
    np.testing.assert_array_equal(out, ref)
    cov = np.isfinite(g["depth"][..., 0])
    assert out[cov].min() < 0.9 and (out[~cov] == 1).all()  # something is occluded; background is open


@pytest.mark.parametrize("lookup", ["plane", "pixel"])
def test_kernel_matches_reference_with_a_clamp_and_a_window(lookup, errstate):
    # The clamp (shrunk kernel, skipped far samples) and the window offsets round alike in both.
    s = builtin_scene("teapot").with_resolution(48, 40)
    g = render_gbuffer(s, outputs=("position", "normal", "depth"))
    proj = s.camera.projection_matrix()
    kw = dict(samples=12, radius=1.5, noise_size=3, seed=5, lookup=lookup, max_radius_px=3.5)
    crop = {k: v[9:30, 13:40] for k, v in g.items()}
    for bufs, image in ((g, None), (crop, (13, 9, 48, 40))):
        args = (bufs["position"], bufs["normal"], proj)
        np.testing.assert_array_equal(ssao(*args, depth=bufs["depth"], image=image, **kw),
                                      ssao_reference(*args, depth=bufs["depth"], image=image, **kw))


@pytest.mark.parametrize("fn", [ssao, ssao_reference])
@pytest.mark.parametrize("window", [(0, 0, 48, 40), (13, 9, 21, 17), (0, 22, 30, 18), (47, 39, 1, 1)])
def test_a_window_is_the_crop_of_the_whole_image_away_from_its_inner_edges(fn, window, errstate):
    # Rule: with image=(x0, y0, W, H), a pixel farther than reach_px(max_radius_px) from every
    # window edge inside the image is computed as in the whole image; the clamp bites here
    # (3.5 px against ~10 projected at radius 1.5).
    s = builtin_scene("teapot").with_resolution(48, 40)
    g = gbuf(s)
    proj = s.camera.projection_matrix()
    kw = dict(samples=12, radius=1.5, noise_size=4, seed=3, max_radius_px=3.5)
    whole = fn(g["position"], g["normal"], proj, depth=g["depth"], **kw)
    unclamped = fn(g["position"], g["normal"], proj, depth=g["depth"], **{**kw, "max_radius_px": np.inf})
    assert not np.array_equal(whole, unclamped)
    x0, y0, w, h = window
    crop = {k: v[y0:y0 + h, x0:x0 + w] for k, v in g.items()}
    part = fn(crop["position"], crop["normal"], proj, depth=crop["depth"], image=(x0, y0, 48, 40), **kw)
    r = reach_px(3.5)
    top, left = (r if y0 > 0 else 0), (r if x0 > 0 else 0)
    bottom, right = h - (r if y0 + h < 40 else 0), w - (r if x0 + w < 48 else 0)
    assert part.shape == (h, w, 1) and np.isfinite(part).all()
    np.testing.assert_array_equal(part[top:bottom, left:right], whole[y0 + top:y0 + bottom, x0 + left:x0 + right])


@pytest.mark.parametrize("fn", [ssao, ssao_reference])
def test_samples_nearer_the_camera_stay_within_the_reach(fn, errstate):
    # A pixel facing the camera at depth 2 under a 90-degree camera (40.5 px per unit at w = 1),
    # clamped to 32 px: its kernel shrinks to radius ~1.58 and reaches depth ~0.4, where a
    # sample projects up to ~4 times farther than at depth 2.  Every pixel beyond reach_px(32)
    # = 33 holds a surface in front of all samples; the pixels nearer are empty.  The one of
    # 256 samples that lands there must be skipped (without the skip the AO is 255/256, and a
    # tile's apron would not be reach_px): the pixel stays open.
    from rendergraph.render.transforms import perspective
    n, c = 81, 40
    proj = perspective(90.0, 1.0, 0.1, 10.0)
    pos = np.zeros((n, n, 3), np.float32)
    nrm = np.zeros((n, n, 3), np.float32)
    depth = np.full((n, n, 1), np.inf, np.float32)
    ii, jj = np.mgrid[0:n, 0:n]
    far = np.maximum(abs(ii - c), abs(jj - c)) > reach_px(32.0)
    pos[far, 2], nrm[far, 2], depth[far, 0] = -0.11, 1.0, 0.11
    pos[c, c], nrm[c, c], depth[c, c, 0] = (0.0, 0.0, -2.0), (0.0, 0.0, 1.0), 2.0
    kw = dict(samples=256, radius=3.0, range_check=False, lookup="pixel", noise_size=1)
    assert fn(pos, nrm, proj, depth=depth, max_radius_px=32.0, **kw)[c, c, 0] == 1.0


def test_the_clamp_shrinks_the_kernel_rather_than_dropping_occlusion(errstate):
    # The crease of a groove seen close up: clamped to a third of its projected radius, the
    # kernel shrinks to a third of the radius, which on a wedge (self-similar) occludes alike.
    s = groove_scene(65)
    g, c = crease_buffers(s)
    proj = s.camera.projection_matrix()
    base = dict(samples=64, radius=0.9, noise_size=1, range_check=False)
    r_px = 0.9 * proj[1, 1] * 0.5 * 65 / -float(g["position"][c, 32, 2])
    clamped = ssao(g["position"], g["normal"], proj, depth=g["depth"], max_radius_px=r_px / 3, **base)
    small = ssao(g["position"], g["normal"], proj, depth=g["depth"], **{**base, "radius": 0.3})
    assert abs(float(clamped[c, 32, 0]) - float(small[c, 32, 0])) < 0.02
    for kw in (dict(max_radius_px=0.0), dict(max_radius_px=np.nan), dict(image=(1, 0, 65, 65)),
               dict(image=(0, 0, 64, 65))):
        with pytest.raises(ValueError):
            ssao(g["position"], g["normal"], proj, depth=g["depth"], **kw)


# -- closed forms -------------------------------------------------------------------------


@pytest.mark.parametrize("angle", [0, 30, 60, 75, 85])
def test_open_plane_is_unoccluded(angle, errstate):
    # Rule: nothing occludes an infinite open plane: AO >= 0.99 at every pixel seen at up to
    # 85 degrees from the normal (pixels nearer the horizon are seen more obliquely than the
    # camera tilt, so they are judged by their own viewing angle).
    s = plane_scene(angle)
    g = gbuf(s)
    ao = run_ssao(s, g)[..., 0]
    p, n = g["position"].astype(np.float64), g["normal"].astype(np.float64)
    cos_view = np.abs(np.sum(-p * n, axis=-1)) / np.maximum(np.linalg.norm(p, axis=-1), 1e-30)
    judged = np.isfinite(g["depth"][..., 0]) & (cos_view >= np.cos(np.radians(85.0)))
    assert judged.sum() > 100
    assert ao[judged].min() >= 0.99


def test_pixel_lookup_needs_the_bias_at_grazing_angles(errstate):
    # Rule (documented limitation): the LearnOpenGL pixel-centre lookup mistakes half-pixel
    # depth quantization for occlusion on oblique planes; the plane lookup removes it.
    s = plane_scene(75)
    g = gbuf(s)
    cov = np.isfinite(g["depth"][..., 0])
    pixel = run_ssao(s, g, lookup="pixel")[..., 0][cov]
    plane = run_ssao(s, g, lookup="plane")[..., 0][cov]
    # Measured at 48 x 48: 32% of the pixels dip below 0.99 with "pixel", 2.4% with "plane"
    # (only near the horizon, where pixels are seen within a few degrees of grazing).
    assert (pixel < 0.99).mean() > 3 * (plane < 0.99).mean()


def test_groove_crease_matches_the_kernels_wedge_fraction(errstate):
    # Rule: at the crease of a 90-degree groove, a kernel point is occluded exactly when it
    # lies outside the wedge |y'| <= z' (y' across the groove, z' along the bisector) -- except
    # the points that project into the crease row itself, whose buffer this test overwrote
    # with the bisector plane (so they see no occluder).  With bias 0, SSAO is that fraction
    # of each pixel's rotated kernel, pixel for pixel.
    s = groove_scene(129)
    g, c = crease_buffers(s)
    radius = 4.0
    ao = run_ssao(s, g, samples=64, radius=radius, bias=0.0)[c, 20:-20, 0]
    cols = np.arange(20, 129 - 20)
    frames = tbn_frame(np.array([[0.0, 0.0, 1.0]]), ssao_noise(4, 0)[c % 4, cols % 4])
    pts = g["position"][c, cols].astype(np.float64)[:, None, :] + np.einsum("sk,pkd->psd", ssao_kernel(64, 0),
                                                                             frames) * radius
    clip = pts @ s.camera.projection_matrix()[:3, :3].T + s.camera.projection_matrix()[:3, 3]
    row = np.floor((1.0 - clip[..., 1] / -pts[..., 2]) * 0.5 * 129).astype(int)
    local_y, local_z = pts[..., 1], pts[..., 2] - g["position"][c, cols, 2][:, None]
    predicted = 1.0 - ((np.abs(local_y) > local_z) & (row != c)).mean(axis=1)
    # Measured: most pixels exact or 1/64 off (a sample within rounding of a face), two near
    # the image edge 3/64 off; mean difference 0.006.
    np.testing.assert_allclose(ao, predicted, atol=3.5 / 64)
    assert abs(ao.mean() - predicted.mean()) < 0.01


def test_groove_crease_against_cosine_weighted_truth(errstate):
    # Rule: the cosine-weighted open fraction at a 90-degree crease is sin(45 deg) = 0.707.
    # LearnOpenGL's kernel is not cosine-weighted (its continuum limit here is ~0.52), so SSAO
    # only approximates it; measured with the defaults' bias at radius 2 (11 px), 129 x 129:
    # 0.64 (docs/ao.md).  The tolerance is that measurement plus margin.
    s = groove_scene(129)
    g, c = crease_buffers(s)
    ao = run_ssao(s, g, samples=256, radius=2.0)[c, 20:-20, 0]
    assert abs(ao.mean() - SQRT_HALF) < 0.10
    assert ao.mean() < SQRT_HALF  # SSAO over-occludes creases relative to the cosine-weighted truth


# -- degenerate inputs ---------------------------------------------------------------------


def test_empty_gbuffer_pixels_are_unoccluded(errstate):
    s = builtin_scene("teapot").with_resolution(32, 32)
    g = render_gbuffer(s, outputs=("position", "normal", "depth"))
    empty = ~np.isfinite(g["depth"][..., 0])
    assert empty.any()
    with_depth = run_ssao(s, g)
    without_depth = ssao(g["position"], g["normal"], s.camera.projection_matrix())  # normal == 0 marks empty
    np.testing.assert_array_equal(with_depth, without_depth)
    assert (with_depth[empty] == 1).all()
    z = np.zeros((4, 5, 3), np.float32)
    assert (ssao(z, z, s.camera.projection_matrix()) == 1).all()


def test_far_plane_depth_and_far_samples(errstate):
    # A wall exactly at the far plane (and samples beyond it) stays finite and open.
    s = plane_scene(0)
    s = s.with_camera(far=5.0 + 1e-6)
    g = gbuf(s)
    ao = run_ssao(s, g, radius=2.0)
    assert np.isfinite(ao).all() and ao.min() >= 0.99


@pytest.mark.parametrize("size", [(1, 1), (1, 7), (5, 1)])
def test_tiny_images_and_one_sample(size, errstate):
    s = builtin_scene("teapot").with_resolution(*size)
    g = render_gbuffer(s, outputs=("position", "normal", "depth"))
    for samples in (1, 256):
        ao = run_ssao(s, g, samples=samples, noise_size=16)
        assert ao.shape == (size[1], size[0], 1) and np.isfinite(ao).all()
        assert ((ao >= 0) & (ao <= 1)).all()


def test_zero_and_invalid_parameters_are_errors(errstate):
    s = plane_scene(0, 4)
    g = gbuf(s)
    for kw in (dict(radius=0.0), dict(radius=-1.0), dict(radius=np.inf), dict(samples=0), dict(samples=257),
               dict(bias=-0.1), dict(noise_size=0), dict(noise_size=17), dict(lookup="bilinear")):
        with pytest.raises(ValueError):
            run_ssao(s, g, **kw)
    graph = Graph("bad")
    graph.add("scene", "scene", path="builtin:teapot")
    graph.add("gb", "gbuffer", {"scene": "scene.scene"})
    graph.add("ao", "ssao", {"scene": "scene.scene", "position": "gb.position", "normal": "gb.normal"}, radius=0.0)
    graph.request("ao.ao")
    with pytest.raises(ParameterError, match="radius"):
        Executor().run(graph)


@pytest.mark.parametrize("scale", [1e-4, 1e4])
def test_scale_invariance(scale, errstate):
    # Rule: scaling the scene and radius and bias alike leaves AO unchanged (up to float32
    # rounding of the positions flipping a rare borderline sample).
    base = groove_scene(33)
    scaled = groove_scene(33, scale=scale)
    a = run_ssao(base, samples=16, radius=1.5, bias=0.02)
    b = run_ssao(scaled, samples=16, radius=1.5 * scale, bias=0.02 * scale)
    assert np.isfinite(b).all()
    assert np.abs(a - b).max() <= 1.0 / 16 + 1e-6
    assert (a != b).mean() < 0.01


def test_determinism_and_seed(errstate):
    s = builtin_scene("teapot").with_resolution(40, 32)
    g = render_gbuffer(s, outputs=("position", "normal", "depth"))
    a, b = run_ssao(s, g, seed=7), run_ssao(s, g, seed=7)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, run_ssao(s, g, seed=8))


def test_pass_in_a_graph(errstate):
    graph = Graph("ssao")
    graph.add("scene", "scene", path="builtin:teapot", width=32, height=24)
    graph.add("gb", "gbuffer", {"scene": "scene.scene"})
    graph.add("ao", "ssao", {"scene": "scene.scene", "position": "gb.position", "normal": "gb.normal",
                             "depth": "gb.depth"}, samples=8, radius=0.4)
    graph.request("ao.ao")
    r = Executor().run(graph)
    s = builtin_scene("teapot").with_resolution(32, 24)
    g = render_gbuffer(s, outputs=("position", "normal", "depth"))
    np.testing.assert_array_equal(r["ao.ao"], run_ssao(s, g, samples=8, radius=0.4))


def test_tangent_plane_prepass_kernel_matches_numpy():
    from rendergraph.render.ssao import _tangent_planes_kernel, tangent_planes

    rng = np.random.default_rng(5)
    pos = rng.normal(size=(6, 5, 3)).astype(np.float32)
    nrm = rng.normal(size=(6, 5, 3)).astype(np.float32)
    nrm[0, 0] = 0.0  # empty pixel: zero unit normal
    unit, offset = np.empty((6, 5, 3)), np.empty((6, 5))
    _tangent_planes_kernel(0, 6, pos, nrm, unit, offset)
    ref_unit, ref_offset = tangent_planes(pos, nrm)
    np.testing.assert_array_equal(unit, ref_unit)
    np.testing.assert_array_equal(offset, ref_offset)
