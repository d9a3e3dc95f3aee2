"""The ray caster (rendergraph.render.raytrace) and the ray-traced AO pass: exact reference tests,
degenerate rays, closed forms (open plane, 90-degree V-groove) and degenerate inputs."""

from __future__ import annotations

import numpy as np
import pytest
from test_ssao import SQRT_HALF, crease_buffers, gbuf, groove_scene, plane_scene

import dataclasses

from rendergraph import Executor, Graph
from rendergraph.errors import ConnectionError_, ParameterError
from rendergraph.render import raytrace
from rendergraph.render.gbuffer import render_gbuffer
from rendergraph.render.raytraced_ao import (
    ao_rays,
    ao_rays_reference,
    hammersley,
    raytraced_ao,
)
from rendergraph.scene import MeshObject, builtin_scene
from rendergraph.scene.geometry import flatten
from rendergraph.scene.primitives import plane


def random_soup(n_tri=300, seed=0):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-2, 2, (n_tri, 1, 3))
    return centres + rng.normal(scale=0.3, size=(n_tri, 3, 3))


class Soup:
    """The two attributes the ray caster reads from a SceneGeometry."""

    def __init__(self, tris):
        self.positions = tris.reshape(-1, 3)
        self.faces = np.arange(len(self.positions)).reshape(-1, 3)


def random_rays(n, seed=1, spread=3.0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-spread, spread, (n, 3)), rng.normal(size=(n, 3))


def run_rt(scene, g=None, *, face_ids=False, **kw):
    g = g if g is not None else gbuf(scene)
    fid = render_gbuffer(scene, outputs=("face_id",))["face_id"] if face_ids else None
    return raytraced_ao(g["position"], g["normal"], scene.camera.view_matrix(), scene.geometry(), depth=g["depth"],
                        face_id=fid, **kw)


# -- the ray caster --------------------------------------------------------------------------


def test_bvh_first_hit_equals_brute_force_exactly(errstate):
    # Rule: the BVH only prunes; every distance equals the brute-force Moller-Trumbore one.
    tris = random_soup()
    soup = Soup(tris)
    o, d = random_rays(2000)
    ref = raytrace.ray_triangle_reference(tris, o, d)
    np.testing.assert_array_equal(raytrace.first_hit_distance(soup, o, d), ref)
    assert 0.2 < np.isfinite(ref).mean() < 0.95
    for tmax in (0.0, 0.5, np.inf):
        np.testing.assert_array_equal(raytrace.cast_any_hit(soup, o, d, tmax), np.isfinite(ref) & (ref <= tmax))
    limits = np.random.default_rng(2).uniform(0, 3, len(o))
    np.testing.assert_array_equal(raytrace.cast_any_hit(soup, o, d, limits), ref <= limits)


def test_bvh_on_the_teapot_equals_brute_force(errstate):
    s = builtin_scene("teapot", resolution=4)
    g = s.geometry()
    o, d = random_rays(60, seed=3)
    o[:, 1] = np.abs(o[:, 1])
    np.testing.assert_array_equal(raytrace.first_hit_distance(g, o, d),
                                  raytrace.ray_triangle_reference(g.triangles(), o, d))


def test_axis_aligned_rays_and_rays_in_box_faces(errstate):
    # Rule: zero direction components never produce 0 * inf; a ray lying in the plane of an
    # axis-aligned floor still hits the wall standing on it.
    floor = np.array([[[-1, 0, -1], [1, 0, -1], [1, 0, 1]], [[-1, 0, -1], [1, 0, 1], [-1, 0, 1]]], float)
    wall = np.array([[[3, -1, -1], [3, 1, -1], [3, 1, 1]], [[3, -1, -1], [3, 1, 1], [3, -1, 1]]], float)
    soup = Soup(np.concatenate([floor, wall]))
    o = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [-5.0, 0.0, 0.5], [0.0, 0.5, 0.0], [0.0, 0.0, 0.0]])
    d = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    t = raytrace.first_hit_distance(soup, o, d)
    np.testing.assert_array_equal(t, raytrace.ray_triangle_reference(soup.positions[soup.faces], o, d))
    assert t[0] == 1.0 and t[1] == 3.0 and t[2] == 8.0 and t[3] == np.inf and t[4] == np.inf


def test_shared_edge_and_origin_on_surface(errstate):
    # Rule: a ray through the diagonal shared by two triangles hits; one starting on a triangle
    # does not hit it at t = 0 (hits need t > 0).
    quad = np.array([[[-1, -1, 0], [1, -1, 0], [1, 1, 0]], [[-1, -1, 0], [1, 1, 0], [-1, 1, 0]]], float)
    soup = Soup(quad)
    o = np.array([[0.25, 0.25, 1.0], [0.3, -0.2, 0.0]])
    d = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
    t = raytrace.first_hit_distance(soup, o, d)
    assert t[0] == 1.0 and t[1] == np.inf


def test_degenerate_geometry_and_bad_rays(errstate):
    sliver = np.array([[[0, 0, 0], [1, 1, 1], [2, 2, 2]]], float)  # zero area
    assert not raytrace.cast_any_hit(Soup(sliver), [[0.0, 1.0, 0.0]], [[1.0, -0.5, 1.0]], 10.0).any()
    empty = flatten([])
    assert raytrace.first_hit_distance(empty, [[0.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]]).tolist() == [np.inf]
    soup = Soup(random_soup(10))
    with pytest.raises(ValueError, match="zero"):
        raytrace.cast_any_hit(soup, [[0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0]], 1.0)
    with pytest.raises(ValueError, match="max_distance"):
        raytrace.cast_any_hit(soup, [[0.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]], -1.0)
    with pytest.raises(ValueError, match="engine"):
        raytrace.cast_any_hit(soup, [[0.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]], 1.0, engine="optix")


def test_embree_engine_agrees():
    pytest.importorskip("embreex")
    g = builtin_scene("teapot").geometry()
    o, d = random_rays(20000, seed=4)
    o[:, 1] = np.abs(o[:, 1])
    ours = raytrace.first_hit_distance(g, o, d)
    theirs = raytrace.first_hit_distance(g, o, d, engine="embree")
    same = np.isfinite(ours) == np.isfinite(theirs)
    assert same.mean() > 0.999  # float32 may flip a ray grazing an edge
    both = np.isfinite(ours) & np.isfinite(theirs)
    np.testing.assert_allclose(theirs[both], ours[both], rtol=1e-4, atol=1e-4)
    any_ours = raytrace.cast_any_hit(g, o, d, 0.5)
    assert (any_ours == raytrace.cast_any_hit(g, o, d, 0.5, engine="embree")).mean() > 0.999


def test_trimesh_engine_agrees():
    # trimesh's pure-numpy engine needs rtree; it is far too slow to use, but a fine witness.
    pytest.importorskip("rtree")
    import trimesh

    g = builtin_scene("teapot", resolution=4).geometry()
    mesh = trimesh.Trimesh(g.positions, g.faces, process=False)
    o, d = random_rays(200, seed=5)
    o[:, 1] = np.abs(o[:, 1])
    hit = trimesh.ray.ray_triangle.RayMeshIntersector(mesh).intersects_any(o, d)
    assert (hit == np.isfinite(raytrace.first_hit_distance(g, o, d))).mean() > 0.99


# -- ray generation ------------------------------------------------------------------------------


def test_rays_are_cosine_weighted_and_match_reference(errstate):
    rng = np.random.default_rng(0)
    n = rng.normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    n[0] = [0.0, 0.0, -1.0]  # the basis' singular direction in the naive formula
    p = rng.normal(size=(50, 3))
    shifts = rng.random((50, 2))
    o, d = ao_rays(p, n, shifts, 256, 0.01)
    o_ref, d_ref = ao_rays_reference(p, n, shifts, 256, 0.01)
    np.testing.assert_allclose(d, d_ref, atol=1e-13)
    np.testing.assert_array_equal(o, o_ref)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    cos = np.sum(d.reshape(50, 256, 3) * n[:, None], axis=-1)
    assert cos.min() >= -1e-12
    # Rule: under cosine weighting E[cos] = 2/3 and E[cos^2] = 1/2 (stratified: tight).
    np.testing.assert_allclose(cos.mean(axis=1), 2 / 3, atol=0.01)
    np.testing.assert_allclose((cos ** 2).mean(axis=1), 1 / 2, atol=0.01)
    h = hammersley(8)
    assert h[:, 0].tolist() == [(k + 0.5) / 8 for k in range(8)] and sorted(h[:, 1] * 8) == list(range(8))


# -- closed forms ----------------------------------------------------------------------------------


@pytest.mark.parametrize("face_ids", [False, True])
@pytest.mark.parametrize("angle", [0, 45, 85])
def test_open_plane_is_unoccluded(angle, face_ids, errstate):
    # Rule: no ray from an open plane meets anything: AO is exactly 1, with origins off the
    # float32 position (no face ids) or recomputed on the triangles.
    s = plane_scene(angle, 32)
    ao = run_rt(s, samples=32, radius=2.0, face_ids=face_ids)
    assert (ao == 1.0).all()


def test_groove_crease_is_sin45(errstate):
    # Rule: at the crease of a 90-degree V-groove, with the normal along the bisector, the
    # cosine-weighted visible fraction of the hemisphere is sin(45 deg) = 0.7071 for a long
    # groove and a radius much larger than the ray offset.  Tolerance: 4 standard errors of
    # K pixels x N rays, 4 sqrt(p (1 - p) / (N K)) = 0.009 at N = 1024, K = 41 (the
    # stratified estimate is far tighter), plus 0.003 (the scene-scaled offset used to add
    # +0.002; the ulp-sized one adds nothing measurable).  These points lie exactly on the
    # crease, so they take the shading-normal origin (no face ids): moved along one face's
    # geometric normal, a point on a 90-degree concave edge lands on the other face's plane
    # (docs/ao.md, "Ray origins"); the faces' own pixels are checked with face ids below.
    s = groove_scene(65)
    g, c = crease_buffers(s)
    cols = slice(12, 53)
    ao = raytraced_ao(g["position"][c:c + 1, cols], g["normal"][c:c + 1, cols], s.camera.view_matrix(),
                      s.geometry(), samples=1024, radius=4.0)[0, :, 0]
    p = SQRT_HALF
    assert abs(ao.mean() - p) < 4 * np.sqrt(p * (1 - p) / (1024 * ao.size)) + 0.003
    # Each pixel alone: 4 standard errors of N rays.
    assert np.abs(ao - p).max() < 4 * np.sqrt(p * (1 - p) / 1024)


@pytest.mark.parametrize("face_ids", [False, True])
def test_floor_beside_a_wall_is_half_occluded(face_ids, errstate):
    # Rule: from a point of a floor at distance r from an infinite perpendicular wall, with rays
    # of length R, the wall hides every cosine-weighted direction heading toward it except the
    # strip 0 < x < r / R of the projected unit disk: AO = 1/2 + (e sqrt(1 - e^2) + asin e) / pi,
    # e = r / R.  Here each face of a wide 90-degree groove is the other's wall (walls 56 high
    # and 120 long, R = 40, central columns), judged on the rows next to the crease.
    n, radius, samples = 65, 40.0, 512
    s = groove_scene(n, depth=60.0, extent=40.0, length=60.0)
    g = gbuf(s)
    fid = render_gbuffer(s, outputs=("face_id",))["face_id"] if face_ids else None
    ao = raytraced_ao(g["position"], g["normal"], s.camera.view_matrix(), s.geometry(), samples=samples,
                      radius=radius, depth=g["depth"], face_id=fid)[..., 0]
    c = n // 2
    rows, cols = np.r_[c - 2:c, c + 1:c + 3], slice(n // 2 - 10, n // 2 + 11)
    pos = g["position"][rows, cols].astype(np.float64)
    r = np.hypot(pos[..., 1], pos[..., 2] + 60.0)  # distance from the crease line (y, z) = (0, -60)
    e = r / radius
    expected = 0.5 + (e * np.sqrt(1 - e ** 2) + np.arcsin(e)) / np.pi
    got = ao[rows, cols]
    assert 0.5 < expected.min() and expected.max() < 0.6
    sigma = np.sqrt(expected * (1 - expected) / samples)
    assert np.abs(got - expected).max() < 4 * sigma.max()
    assert abs((got - expected).mean()) < 4 * sigma.max() / np.sqrt(got.size)


# -- ray origins that do not depend on the scene's extent ---------------------------------------


class Mesh:
    def __init__(self, positions, faces):
        self.positions, self.faces = positions, faces


def _points_on(tris, rng, n):
    """``n`` random points on random faces of ``(F, 3, 3)`` triangles, rounded to float32."""
    f = rng.integers(0, len(tris), n)
    u = rng.random((n, 2))
    u = np.where(u.sum(axis=1, keepdims=True) > 1, 1 - u, u)
    t = tris[f]
    p = t[:, 0] + u[:, :1] * (t[:, 1] - t[:, 0]) + u[:, 1:] * (t[:, 2] - t[:, 0])
    return f, p.astype(np.float32).astype(np.float64)


def _hemisphere_rays(normals, rng, m):
    """``m`` unit directions per normal, in its open hemisphere, down to 1e-8 from grazing."""
    d = rng.normal(size=(len(normals), m, 3))
    d -= np.sum(d * normals[:, None], axis=-1, keepdims=True) * normals[:, None]
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    lift = 10.0 ** rng.uniform(-8, 0, (len(normals), m, 1))
    return d * np.sqrt(1 - lift ** 2) + lift * normals[:, None]


@pytest.mark.parametrize("shape", ["flat fan", "sphere"])
def test_offset_origins_never_hit_their_own_surface(shape, errstate):
    # Rule: a point recomputed on its triangle and moved OFFSET_ULPS float64 ulps of its scale
    # along the geometric normal sees nothing of a flat fan of triangles around it, or of the
    # convex sphere it lies on, from any direction of that side's hemisphere -- from 1e-5 to
    # 1e5 units and far from the origin.  Control: without the offset, about half the rays
    # hit the surface they leave.
    import trimesh

    rng = np.random.default_rng(7)
    hits = misses_without = 0
    for trial in range(8):
        size = 10.0 ** rng.uniform(-5, 5)
        if shape == "sphere":
            ico = trimesh.creation.icosphere(subdivisions=3)
            positions, faces = ico.vertices * size, np.asarray(ico.faces)
        else:
            ang = np.sort(rng.uniform(0, 2 * np.pi, 6))
            rim = np.stack([np.cos(ang), np.sin(ang), np.zeros(6)], axis=1)
            positions = np.concatenate([np.zeros((1, 3)), rim]) * size
            faces = np.array([[0, 1 + k, 1 + (k + 1) % 6] for k in range(6)])
        rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        positions = positions @ rot.T + size * 10.0 ** rng.uniform(0, 4) * rng.normal(size=3)
        mesh = Mesh(positions, faces)
        fid, p = _points_on(positions[faces], rng, 300)
        sp = raytrace.surface_points(mesh, fid, p)
        side = 1.0 if shape == "sphere" else rng.choice([-1.0, 1.0])  # the sphere only from outside
        n = sp.normals * side
        d = _hemisphere_rays(n, rng, 8).reshape(-1, 3)
        for offset, count in ((raytrace.self_hit_offset(sp.scale), True), (0.0, False)):
            o = np.repeat(sp.points + np.reshape(offset, (-1, 1)) * n, 8, axis=0)
            hit = raytrace.cast_any_hit(mesh, o, d, 10.0 * size)
            if count:
                hits += int(hit.sum())
            else:
                misses_without += int(hit.sum())
    assert hits == 0
    assert misses_without > 0.3 * 8 * 300 * 8


def teapot_on_ground(half_size: float, size: int = 64):
    """The built-in teapot and camera on a ground plane ``half_size * 2`` wide instead of 16."""
    s = builtin_scene("teapot", resolution=6).with_resolution(size, size)
    return dataclasses.replace(s, objects=(s.objects[0], MeshObject("ground", *plane(2.0 * half_size),
                                                                    material_index=1)))


@pytest.mark.parametrize("face_ids", [False, True])
def test_object_ao_does_not_change_when_the_ground_grows(face_ids, errstate):
    # Rule: ray origins move off their own point by an amount derived from that point and its
    # triangle, not from the scene's extent, so the teapot and the ground around it keep their
    # AO -- contact occlusion included -- when the ground grows from 20 to 2e5 units (same
    # camera, same seed).  The scene-scaled offset (1e-4 of the diagonal) gave RMSE 0.09-0.12
    # and lost the contact shadow at 2e5.  Allowed: a ray grazing an edge may flip, so within
    # noise: RMSE <= 0.01 and every pixel within 4 standard errors.
    samples = 32
    runs = {}
    for half in (10.0, 1e5):
        s = teapot_on_ground(half)
        g = render_gbuffer(s, outputs=("position", "normal", "depth", "object_id", "face_id"))
        ao = raytraced_ao(g["position"], g["normal"], s.camera.view_matrix(), s.geometry(), samples=samples,
                          depth=g["depth"], face_id=g["face_id"] if face_ids else None)
        runs[half] = ao[..., 0], g["object_id"][..., 0]
    (a, oid_a), (b, oid_b) = runs[10.0], runs[1e5]
    for obj in (0, 1):  # the teapot, then the ground inside the small plane
        m = (oid_a == obj) & (oid_b == obj)
        assert m.sum() > 200
        d = b[m] - a[m]
        assert np.sqrt(np.mean(d ** 2)) <= 0.01
        assert np.abs(d).max() <= 4 * np.sqrt(0.25 / samples)
    contact = (oid_b == 1) & (b < 0.5)
    assert contact.sum() >= 5  # the contact occlusion under the pot is there at 2e5 units


@pytest.mark.parametrize("face_ids", [False, True])
def test_ray_starts_kernel_matches_reference(face_ids, errstate):
    # Rule: the numba kernel is the numpy twin's arithmetic (a few ulps: LLVM and numpy sum some
    # products in another order), with and without face ids, lift included (the teapot is curved).
    s = builtin_scene("teapot", resolution=4).with_resolution(48, 40)
    g = render_gbuffer(s, outputs=("position", "normal", "depth", "face_id"))
    ii, jj = np.nonzero(np.isfinite(g["depth"][..., 0]))
    fid = g["face_id"][ii, jj, 0] if face_ids else None
    args = (s.geometry(), s.camera.view_matrix(), g["position"][ii, jj], g["normal"][ii, jj], fid)
    a, b = raytrace.ray_starts(*args, bias=1e-3), raytrace.ray_starts_reference(*args, bias=1e-3)
    scale = np.abs(b.origins).max(axis=1, keepdims=True)
    np.testing.assert_allclose(a.origins, b.origins, rtol=0, atol=1e-14 * scale.max())
    np.testing.assert_allclose(a.offsets, b.offsets, rtol=1e-12)
    np.testing.assert_allclose(a.shading_normals, b.shading_normals, rtol=0, atol=1e-14)
    np.testing.assert_allclose(a.offset_normals, b.offset_normals, rtol=0, atol=1e-14)
    if face_ids:  # and the lift did move convex points off their planes (by more than the offset)
        view = s.camera.view_matrix()
        on_plane = raytrace.surface_points(s.geometry(), fid, (g["position"][ii, jj] - view[:3, 3]) @ view[:3, :3])
        height = np.sum((a.origins - on_plane.points) * a.offset_normals, axis=1)
        assert (height > 2 * a.offsets).mean() > 0.1  # the teapot (the ground is flat: no lift)


def test_face_id_must_match_the_buffers(errstate):
    s = builtin_scene("teapot", resolution=4).with_resolution(12, 10)
    g = render_gbuffer(s, outputs=("position", "normal", "depth", "face_id"))
    good = run_rt(s, g, samples=4)
    assert good.shape == (10, 12, 1)
    with pytest.raises(ConnectionError_, match="face_id must be"):
        raytraced_ao(g["position"], g["normal"], s.camera.view_matrix(), s.geometry(), face_id=g["face_id"][:5])
    bad = g["face_id"].copy()
    bad[np.isfinite(g["depth"])] = -1
    with pytest.raises(ConnectionError_, match="not a face of the scene"):
        raytraced_ao(g["position"], g["normal"], s.camera.view_matrix(), s.geometry(), depth=g["depth"], face_id=bad)
    with pytest.raises(ConnectionError_, match="not a face of the scene"):
        raytraced_ao(g["position"], g["normal"], s.camera.view_matrix(), s.geometry(), depth=g["depth"],
                     face_id=g["face_id"] + s.geometry().n_faces)


# -- degenerate inputs --------------------------------------------------------------------------


def test_empty_pixels_one_sample_tiny_images(errstate):
    s = builtin_scene("teapot").with_resolution(24, 20)
    g = gbuf(s)
    empty = ~np.isfinite(g["depth"][..., 0])
    ao = run_rt(s, g, samples=1)
    assert (ao[empty] == 1).all() and np.isin(ao, [0.0, 1.0]).all()
    z = np.zeros((3, 2, 3), np.float32)
    assert (raytraced_ao(z, z, s.camera.view_matrix(), s.geometry()) == 1).all()
    for size in [(1, 1), (3, 1)]:
        t = builtin_scene("teapot").with_resolution(*size)
        out = run_rt(t, samples=4)
        assert out.shape == (size[1], size[0], 1) and np.isfinite(out).all()


def test_parameter_errors(errstate):
    s = plane_scene(0, 4)
    for kw in (dict(radius=0.0), dict(radius=np.nan), dict(samples=0), dict(samples=5000), dict(bias=-1.0)):
        with pytest.raises(ValueError):
            run_rt(s, **kw)


@pytest.mark.parametrize("face_ids", [False, True])
@pytest.mark.parametrize("scale", [1e-4, 1e4])
def test_scale_invariance(scale, face_ids, errstate):
    # Rule: scaling the scene and radius alike gives the same AO (rays are the same rays,
    # scaled; float32 positions may flip a ray grazing an edge).
    a = run_rt(groove_scene(17), samples=64, radius=1.5, face_ids=face_ids)
    b = run_rt(groove_scene(17, scale=scale), samples=64, radius=1.5 * scale, face_ids=face_ids)
    assert np.isfinite(b).all() and np.abs(a - b).max() <= 2 / 64 and (a != b).mean() < 0.05
    assert a.min() < 0.8  # the groove is occluded somewhere


def test_determinism_and_seed(errstate):
    s = builtin_scene("teapot").with_resolution(24, 20)
    g = gbuf(s)
    a = run_rt(s, g, samples=16, seed=3)
    np.testing.assert_array_equal(a, run_rt(s, g, samples=16, seed=3))
    assert not np.array_equal(a, run_rt(s, g, samples=16, seed=4))


def _graph(pass_name, **params):
    graph = Graph(pass_name)
    graph.add("scene", "scene", path="builtin:teapot", width=24, height=20)
    graph.add("gb", "gbuffer", {"scene": "scene.scene"})
    graph.add("ao", pass_name, {"scene": "scene.scene", "position": "gb.position", "normal": "gb.normal",
                                "depth": "gb.depth"}, **params)
    graph.request("ao.ao")
    return graph


def test_swaps_with_ssao_in_a_graph(errstate):
    # Rule: same inputs and output; the shared parameters mean the same in both.
    shared = dict(samples=16, radius=0.5, bias=0.0, seed=2)
    ex = Executor()
    rt = ex.run(_graph("raytraced_ao", **shared))["ao.ao"]
    ss = ex.run(_graph("ssao", **shared))["ao.ao"]
    assert rt.shape == ss.shape == (20, 24, 1) and rt.dtype == ss.dtype == np.float32
    s = builtin_scene("teapot").with_resolution(24, 20)
    g = render_gbuffer(s, outputs=("position", "normal", "depth"))
    np.testing.assert_array_equal(rt, run_rt(s, g, **shared))
    with pytest.raises(ParameterError, match="noise_size"):
        ex.run(_graph("raytraced_ao", noise_size=4))
    with pytest.raises(ParameterError, match="radius"):
        ex.run(_graph("raytraced_ao", radius=0.0))


def coarse_ball(light=None, size: int = 96):
    """An 80-triangle icosphere with radial (smooth) vertex normals, alone, seen from +z."""
    import trimesh

    from rendergraph.scene import Camera, Light, Material, Scene

    ico = trimesh.creation.icosphere(subdivisions=1)
    normals = ico.vertices / np.linalg.norm(ico.vertices, axis=1, keepdims=True)
    ball = MeshObject.from_arrays("ball", ico.vertices, np.asarray(ico.faces), normals)
    cam = Camera(position=(0.0, 0.0, 4.0), target=(0.0, 0.0, 0.0), fov_y_deg=40.0, near=0.5, far=10.0,
                 width=size, height=size)
    lights = (light,) if light is not None else (Light("ambient"),)
    return Scene(cam, lights, (ball,), (Material("m"),))


def test_a_convex_ball_is_unoccluded(errstate):
    # Rule: nothing occludes a convex object's surface, so AO is exactly 1 everywhere.  The
    # hemisphere is the smooth shading normal's; on flat triangles part of it dips below the
    # triangle's plane, and rays from the flat triangle would meet it (or its neighbour): the
    # terminator lift puts the origin on the smooth surface first (docs/ao.md, "Which normal").
    # Control: from the float32 position (no face ids, no lift) AO dips below 1.
    s = coarse_ball()
    g = render_gbuffer(s, outputs=("position", "normal", "depth", "face_id"))
    kw = dict(samples=64, radius=1.0, depth=g["depth"])
    lifted = raytraced_ao(g["position"], g["normal"], s.camera.view_matrix(), s.geometry(), face_id=g["face_id"], **kw)
    flat = raytraced_ao(g["position"], g["normal"], s.camera.view_matrix(), s.geometry(), **kw)
    covered = np.isfinite(g["depth"][..., 0])
    assert covered.sum() > 1500
    assert (lifted == 1.0).all()
    assert flat[covered].min() < 1.0
