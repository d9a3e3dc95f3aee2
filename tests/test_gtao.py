"""GTAO (rendergraph.render.gtao and the ``gtao`` pass): helpers, the numba kernel against the float64
reference, closed forms (open planes, 90-degree groove, orthographic cameras), rules between knobs,
degenerate inputs, and agreement with ray tracing on the teapot.

The scenes are built here from the scene API (tests/scenes.py's wall, and a floor and a groove
like test_ssao.py's) so this file does not depend on another test module.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from rendergraph import Executor, Graph
from rendergraph.errors import ParameterError
from rendergraph.render import gtao as G
from rendergraph.render.blur import blur
from rendergraph.render.gbuffer import render_gbuffer
from rendergraph.render.gtao import gtao, gtao_reference
from rendergraph.render.metrics import rmse
from rendergraph.render.raytraced_ao import raytraced_ao
from rendergraph.render.ssao import ssao
from rendergraph.render.transforms import orthographic
from rendergraph.scene import Camera, Material, MeshObject, Scene, builtin_scene
from rendergraph.scene.primitives import plane
from scenes import wall_scene

SQRT_HALF = float(np.sqrt(0.5))
# Many slices and steps: the method's converged value, for the closed forms.
FINE = dict(slices=16, steps=32, thickness=1.0)


def floor_scene(angle_deg: float, n: int = 48, *, scale: float = 1.0) -> Scene:
    """A 400 x 400 floor (y = 0, facing +y, 40 x 40 quads) seen from 5 units away, the view axis at
    ``angle_deg`` from its normal; the far edge is inside the image from about 75 degrees on."""
    m = plane(400.0, 40)
    obj = MeshObject.from_arrays("floor", m.positions * scale, m.faces, m.normals)
    t = np.radians(angle_deg)
    eye = np.array([0.0, 5.0 * np.cos(t), 5.0 * np.sin(t)]) * scale
    up = np.array([0.0, 0.0, -1.0]) if angle_deg == 0 else np.array([0.0, 1.0, 0.0])
    cam = Camera(position=eye, target=np.zeros(3), up=up, fov_y_deg=40.0, near=0.01 * scale, far=1000.0 * scale,
                 width=n, height=n)
    return Scene(camera=cam, objects=(obj,), materials=(Material("m"),))


def groove_scene(n: int = 65, *, scale: float = 1.0) -> Scene:
    """A 90-degree V-groove opening toward a camera at the origin looking down -z: the crease
    along x at ``(y, z) = (0, -10)``, faces rising at 45 degrees to ``|y| = 4``, 100 long.  With
    ``n`` odd, row ``n // 2`` has its pixel centres on the crease.  Everything scales by ``scale``."""
    a = np.array([[-50, 0, -10], [50, 0, -10], [50, 4, -6], [-50, 4, -6]]) * scale
    b = np.array([[-50, 0, -10], [50, 0, -10], [50, -4, -6], [-50, -4, -6]]) * scale
    fa = MeshObject.from_arrays("upper", a, [[0, 1, 2], [0, 2, 3]], np.tile([0.0, -SQRT_HALF, SQRT_HALF], (4, 1)))
    fb = MeshObject.from_arrays("lower", b, [[0, 2, 1], [0, 3, 2]], np.tile([0.0, SQRT_HALF, SQRT_HALF], (4, 1)))
    cam = Camera(position=np.zeros(3), target=np.array([0.0, 0.0, -1.0]), fov_y_deg=60.0, near=0.1 * scale,
                 far=100.0 * scale, width=n, height=n)
    return Scene(camera=cam, objects=(fa, fb), materials=(Material("m"),))


def gbuf(scene: Scene) -> dict[str, np.ndarray]:
    return render_gbuffer(scene, outputs=("position", "normal", "depth", "mask"), cull="none")


def crease_buffers(scene: Scene) -> tuple[dict[str, np.ndarray], int]:
    """The groove's G-buffer with the crease row set to the exact crease points and the bisector
    normal (the rasterizer gives that row one face's normal)."""
    g = {k: v.copy() for k, v in gbuf(scene).items()}
    c = scene.camera.height // 2
    z = g["position"][c, :, 2].mean()
    g["position"][c, :, 1] = 0.0
    g["position"][c, :, 2] = z
    g["normal"][c] = [0.0, 0.0, 1.0]
    return g, c


def run(scene: Scene, g=None, fn=gtao, **kw) -> np.ndarray:
    g = g if g is not None else gbuf(scene)
    return fn(g["position"], g["normal"], scene.camera.projection_matrix(), depth=g["depth"], **kw)


def ortho_buffers(h: int, w: int, half: float, surface) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hand-built orthographic G-buffer: ``surface(x, y) -> (z, normal)`` sampled at the pixel centres
    of the box ``[-half, half]^2``; returns position, normal and projection."""
    x = -half + (np.arange(w) + 0.5) * (2 * half / w)
    y = half - (np.arange(h) + 0.5) * (2 * half / h)
    xx, yy = np.meshgrid(x, y)
    z, n = surface(xx, yy)
    pos = np.stack([xx, yy, z], axis=-1).astype(np.float32)
    return pos, n.astype(np.float32), orthographic(-half, half, -half, half, 0.1, 100.0)


def ortho_groove(xx, yy):
    z = -10.0 + np.abs(yy)
    n = np.zeros(xx.shape + (3,))
    n[..., 1] = -np.sign(yy) * SQRT_HALF
    n[..., 2] = np.where(yy == 0, 1.0, SQRT_HALF)  # the crease row: the bisector
    return z, n


# -- helpers --------------------------------------------------------------------------------------


@njit
def _acos_many(x, out):  # the kernel's scalar acos, applied elementwise
    for k in range(x.shape[0]):
        out[k] = G._acos(x[k])


def test_polynomial_acos(errstate):
    # Rule: A&S 4.4.46 is within 2e-8 rad of arccos on [-1, 1] as printed (10-digit coefficients:
    # measured 2.18e-8, at x = 0, where a_0 = 1.5707963050 stands for pi/2), exact at +-1, and the
    # kernel's scalar version rounds exactly like the numpy one.
    x = np.concatenate([np.linspace(-1.0, 1.0, 200001), [-1.0, -0.0, 0.0, 1.0]])
    ref = G.acos_reference(x)
    assert np.abs(ref - np.arccos(x)).max() < 2.2e-8
    assert ref[-1] == pytest.approx(0.0, abs=1e-9) and ref[-4] == pytest.approx(np.pi, abs=2e-8)
    out = np.empty_like(x)
    _acos_many(x, out)
    np.testing.assert_array_equal(out, ref)


@pytest.mark.parametrize("n", [1, 3, 4, 16])
def test_noise_tile_is_stratified_and_seeded(n, errstate):
    # Rule: each channel takes every value (k + 0.5) / n^2 (plus one offset per channel, mod 1)
    # exactly once over the tile, so a width-n box blur averages n^2 evenly spaced rotations.
    t = G.noise_tile(n, seed=3)
    assert t.shape == (n, n, 2) and (t >= 0).all() and (t < 1).all()
    for ch in range(2):
        v = np.sort(np.mod(t[..., ch].ravel() - t[..., ch].min(), 1.0))
        np.testing.assert_allclose(np.diff(v), 1.0 / (n * n), atol=1e-12)
    np.testing.assert_array_equal(t, G.noise_tile(n, seed=3))
    assert not np.array_equal(t, G.noise_tile(n, seed=4))
    with pytest.raises(ValueError, match="noise_size"):
        G.noise_tile(0, 0)


def test_slice_tables(errstate):
    # Rule: unit directions over [0, pi); step positions in (0, 1], increasing, the last >= ((T-1)/T)^2.
    d, sp = G.slice_tables(3, 5, 4, seed=1)
    assert d.shape == (4, 4, 3, 2) and sp.shape == (4, 4, 3, 5)
    np.testing.assert_allclose(np.hypot(d[..., 0], d[..., 1]), 1.0, atol=1e-15)
    assert (d[..., 1] >= 0).all()  # phi in [0, pi): sin >= 0
    assert (sp > 0).all() and (sp <= 1).all() and (np.diff(sp, axis=-1) > 0).all()
    assert (sp[..., -1] >= (4 / 5) ** 2).all()


def test_tangent_planes_kernel_matches_numpy(errstate):
    rng = np.random.default_rng(5)
    pos = rng.normal(size=(6, 5, 3)).astype(np.float32)
    nrm = rng.normal(size=(6, 5, 3)).astype(np.float32)
    nrm[0, 0] = 0.0  # no normal
    cov = rng.random((6, 5)) < 0.8
    planes = np.empty((6, 5, 4))
    G._tangent_planes_kernel(0, 6, pos, nrm, cov, planes)
    ref = G.tangent_planes(pos, nrm, cov)
    np.testing.assert_array_equal(planes, ref)
    assert (ref[~cov] == 0).all() and (ref[0, 0] == 0).all()
    np.testing.assert_allclose(np.linalg.norm(ref[cov & np.any(nrm != 0, -1)][:, :3], axis=-1), 1.0, atol=1e-15)


# -- kernel == reference --------------------------------------------------------------------------


@pytest.mark.parametrize("kw", [
    dict(),
    dict(slices=3, steps=5, radius=0.6, falloff=0.2, thickness=2.0, noise_size=3, seed=5),
    dict(slices=2, steps=7, radius=1.5, falloff=1.0, thickness=0.5, noise_size=1, seed=2),
])
def test_kernel_matches_reference_on_teapot(kw, errstate):
    # Rule: the kernel and the float64 reference make the same decisions with the same rounding:
    # identical float32 output (stated tolerance: exact).
    s = builtin_scene("teapot").with_resolution(48, 40)
    g = gbuf(s)
    out, ref = run(s, g, **kw), run(s, g, fn=gtao_reference, **kw)
    np.testing.assert_array_equal(out, ref)
    cov = np.isfinite(g["depth"][..., 0])
    assert out[cov].min() < 0.8 and (out[~cov] == 1).all()  # something is occluded; background is open


@pytest.mark.parametrize("ortho", [False, True])
def test_kernel_matches_reference_on_hand_built_buffers(ortho, errstate):
    # An 8 x 8 bumpy height field, with a hole, seen by either camera: exact agreement.
    rng = np.random.default_rng(11)
    if ortho:
        pos, nrm, proj = ortho_buffers(8, 8, 1.0, lambda x, y: (-3.0 + 0.8 * np.sin(4 * x) * np.cos(3 * y),
                                                                  np.stack([-3.2 * np.cos(4 * x) * np.cos(3 * y),
                                                                            2.4 * np.sin(4 * x) * np.sin(3 * y),
                                                                            np.ones_like(x)], -1)))
    else:
        s = wall_scene(8, 8, z=-3.0)
        g = gbuf(s)
        pos, proj = g["position"].copy(), s.camera.projection_matrix()
        pos[..., 2] += (0.2 * rng.standard_normal((8, 8))).astype(np.float32)
        nrm = np.concatenate([0.3 * rng.standard_normal((8, 8, 2)), np.ones((8, 8, 1))], -1)
    nrm = (nrm / np.linalg.norm(nrm, axis=-1, keepdims=True)).astype(np.float32)
    depth = (-pos[..., 2:]).astype(np.float32)
    depth[3:5, 3:5] = np.inf
    for kw in (dict(slices=4, steps=6, radius=1.0), dict(slices=2, steps=3, radius=0.8, falloff=0.5, thickness=2.0)):
        out = gtao(pos, nrm, proj, depth=depth, **kw)
        np.testing.assert_array_equal(out, gtao_reference(pos, nrm, proj, depth=depth, **kw))
        assert out.min() < 0.95 and (out[3:5, 3:5] == 1).all()


@pytest.mark.parametrize("fn", [gtao, gtao_reference])
@pytest.mark.parametrize("window", [(0, 0, 48, 40), (13, 9, 21, 17), (0, 22, 30, 18), (47, 39, 1, 1)])
def test_a_window_is_the_crop_of_the_whole_image_away_from_its_inner_edges(fn, window, errstate):
    # Rule: with image=(x0, y0, W, H), a pixel farther than max_offset_px(max_radius_px) from
    # every window edge that lies inside the image is computed as in the whole image (noise,
    # projection and the off-screen test are the image's); the clamp bites here (3.5 px
    # against ~10 projected at radius 1.5), so samples reach max_offset_px.
    s = builtin_scene("teapot").with_resolution(48, 40)
    g = gbuf(s)
    kw = dict(slices=2, steps=4, radius=1.5, noise_size=4, seed=3, max_radius_px=3.5)
    whole = fn(g["position"], g["normal"], s.camera.projection_matrix(), depth=g["depth"], **kw)
    assert not np.array_equal(whole, fn(g["position"], g["normal"], s.camera.projection_matrix(), depth=g["depth"],
                                        **{**kw, "max_radius_px": np.inf}))
    x0, y0, w, h = window
    crop = {k: v[y0:y0 + h, x0:x0 + w] for k, v in g.items()}
    part = fn(crop["position"], crop["normal"], s.camera.projection_matrix(), depth=crop["depth"],
              image=(x0, y0, 48, 40), **kw)
    r = G.max_offset_px(3.5)
    top, left = (r if y0 > 0 else 0), (r if x0 > 0 else 0)
    bottom, right = h - (r if y0 + h < 40 else 0), w - (r if x0 + w < 48 else 0)
    assert part.shape == (h, w, 1) and np.isfinite(part).all()
    np.testing.assert_array_equal(part[top:bottom, left:right],
                                  whole[y0 + top:y0 + bottom, x0 + left:x0 + right])


def test_window_and_clamp_errors(errstate):
    s = builtin_scene("teapot").with_resolution(8, 6)
    g = gbuf(s)
    proj = s.camera.projection_matrix()
    for kw in (dict(max_radius_px=0.0), dict(max_radius_px=-1.0), dict(max_radius_px=np.nan),
               dict(image=(1, 0, 8, 6)), dict(image=(0, 0, 7, 6)), dict(image=(-1, 0, 8, 6))):
        with pytest.raises(ValueError):
            gtao(g["position"], g["normal"], proj, **kw)


# -- closed forms -----------------------------------------------------------------------------------


@pytest.mark.parametrize("angle", [0, 30, 60, 75, 85, 89])
def test_open_plane_is_unoccluded(angle, errstate):
    # Rule: nothing occludes an open plane, at any pixel (the horizon rows seen within a degree of
    # grazing and the image border included): AO = 1 within 1e-3.  Measured: exactly 1.0 at every
    # covered pixel, with both implementations, because each sample is rebuilt on its pixel's
    # tangent plane inside the slice plane, and the estimate is visible / open arc.
    s = floor_scene(angle)
    g = gbuf(s)
    cov = np.isfinite(g["depth"][..., 0])
    assert cov.sum() > 1000
    for kw in (dict(), dict(slices=4, steps=8, falloff=0.3, thickness=1.0)):
        assert run(s, g, **kw)[..., 0][cov].min() >= 1 - 1e-3
        assert run(s, g, fn=gtao_reference, **kw)[..., 0][cov].min() >= 1 - 1e-3


def test_wall_facing_the_camera_is_unoccluded(errstate):
    s = wall_scene(16, 12, z=-5.0, fov=90.0)
    assert run(s, slices=3, steps=8, radius=2.0).min() >= 1 - 1e-3


def test_groove_crease_is_sin45(errstate):
    # Rule: at the crease of a 90-degree V-groove, with the normal along the bisector, the
    # cosine-weighted open fraction is the area of the ellipse 2x^2 + y^2 <= 1 over the unit disk
    # (Malley), 1/sqrt(2) = sin 45 deg = 0.70711.  GTAO's slice integral is exact here: in the slice
    # at azimuth psi from the crease both horizons are at h with sin^2 h = 1 / (1 + sin^2 psi), the
    # visible arc is sin^2 h, and (1/pi) int_0^pi dpsi / (1 + sin^2 psi) = 1/sqrt(2).  With 16
    # slices the psi quadrature is exact to 1e-5 (measured 0.70711 +- 1.3e-5 over 41 crease
    # pixels); raytraced_ao on the same buffers gives 0.709 (its ray offset widens the wedge).
    s = groove_scene(65)
    g, c = crease_buffers(s)
    for fn in (gtao, gtao_reference):
        for radius in (2.0, 4.0):
            ao = run(s, g, fn=fn, radius=radius, **FINE)[c, 12:53, 0]
            assert np.abs(ao - SQRT_HALF).max() < 1e-4
    rt = raytraced_ao(g["position"][c:c + 1, 12:53], g["normal"][c:c + 1, 12:53], s.camera.view_matrix(),
                      s.geometry(), samples=1024, radius=4.0)[0, :, 0]
    assert abs(rt.mean() - run(s, g, radius=4.0, **FINE)[c, 12:53, 0].mean()) < 0.005


def _wedge_face_truth(p: np.ndarray, n: np.ndarray, radius: float, k: int = 400) -> float:
    """Cosine-weighted open fraction at ``p`` (on one face of groove_scene, normal ``n``) with rays
    of length ``radius``: a k x k stratified Malley set of directions intersected exactly with
    the other face (finite: ``0 <= |y| <= 4``, ``|x| <= 50``)."""
    u = (np.arange(k) + 0.5) / k
    uu, vv = np.meshgrid(u, u)
    r, phi = np.sqrt(uu).ravel(), 2 * np.pi * vv.ravel()
    t = np.cross(n, [1.0, 0.0, 0.0])
    t /= np.linalg.norm(t)
    b = np.cross(n, t)
    d = (r * np.cos(phi))[:, None] * t + (r * np.sin(phi))[:, None] * b + np.sqrt(1 - r * r)[:, None] * n
    side = -1.0 if p[1] > 0 else 1.0  # the other face is at side * y >= 0, facing +-y and +z
    fn = np.array([0.0, -side * SQRT_HALF, SQRT_HALF])
    den = d @ fn
    ok = den < 0
    tt = (fn @ (np.array([0.0, 0.0, -10.0]) - p)) / np.where(ok, den, -1.0)
    x = p + tt[:, None] * d
    hit = ok & (tt > 0) & (tt <= radius) & (side * x[:, 1] >= 0) & (side * x[:, 1] <= 4) & (np.abs(x[:, 0]) <= 50)
    return 1.0 - hit.mean()


@pytest.mark.parametrize("radius", [1.0, 2.0, 4.0])
def test_groove_faces_match_the_exact_integral(radius, errstate):
    # Rule: on a face of the groove, the other face is the only occluder and it is fully visible,
    # so the converged GTAO equals the exact ray-length-limited integral, up to the discrete steps
    # missing the last bit of the other face inside the radius (which only ever brightens).
    # Measured, rows 16..48 of the centre column: GTAO - exact in [0.0000, +0.0086]; points
    # farther than the radius from the other face are exactly 1 in both.
    s = groove_scene(65)
    g = gbuf(s)
    ao = run(s, g, radius=radius, **FINE)[..., 0]
    for i in [i for i in range(16, 50, 2) if i != 32]:
        p = g["position"][i, 32].astype(np.float64)
        n = g["normal"][i, 32].astype(np.float64)
        truth = _wedge_face_truth(p, n / np.linalg.norm(n), radius)
        assert -1e-3 <= ao[i, 32] - truth <= 0.012, (i, ao[i, 32], truth)
        if truth == 1.0:
            assert ao[i, 32] == 1.0


def test_orthographic_camera(errstate):
    # Rule: the same closed forms hold for an orthographic camera (V = +z everywhere): an open
    # tilted plane is 1; the crease of a 90-degree groove is 1/sqrt(2).
    pos, nrm, proj = ortho_buffers(33, 33, 4.0, lambda x, y: (-5.0 + 0.7 * x, np.stack(
        [np.full_like(x, -0.7), np.zeros_like(x), np.ones_like(x)], -1) / np.sqrt(1.49)))
    assert gtao(pos, nrm, proj, slices=4, steps=8, radius=2.0).min() >= 1 - 1e-3
    pos, nrm, proj = ortho_buffers(33, 33, 4.0, ortho_groove)
    for fn in (gtao, gtao_reference):
        ao = fn(pos, nrm, proj, radius=2.0, **FINE)
        assert np.abs(ao[16, 8:25, 0] - SQRT_HALF).max() < 1e-4
    np.testing.assert_array_equal(gtao(pos, nrm, proj, radius=2.0), gtao_reference(pos, nrm, proj, radius=2.0))


# -- rules between knobs ------------------------------------------------------------------------------


def test_thickness_and_falloff_are_monotone(errstate):
    # Rule: a larger thickness only shortens the distance an occluder is judged at (D^2 = d^2 +
    # (1/thickness^2 - 1) (d.V)^2), so AO never rises with it; a larger falloff only lowers the
    # weights, so AO never falls with it.  Same samples (same seed), pixel for pixel.
    s = builtin_scene("teapot").with_resolution(40, 32)
    g = gbuf(s)
    a = [run(s, g, thickness=t) for t in (0.5, 1.0, 2.0, 4.0)]
    assert all((hi <= lo + 1e-6).all() for lo, hi in zip(a, a[1:]))
    assert (a[-1] < a[0] - 0.05).any()
    b = [run(s, g, falloff=f) for f in (0.0, 0.3, 1.0)]
    assert all((hi >= lo - 1e-6).all() for lo, hi in zip(b, b[1:]))


def test_occluders_beyond_the_radius_do_not_count(errstate):
    # Rule: at the crease the nearest points of the faces are right there, but a face point at
    # distance s from the crease row's pixel only counts if s < radius; with a radius smaller
    # than the first sample's reach (1.3 px = 0.23 units here), nothing is found: AO = 1.
    s = groove_scene(65)
    g, c = crease_buffers(s)
    assert (run(s, g, radius=0.05, **FINE)[c, 12:53, 0] == 1).all()


# -- degenerate inputs -------------------------------------------------------------------------------


def test_empty_pixels_are_unoccluded_and_do_not_occlude(errstate):
    s = builtin_scene("teapot").with_resolution(32, 32)
    g = gbuf(s)
    empty = ~np.isfinite(g["depth"][..., 0])
    assert empty.any()
    with_depth = run(s, g)
    without = gtao(g["position"], g["normal"], s.camera.projection_matrix())  # normal == 0 marks empty
    np.testing.assert_array_equal(with_depth, without)
    assert (with_depth[empty] == 1).all()
    z = np.zeros((4, 5, 3), np.float32)
    assert (gtao(z, z, s.camera.projection_matrix()) == 1).all()
    # The groove with its faces emptied (depth +inf) leaves the crease row with no occluders.
    gs = groove_scene(33)
    gg, c = crease_buffers(gs)
    gg["depth"][:c] = np.inf
    gg["depth"][c + 1:] = np.inf
    assert (run(gs, gg, **FINE)[c] == 1).all()


def test_off_screen_samples_do_not_occlude(errstate):
    # Rule: samples off screen are unknown and leave the horizon alone.  A one-row image of the
    # crease: every occluder is above or below the image, so AO = 1 exactly (the ground truth
    # there is 1/sqrt(2): this is the documented screen-space limitation, not a closed form).
    s = groove_scene(65)
    g, c = crease_buffers(s)
    row = {k: v[c:c + 1] for k, v in g.items()}
    proj = s.camera.projection_matrix().copy()
    proj[1, 1] *= 65.0  # the same row's footprint, one pixel tall: 65 times the vertical zoom
    ao = gtao(row["position"], row["normal"], proj, depth=row["depth"], radius=2.0, **FINE)
    assert (ao == 1).all()


@pytest.mark.parametrize("size", [(1, 1), (1, 7), (5, 1)])
def test_tiny_images(size, errstate):
    s = builtin_scene("teapot").with_resolution(*size)
    g = gbuf(s)
    for kw in (dict(), dict(slices=64, steps=1, noise_size=16), dict(slices=1, steps=256)):
        for fn in (gtao, gtao_reference):
            ao = run(s, g, fn=fn, **kw)
            assert ao.shape == (size[1], size[0], 1) and ao.dtype == np.float32
            assert np.isfinite(ao).all() and ((ao >= 0) & (ao <= 1)).all()


def test_inconsistent_buffers_stay_finite(errstate):
    # Covered pixels with a zero normal, behind the eye (z >= 0), or exactly at the eye: all 1,
    # no floating-point warning (errstate raises), same in both implementations.
    s = wall_scene(6, 5, z=-2.0)
    g = gbuf(s)
    pos, nrm, depth = g["position"].copy(), g["normal"].copy(), g["depth"].copy()
    nrm[1, 1] = 0.0
    pos[2, 2, 2] = 0.5
    pos[3, 3] = 0.0
    for fn in (gtao, gtao_reference):
        ao = fn(pos, nrm, s.camera.projection_matrix(), depth=depth, slices=4, steps=4, radius=3.0)
        assert np.isfinite(ao).all() and (ao[1, 1] == 1) and (ao[2, 2] == 1) and (ao[3, 3] == 1)


@pytest.mark.parametrize("scale", [1e-4, 1e4])
def test_scale_invariance(scale, errstate):
    # Rule: scaling the scene and the radius alike leaves AO unchanged (float32 rounding of the
    # scaled positions: measured max difference 5e-7).
    a = run(groove_scene(33), radius=1.5)
    b = run(groove_scene(33, scale=scale), radius=1.5 * scale)
    assert np.isfinite(b).all() and np.abs(a - b).max() < 1e-5
    assert a.min() < 0.5  # the groove is occluded somewhere
    c = run(groove_scene(33), radius=1.5, slices=3, falloff=0.3)
    d = run(groove_scene(33, scale=scale), radius=1.5 * scale, slices=3, falloff=0.3)
    assert np.abs(c - d).max() < 1e-5


def test_parameter_errors(errstate):
    s = floor_scene(0, 4)
    g = gbuf(s)
    for kw in (dict(radius=0.0), dict(radius=-1.0), dict(radius=np.inf), dict(slices=0), dict(slices=65),
               dict(steps=0), dict(steps=257), dict(falloff=-0.1), dict(falloff=1.5), dict(thickness=0.0),
               dict(thickness=np.inf), dict(noise_size=0), dict(noise_size=17)):
        with pytest.raises(ValueError):
            run(s, g, **kw)
    with pytest.raises(ValueError, match="perspective or orthographic"):
        gtao(g["position"], g["normal"], np.eye(4) + np.eye(4)[::-1] * 0.1)
    with pytest.raises(ValueError, match="both be"):
        gtao(g["position"], g["normal"][:, :2], s.camera.projection_matrix())
    with pytest.raises(ValueError, match="depth"):
        gtao(g["position"], g["normal"], s.camera.projection_matrix(), depth=g["depth"][:2])


def test_determinism_and_seed(errstate):
    s = builtin_scene("teapot").with_resolution(40, 32)
    g = gbuf(s)
    a = run(s, g, seed=7)
    np.testing.assert_array_equal(a, run(s, g, seed=7))
    assert not np.array_equal(a, run(s, g, seed=8))


# -- the pass -----------------------------------------------------------------------------------------


def _graph(pass_name: str, **params) -> Graph:
    graph = Graph(pass_name)
    graph.add("scene", "scene", path="builtin:teapot", width=32, height=24)
    graph.add("gb", "gbuffer", {"scene": "scene.scene"})
    graph.add("ao", pass_name, {"scene": "scene.scene", "position": "gb.position", "normal": "gb.normal",
                                "depth": "gb.depth"}, **params)
    graph.request("ao.ao")
    return graph


def test_pass_swaps_with_ssao_in_a_graph(errstate):
    # Rule: same inputs and output as ssao: the same graph runs with either pass name.
    ex = Executor()
    ours = ex.run(_graph("gtao"))["ao.ao"]
    theirs = ex.run(_graph("ssao"))["ao.ao"]
    assert ours.shape == theirs.shape == (24, 32, 1) and ours.dtype == theirs.dtype == np.float32
    s = builtin_scene("teapot").with_resolution(32, 24)
    g = render_gbuffer(s, outputs=("position", "normal", "depth"))
    np.testing.assert_array_equal(ours, run(s, g))
    np.testing.assert_array_equal(ex.run(_graph("gtao", slices=3, steps=2, radius=0.4, thickness=1.0))["ao.ao"],
                                  run(s, g, slices=3, steps=2, radius=0.4, thickness=1.0))
    with pytest.raises(ParameterError, match="radius"):
        ex.run(_graph("gtao", radius=0.0))
    with pytest.raises(ParameterError, match="samples"):
        ex.run(_graph("gtao", samples=16))


def test_defaults_beat_ssao_against_ray_tracing():
    # Rule (regression): with the pass defaults and the default blur, GTAO tracks the 256-ray
    # reference far better than 16-sample SSAO.  Teapot at 128 x 128, measured: GTAO 0.040,
    # SSAO 0.100 RMSE over covered pixels (at 512 x 512 see benchmarks/gtao_study.py).
    from rendergraph.passes.gtao import GTAOPass

    s = builtin_scene("teapot").with_resolution(128, 128)
    g = gbuf(s)
    ref = raytraced_ao(g["position"], g["normal"], s.camera.view_matrix(), s.geometry(), samples=256,
                       depth=g["depth"])
    p = GTAOPass.Params()
    ours = run(s, g, slices=p.slices, steps=p.steps, radius=p.radius, falloff=p.falloff, thickness=p.thickness,
               noise_size=p.noise_size, seed=p.seed)

    def blurred(ao):
        return blur(ao, mode="box", size=4, position=g["position"], normal=g["normal"], depth=g["depth"])

    mask = g["mask"][..., 0] > 0
    e_gtao = rmse(blurred(ours), ref, mask)
    e_ssao = rmse(blurred(run(s, g, fn=ssao)), ref, mask)
    assert e_gtao < 0.05 and e_gtao < 0.5 * e_ssao
