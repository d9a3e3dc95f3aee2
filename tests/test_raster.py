"""Behaviour of ``rendergraph.render.raster``: coverage, fill rule, clipping, depth, interpolation.

The reference for "which triangle is seen at this pixel, and how far" is ray casting at
pixel centres with a vectorized Möller-Trumbore in float64 (written here, independent of
the rasterizer; trimesh's intersector needs ``rtree``, which is optional).  Rays start on
the near plane and end on the far plane, which is exactly what clipping keeps.  The
rasterizer snaps vertices to a 1/4096-pixel grid, so only pixels whose face is the same
for rays through points 2e-3 px around the centre, and whose nearest two hits are not
near-ties, are compared.

Every test runs with RuntimeWarning as an error (pyproject); those that go through the
numpy clipper also under ``np.errstate(all="raise")``.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from rendergraph.errors import ParameterError, RenderGraphError
from rendergraph.render.raster import Fragments, interpolate, kernels, rasterize, rasterize_depth
from rendergraph.render.transforms import (
    look_at,
    orthographic,
    perspective,
    transform_points,
)

# ----------------------------------------------------------------------------- helpers


class Camera:
    """A projection + view pair with the inverse needed to shoot rays through pixels."""

    def __init__(self, proj: np.ndarray, view: np.ndarray, near: float, far: float, ortho: bool = False):
        self.proj, self.view, self.near, self.far, self.ortho = proj, view, near, far, ortho
        self.mvp = proj @ view

    def clip(self, points: np.ndarray) -> np.ndarray:
        return transform_points(self.mvp, points)

    def rays(self, width: int, height: int, offset=(0.0, 0.0)):
        """World-space segments from the near to the far plane through pixel centres."""
        j, i = np.meshgrid(np.arange(width) + 0.5 + offset[0], np.arange(height) + 0.5 + offset[1])
        ndc_x = 2.0 * j / width - 1.0
        ndc_y = 1.0 - 2.0 * i / height
        inv = np.linalg.inv(self.mvp)
        ends = []
        for z in (-1.0, 1.0):
            p = np.stack([ndc_x, ndc_y, np.full_like(ndc_x, z), np.ones_like(ndc_x)], axis=-1) @ inv.T
            ends.append(p[..., :3] / p[..., 3:])
        return ends[0].reshape(-1, 3), (ends[1] - ends[0]).reshape(-1, 3)

    def linear_depth(self, ndc_z: np.ndarray) -> np.ndarray:
        """View depth (-z_view) from NDC z."""
        n, f = self.near, self.far
        if self.ortho:
            return (ndc_z + 1.0) * 0.5 * (f - n) + n
        return 2.0 * f * n / ((f + n) - ndc_z * (f - n))

    def view_depth(self, points: np.ndarray) -> np.ndarray:
        return -transform_points(self.view, points)[..., 2]


def persp_camera(eye, target, fov=50.0, aspect=1.0, near=0.1, far=100.0) -> Camera:
    return Camera(perspective(fov, aspect, near, far), look_at(eye, target), near, far)


def ortho_camera(eye, target, half=2.0, aspect=1.0, near=0.0, far=20.0) -> Camera:
    proj = orthographic(-half * aspect, half * aspect, -half, half, near, far)
    return Camera(proj, look_at(eye, target), near, far, ortho=True)


def ray_hits(tris: np.ndarray, origin: np.ndarray, direction: np.ndarray, cull: str):
    """Möller-Trumbore for every (ray, triangle) pair.

    Args:
        tris: ``(F, 3, 3)`` world-space triangles.  origin, direction: ``(N, 3)``.

    Returns:
        ``(N, F)`` ray parameter of the hit in ``[0, 1]`` (inf for a miss) and ``(N, F, 3)``
        barycentrics.  Front faces are counter-clockwise seen from the ray origin.
    """
    v0, e1, e2 = tris[:, 0], tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    d = direction[:, None, :]
    pvec = np.cross(d, e2[None])
    det = np.einsum("fc,nfc->nf", e1, pvec)
    # det > 0 <=> the ray sees the counter-clockwise side (front)
    ok = {"none": det != 0, "back": det > 0, "front": det < 0}[cull]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tvec = origin[:, None, :] - v0[None]
        u = np.einsum("nfc,nfc->nf", tvec, pvec) * inv
        qvec = np.cross(tvec, e1[None])
        v = np.einsum("nc,nfc->nf", direction, qvec) * inv
        t = np.einsum("fc,nfc->nf", e2, qvec) * inv
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)
    t = np.where(hit, t, np.inf)
    return t, np.stack([1 - u - v, u, v], axis=-1)


def reference(camera: Camera, verts, faces, width, height, cull, offsets=True):
    """Ray-cast face id, hit point, and a mask of pixels safe to compare exactly."""
    tris = verts[faces]
    o, d = camera.rays(width, height)
    t, bary = ray_hits(tris, o, d, cull)
    order = np.argsort(t, axis=1)
    best, second = order[:, 0], order[:, 1] if t.shape[1] > 1 else order[:, 0]
    n = np.arange(len(t))
    t_best = t[n, best]
    face = np.where(np.isfinite(t_best), best, -1)
    point = o + np.where(np.isfinite(t_best), t_best, 0.0)[:, None] * d
    stable = np.ones(len(t), bool)
    if t.shape[1] > 1:  # no near-tie between the two nearest hits
        t2 = np.where(np.isfinite(t[n, second]), t[n, second], 2.0)
        stable &= ~(t2 - np.where(np.isfinite(t_best), t_best, 0.0) <= 1e-6 * t2)
    if offsets:  # same face for rays 2e-3 px around the centre
        for off in [(2e-3, 0), (-2e-3, 0), (0, 2e-3), (0, -2e-3)]:
            oo, dd = camera.rays(width, height, off)
            tt, _ = ray_hits(tris, oo, dd, cull)
            f2 = np.where(np.isfinite(tt.min(axis=1)), tt.argmin(axis=1), -1)
            stable &= f2 == face
    return (
        face.reshape(height, width),
        point.reshape(height, width, 3),
        stable.reshape(height, width),
        bary[n, np.maximum(best, 0)].reshape(height, width, 3),
    )


def soup_scene(seed: int = 0):
    """A sphere, a box and some random triangles (intersecting each other)."""
    rng = np.random.default_rng(seed)
    sphere = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
    box = trimesh.creation.box(extents=(1.0, 2.0, 0.7))
    box.apply_translation((1.6, 0.3, -0.5))
    soup_v = rng.uniform(-2.5, 2.5, (24, 3))
    soup_f = np.arange(24).reshape(-1, 3)
    verts = np.concatenate([sphere.vertices, box.vertices, soup_v])
    faces = np.concatenate(
        [sphere.faces, box.faces + len(sphere.vertices), soup_f + len(sphere.vertices) + len(box.vertices)]
    )
    return verts, faces


def screen_clip(xy: np.ndarray, width: int, height: int, z=0.0) -> np.ndarray:
    """Clip coordinates (w = 1) of screen-space points (pixels, origin top-left, y down)."""
    xy = np.asarray(xy, dtype=np.float64)
    out = np.ones((len(xy), 4))
    out[:, 0] = 2.0 * xy[:, 0] / width - 1.0
    out[:, 1] = 1.0 - 2.0 * xy[:, 1] / height
    out[:, 2] = z
    return out


def assert_empty_is_clean(fr: Fragments):
    empty = fr.face_id < 0
    assert np.isfinite(fr.bary).all()
    assert (fr.bary[empty] == 0).all()
    assert np.isposinf(fr.ndc_z[empty]).all()
    covered = ~empty
    assert ((fr.ndc_z[covered] >= -1) & (fr.ndc_z[covered] <= 1)).all()
    np.testing.assert_allclose(fr.bary[covered].sum(axis=-1), 1.0, atol=1e-6)
    assert (fr.bary >= 0).all()


# ----------------------------------------------------------------------------- against rays


@pytest.mark.parametrize("cull", ["none", "back", "front"])
@pytest.mark.parametrize("kind", ["perspective", "orthographic"])
def test_matches_ray_casting(kind, cull):
    verts, faces = soup_scene()
    width, height = 56, 44
    aspect = width / height
    if kind == "perspective":
        cam = persp_camera((1.5, 2.0, 6.0), (0.3, 0.0, 0.0), fov=55, aspect=aspect, near=0.5, far=30)
    else:
        cam = ortho_camera((1.5, 2.0, 6.0), (0.3, 0.0, 0.0), half=3.0, aspect=aspect, near=0.0, far=30)
    with np.errstate(all="raise"):
        fr = rasterize(cam.clip(verts), faces, width, height, cull=cull)
    face, point, stable, _ = reference(cam, verts, faces, width, height, cull)
    assert stable.mean() > 0.85 and (face[stable] >= 0).mean() > 0.15
    np.testing.assert_array_equal(fr.face_id[stable], face[stable])
    both = stable & (face >= 0)
    depth = cam.linear_depth(fr.ndc_z[both])
    np.testing.assert_allclose(depth, cam.view_depth(point[both]), rtol=1e-6)
    p = interpolate(verts, faces, fr)
    np.testing.assert_allclose(p[both], point[both], atol=2e-5)
    assert_empty_is_clean(fr)


def test_matches_trimesh_ray_casting():
    pytest.importorskip("rtree")  # trimesh's pure-numpy intersector still needs rtree
    from trimesh.ray.ray_triangle import RayMeshIntersector

    mesh = trimesh.creation.icosphere(subdivisions=2)
    cam = persp_camera((0.4, 0.8, 3.5), (0, 0, 0), fov=45)
    width = height = 40
    fr = rasterize(cam.clip(mesh.vertices), mesh.faces, width, height, cull="back")
    o, d = cam.rays(width, height)
    hit = RayMeshIntersector(mesh).intersects_first(o, d / np.linalg.norm(d, axis=1, keepdims=True))
    _, _, stable, _ = reference(cam, mesh.vertices, mesh.faces, width, height, "back")
    np.testing.assert_array_equal(fr.face_id[stable], hit.reshape(height, width)[stable])


# ----------------------------------------------------------------------------- fill rule


@pytest.mark.parametrize("diagonal", [0, 1])
@pytest.mark.parametrize("seed", range(6))
def test_square_of_two_triangles_covers_each_pixel_once(diagonal, seed):
    rng = np.random.default_rng(seed)
    width, height = 17, 13
    x0, y0 = rng.uniform(0.0, 3.0, 2)
    side = rng.uniform(6.0, 9.5)
    if seed == 0:  # corners and edges exactly on pixel centres
        x0, y0, side = 1.5, 2.5, 7.0
    corners = np.array([[x0, y0], [x0 + side, y0], [x0 + side, y0 + side], [x0, y0 + side]])
    faces = [[0, 1, 2], [0, 2, 3]] if diagonal == 0 else [[0, 1, 3], [1, 2, 3]]
    fr = rasterize(screen_clip(corners, width, height), faces, width, height, cull="none", overdraw=True)
    # Expected: the square's own top-left rule, on the snapped corners.
    snap = np.rint(corners * 4096) / 4096
    cx = np.arange(width) + 0.5
    cy = np.arange(height) + 0.5
    inside_x = (cx >= snap[0, 0]) & (cx < snap[1, 0])
    inside_y = (cy >= snap[0, 1]) & (cy < snap[2, 1])
    want = inside_y[:, None] & inside_x[None, :]
    np.testing.assert_array_equal(fr.overdraw, want.astype(np.int32))
    np.testing.assert_array_equal(fr.face_id >= 0, want)


def test_quad_larger_than_the_image_covers_it_once():
    width, height = 9, 5
    corners = np.array([[-40.3, -7.7], [60.1, -7.7], [60.1, 30.2], [-40.3, 30.2]])
    clip = screen_clip(corners, width, height)
    fr = rasterize(clip, [[0, 1, 2], [0, 2, 3]], width, height, cull="none", overdraw=True)
    assert (fr.overdraw == 1).all()


@pytest.mark.parametrize("centre", [(16.5, 16.5), (16.0, 16.0), (15.73, 16.21)])
@pytest.mark.parametrize("n", [5, 12, 32])
def test_triangle_fan_has_no_cracks_or_double_draws(centre, n):
    width = height = 33
    rng = np.random.default_rng(n)
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    ang[: min(n, 8)] = np.arange(min(n, 8)) * np.pi / 4  # axis-aligned and diagonal edges
    ang = np.sort(ang)
    radius = 14.0
    ring = np.c_[centre[0] + radius * np.cos(ang), centre[1] + radius * np.sin(ang)]
    if centre == (16.5, 16.5):  # outer vertices on pixel centres: edges through many centres
        ring = np.floor(ring) + 0.5
    xy = np.vstack([centre, ring])
    faces = [[0, 1 + k, 1 + (k + 1) % n] for k in range(n)]
    fr = rasterize(screen_clip(xy, width, height), faces, width, height, cull="none", overdraw=True)
    assert fr.overdraw.max() == 1
    # Every pixel strictly inside the outer polygon (by > 1e-3 px) is covered.
    cx, cy = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    inside = np.ones((height, width), bool)
    for k in range(n):
        a, b = ring[k], ring[(k + 1) % n]
        edge = b - a
        if not edge.any():  # two ring points rounded onto one pixel centre
            continue
        dist = (edge[0] * (cy - a[1]) - edge[1] * (cx - a[0])) / np.hypot(*edge)  # > 0 inside (y down)
        inside &= dist > 1e-3
    assert inside.sum() > 100
    assert (fr.overdraw[inside] == 1).all()


def test_grid_mesh_with_vertices_on_pixel_centres_covers_once():
    width, height = 20, 16
    gx, gy = np.meshgrid(np.arange(1.5, 19.0, 3.0), np.arange(0.5, 16.0, 2.5))
    xy = np.c_[gx.ravel(), gy.ravel()]
    nx, ny = gx.shape[1], gx.shape[0]
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.c_[a, b, c], np.c_[a, c, d]])
    fr = rasterize(screen_clip(xy, width, height), faces, width, height, cull="none", overdraw=True)
    cx = np.arange(width) + 0.5
    cy = np.arange(height) + 0.5
    want = ((cy >= xy[:, 1].min()) & (cy < xy[:, 1].max()))[:, None] & (
        (cx >= xy[:, 0].min()) & (cx < xy[:, 0].max())
    )[None, :]
    np.testing.assert_array_equal(fr.overdraw, want.astype(np.int32))


@pytest.mark.parametrize("mesh_name", ["icosphere", "box"])
def test_closed_convex_mesh_overdraw(mesh_name):
    mesh = trimesh.creation.icosphere(subdivisions=3) if mesh_name == "icosphere" else trimesh.creation.box()
    cam = persp_camera((1.3, 1.1, 2.9), (0.05, -0.02, 0.0), fov=40, near=0.5, far=10)
    clip = cam.clip(mesh.vertices)
    width, height = 64, 48
    back = rasterize(clip, mesh.faces, width, height, cull="back", overdraw=True)
    front = rasterize(clip, mesh.faces, width, height, cull="front", overdraw=True)
    both = rasterize(clip, mesh.faces, width, height, cull="none", overdraw=True)
    silhouette = back.face_id >= 0
    assert 0.1 < silhouette.mean() < 0.9
    np.testing.assert_array_equal(back.overdraw, silhouette.astype(np.int32))
    np.testing.assert_array_equal(front.overdraw, silhouette.astype(np.int32))
    np.testing.assert_array_equal(both.overdraw, 2 * silhouette.astype(np.int32))
    np.testing.assert_array_equal(both.face_id, back.face_id)  # the front sheet is nearer
    assert (front.ndc_z[silhouette] > back.ndc_z[silhouette]).all()


def test_front_faces_are_counter_clockwise_in_ndc():
    ccw = np.array([[-0.5, -0.5, 0, 1], [0.5, -0.5, 0, 1], [0.0, 0.5, 0, 1]], float)
    assert (rasterize(ccw, [[0, 1, 2]], 8, 8, cull="back").face_id >= 0).any()
    assert (rasterize(ccw, [[0, 1, 2]], 8, 8, cull="front").face_id < 0).all()
    assert (rasterize(ccw, [[0, 2, 1]], 8, 8, cull="back").face_id < 0).all()
    assert (rasterize(ccw, [[0, 2, 1]], 8, 8, cull="front").face_id >= 0).any()


# ----------------------------------------------------------------------------- clipping


@pytest.mark.parametrize("behind", [1, 2])
def test_triangle_crossing_the_near_plane_matches_rays(behind):
    cam = persp_camera((0, 0, 0), (0, 0, -1), fov=70, near=0.5, far=50)
    # View-space = world-space here.  One or two corners behind the camera (z > 0).
    tri = np.array([[-3.0, -1.0, -4.0], [3.0, -1.5, -6.0], [0.5, 2.0, 3.0]])
    if behind == 2:
        tri = np.array([[-3.0, -1.0, 2.0], [3.0, -1.5, 4.0], [0.5, 1.0, -5.0]])
    width, height = 48, 40
    with np.errstate(all="raise"):
        fr = rasterize(cam.clip(tri), [[0, 1, 2]], width, height, cull="none", overdraw=True)
    face, point, stable, _ = reference(cam, tri, np.array([[0, 1, 2]]), width, height, "none")
    assert (face[stable] == 0).mean() > 0.2  # a sizeable part is visible
    np.testing.assert_array_equal(fr.face_id[stable], face[stable])
    assert fr.overdraw.max() == 1  # the clipped pieces do not overlap
    hit = stable & (face == 0)
    # bary refers to the original triangle: it reproduces the hit point.
    np.testing.assert_allclose(interpolate(tri, [[0, 1, 2]], fr)[hit], point[hit], atol=1e-5)
    np.testing.assert_allclose(cam.linear_depth(fr.ndc_z[hit]), cam.view_depth(point[hit]), rtol=1e-6)
    assert_empty_is_clean(fr)


def test_triangle_behind_the_camera_draws_nothing():
    cam = persp_camera((0, 0, 0), (0, 0, -1), fov=70, near=0.5, far=50)
    # Behind the camera its projection would land in the image, inverted.
    tri = np.array([[-1.0, -1.0, 4.0], [1.0, -1.0, 4.0], [0.0, 1.0, 4.0]])
    for cull in ["none", "back", "front"]:
        fr = rasterize(cam.clip(tri), [[0, 1, 2]], 16, 16, cull=cull, overdraw=True)
        assert (fr.face_id == -1).all() and (fr.overdraw == 0).all()
        assert_empty_is_clean(fr)


def test_triangle_beyond_the_far_plane_is_discarded():
    cam = persp_camera((0, 0, 0), (0, 0, -1), fov=70, near=0.5, far=10)
    far_tri = np.array([[-1.0, -1.0, -12.0], [1.0, -1.0, -12.0], [0.0, 1.0, -12.0]])
    assert (rasterize(cam.clip(far_tri), [[0, 1, 2]], 16, 16, cull="none").face_id < 0).all()
    crossing = np.array([[-8.0, -2.0, -5.0], [8.0, -2.0, -5.0], [0.0, 6.0, -20.0]])
    width = height = 32
    fr = rasterize(cam.clip(crossing), [[0, 1, 2]], width, height, cull="none")
    face, _, stable, _ = reference(cam, crossing, np.array([[0, 1, 2]]), width, height, "none")
    assert (face[stable] == -1).any() and (face[stable] == 0).any()
    np.testing.assert_array_equal(fr.face_id[stable], face[stable])


def test_camera_inside_a_closed_mesh_covers_every_pixel():
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=2.0)
    cam = persp_camera((0.1, -0.2, 0.3), (1.0, 0.5, -2.0), fov=100, aspect=1.5, near=0.05, far=10)
    clip = cam.clip(mesh.vertices)
    width, height = 48, 32
    none = rasterize(clip, mesh.faces, width, height, cull="none", overdraw=True)
    assert (none.overdraw == 1).all() and (none.face_id >= 0).all()
    # From inside, an outward-facing mesh shows only its back faces.
    assert (rasterize(clip, mesh.faces, width, height, cull="front").face_id >= 0).all()
    assert (rasterize(clip, mesh.faces, width, height, cull="back").face_id < 0).all()
    assert_empty_is_clean(none)


def test_huge_ground_plane_with_tiny_near_distance():
    # Near / far = 1e-7: vertices just in front of the near plane project ~1e8 px away,
    # which only the guard band keeps inside the int64 budget.
    cam = persp_camera((0, 1.0, 0), (0, 0.6, -10), fov=60, near=1e-5, far=100)
    size = 1e4
    ground = np.array([[-size, 0, size], [size, 0, size], [size, 0, -size], [-size, 0, -size]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    width, height = 40, 30
    with np.errstate(all="raise"):
        fr = rasterize(cam.clip(ground), faces, width, height, cull="back", overdraw=True)
    face, point, stable, _ = reference(cam, ground, faces, width, height, "back")
    assert (face[stable] >= 0).mean() > 0.3
    np.testing.assert_array_equal(fr.face_id[stable], face[stable])
    assert fr.overdraw.max() == 1
    hit = stable & (face >= 0)
    np.testing.assert_allclose(cam.linear_depth(fr.ndc_z[hit]), cam.view_depth(point[hit]), rtol=1e-5)


def test_quads_far_beyond_the_guard_band_cover_the_image_once():
    # Corners up to 1e9 px away: every triangle is clipped against all four guard planes.
    # Rounding leaves some clip-made vertices a hair outside a plane; they must still be
    # drawn (a re-test against the planes would drop their pieces and leave holes).
    from rendergraph.render.raster import kernels
    from rendergraph.render.raster.clip import clip_triangles, guard_planes
    from rendergraph.render.raster.rasterize import GUARD_PX

    rng = np.random.default_rng(0)
    width, height = 24, 16
    gx, gy = 2.0 * GUARD_PX / width - 1.0, 2.0 * GUARD_PX / height - 1.0
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    hair_outside = 0
    for _ in range(20):
        s = 10 ** rng.uniform(4, 9)
        corners = np.array([[-s, -s], [s, -s], [s, s], [-s, s]]) * rng.uniform(0.5, 2, (4, 2))
        w = rng.uniform(0.5, 3, 4)
        clip = np.c_[corners * w[:, None], rng.uniform(-0.5, 0.5, 4) * w, w]
        fr = rasterize(clip, faces, width, height, cull="none", overdraw=True)
        assert (fr.overdraw == 1).all()
        new_clip = clip_triangles(clip, faces, guard_planes(gx, gy))[0]
        hair_outside += (kernels.vertex_stage(new_clip, width, height, gx, gy, 1e9, True)[0] != 0).sum()
    assert hair_outside > 0  # the case this test is about did occur


# ----------------------------------------------------------------------------- sizes, scale


@pytest.mark.parametrize(("width", "height"), [(1, 1), (7, 3), (3, 7), (1, 9)])
def test_tiny_and_non_square_images(width, height):
    verts, faces = soup_scene(1)
    cam = persp_camera((0.5, 1.0, 5.0), (0, 0, 0), fov=60, aspect=width / height, near=0.5, far=30)
    fr = rasterize(cam.clip(verts), faces, width, height, cull="none", overdraw=True)
    assert fr.face_id.shape == (height, width) and fr.bary.shape == (height, width, 3)
    assert fr.ndc_z.shape == (height, width) and fr.overdraw.shape == (height, width)
    assert fr.face_id.dtype == np.int32 and fr.bary.dtype == np.float32 and fr.ndc_z.dtype == np.float64
    face, _, stable, _ = reference(cam, verts, faces, width, height, "none")
    np.testing.assert_array_equal(fr.face_id[stable], face[stable])
    assert_empty_is_clean(fr)


def test_full_image_triangle_on_a_1x1_image():
    fr = rasterize(screen_clip([[-1, -1], [3, -1], [-1, 3]], 1, 1), [[0, 1, 2]], 1, 1, cull="none")
    assert fr.face_id[0, 0] == 0
    np.testing.assert_allclose(fr.bary[0, 0], [0.25, 0.375, 0.375], atol=1e-7)  # centre (0.5, 0.5)


@pytest.mark.parametrize("scale", [1e-4, 1e4])
def test_scene_scale_invariance(scale):
    verts, faces = soup_scene(2)
    width, height = 48, 36
    eye, target = np.array([1.0, 1.5, 6.0]), np.array([0.2, 0.0, 0.0])
    cam1 = persp_camera(eye, target, fov=50, aspect=width / height, near=0.5, far=40)
    cam2 = persp_camera(eye * scale, target * scale, fov=50, aspect=width / height, near=0.5 * scale, far=40 * scale)
    a = rasterize(cam1.clip(verts), faces, width, height, cull="back")
    b = rasterize(cam2.clip(verts * scale), faces, width, height, cull="back")
    assert (a.face_id != b.face_id).sum() <= 3  # snapping ties at a grid point, at worst
    same = (a.face_id == b.face_id) & (a.face_id >= 0)
    np.testing.assert_allclose(
        cam2.linear_depth(b.ndc_z[same]) / scale, cam1.linear_depth(a.ndc_z[same]), rtol=1e-12
    )


# ----------------------------------------------------------------------------- interpolation


def test_perspective_correct_interpolation_of_view_depth():
    cam = persp_camera((0.0, 0.0, 0.0), (0.0, 0.0, -1.0), fov=60, near=0.1, far=100)
    # A plane receding steeply from 1 to 40 units: screen-linear interpolation is far off.
    quad = np.array([[-2.0, -1.0, -1.0], [2.0, -1.0, -1.0], [30.0, 25.0, -40.0], [-30.0, 25.0, -40.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    width = height = 64
    fr = rasterize(cam.clip(quad), faces, width, height, cull="back")
    depth_attr = cam.view_depth(quad)[:, None]
    got = interpolate(depth_attr, faces, fr, fill=-1.0)[..., 0]
    face, point, stable, _ = reference(cam, quad, faces, width, height, "back", offsets=False)
    hit = (face >= 0) & (fr.face_id >= 0)
    assert hit.sum() > 500
    want = cam.view_depth(point)
    np.testing.assert_allclose(got[hit], want[hit], rtol=1e-5)
    assert (got[fr.face_id < 0] == -1.0).all()
    # The test can fail: affine (non-perspective) barycentrics are wrong by far more.
    w = cam.clip(quad)[:, 3]
    corners = faces[fr.face_id[hit]]
    lam = fr.bary[hit].astype(np.float64)
    affine = lam * w[corners]
    affine /= affine.sum(axis=1, keepdims=True)
    wrong = (affine * depth_attr[corners, 0]).sum(axis=1)
    assert np.abs(wrong / want[hit] - 1).max() > 1e-2


def test_interpolate_shapes_and_fill():
    verts, faces = soup_scene(3)
    cam = persp_camera((0.5, 1.0, 5.0), (0, 0, 0), near=0.5, far=30)
    fr = rasterize(cam.clip(verts), faces, 20, 10)
    attr = np.random.default_rng(0).normal(size=(len(verts), 5)).astype(np.float32)
    out = interpolate(attr, faces, fr, fill=7.0)
    assert out.shape == (10, 20, 5) and out.dtype == np.float32
    assert (out[fr.face_id < 0] == 7.0).all()
    # At a covered pixel it is the barycentric blend of the face's corner values.
    i, j = np.argwhere(fr.face_id >= 0)[0]
    want = fr.bary[i, j].astype(np.float64) @ attr[faces[fr.face_id[i, j]]].astype(np.float64)
    np.testing.assert_allclose(out[i, j], want, rtol=1e-6)
    with pytest.raises(ParameterError):
        interpolate(attr[:, 0], faces, fr)


# ----------------------------------------------------------------------------- degenerate input


def test_degenerate_triangles_cover_nothing_and_warn_nothing():
    width, height = 16, 12
    clip = np.array(
        [
            [0.0, 0.0, 0.0, 0.0],  # the all-zero vertex (w = 0)
            [0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0],
            [-0.5, -0.5, 0.1, 1.0],  # collinear
            [0.0, 0.0, 0.1, 1.0],
            [0.5, 0.5, 0.1, 1.0],
            [0.3, -0.2, 0.0, 1.0],  # a proper vertex, used repeated
            [1e-300, 1e-300, 0.0, 1e-300],  # w tiny but > 0, inside the guard band
            [0.1, 0.1, 0.0, 0.0],  # w = 0 but x != 0: outside the guard band
            [0.0, 0.0, 0.0, 1e-310],  # w subnormal: 1 / w would overflow
        ]
    )
    faces = np.array([[0, 1, 2], [3, 4, 5], [6, 6, 6], [6, 6, 3], [3, 5, 4], [7, 7, 6], [8, 8, 6], [0, 3, 4], [9, 9, 9]])
    with np.errstate(all="raise"):
        for cull in ["none", "back", "front"]:
            fr = rasterize(clip, faces, width, height, cull=cull, overdraw=True)
            assert (fr.face_id == -1).all() and (fr.overdraw == 0).all()
            assert_empty_is_clean(fr)


def test_sliver_thinner_than_the_snap_grid_is_degenerate():
    xy = np.array([[1.0, 1.0], [9.0, 1.0 + 1e-6], [17.0, 1.0 + 2e-6]])  # collinear after snapping
    fr = rasterize(screen_clip(xy, 20, 4), [[0, 1, 2]], 20, 4, cull="none")
    assert (fr.face_id < 0).all()


def test_empty_inputs():
    fr = rasterize(np.zeros((0, 4)), np.zeros((0, 3), np.int64), 5, 4, overdraw=True)
    assert (fr.face_id == -1).all() and np.isposinf(fr.ndc_z).all() and (fr.overdraw == 0).all()
    assert fr.overdraw is not None
    assert rasterize(np.zeros((0, 4)), [], 5, 4).overdraw is None


def test_int32_faces_and_list_inputs_are_accepted():
    clip = [[-0.5, -0.5, 0, 1], [0.5, -0.5, 0, 1], [0.0, 0.5, 0, 1]]
    a = rasterize(clip, np.array([[0, 1, 2]], np.int32), 8, 8)
    b = rasterize(np.array(clip), np.array([[0, 1, 2]], np.uint64), 8, 8)
    np.testing.assert_array_equal(a.face_id, b.face_id)


@pytest.mark.parametrize(
    ("kwargs", "param"),
    [
        ({"cull": "sideways"}, "cull"),
        ({"clip": np.zeros((3, 3))}, "clip"),
        ({"clip": np.array([[0, 0, 0, 1], [np.nan, 0, 0, 1], [1, 0, 0, 1]])}, "clip"),
        ({"faces": [[0, 1, 3]]}, "faces"),
        ({"faces": [[0, 1, -1]]}, "faces"),
        ({"faces": [[0.0, 1.0, 2.0]]}, "faces"),
        ({"faces": [[0, 1]]}, "faces"),
        ({"width": 0}, "width"),
        ({"height": 70000}, "height"),
        ({"width": 2.5}, "width"),
    ],
)
def test_bad_arguments_raise_parameter_errors(kwargs, param):
    clip = np.array([[0, 0, 0, 1], [1, 0, 0, 1], [0, 1, 0, 1]], float)
    args = {"clip": clip, "faces": [[0, 1, 2]], "width": 4, "height": 4}
    args.update(kwargs)
    cull = args.pop("cull", "back")
    with pytest.raises(ParameterError) as info:
        rasterize(args["clip"], args["faces"], args["width"], args["height"], cull=cull)
    assert info.value.param == param
    assert isinstance(info.value, (RenderGraphError, ValueError))


def test_result_does_not_depend_on_thread_count():
    numba = pytest.importorskip("numba")
    verts, faces = soup_scene(4)
    cam = persp_camera((0.5, 1.0, 5.0), (0, 0, 0), near=0.5, far=30)
    clip = cam.clip(verts)
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = rasterize(clip, faces, 40, 40, cull="none", overdraw=True)
    finally:
        numba.set_num_threads(threads)
    many = rasterize(clip, faces, 40, 40, cull="none", overdraw=True)
    for name in ("face_id", "bary", "ndc_z", "overdraw"):
        np.testing.assert_array_equal(getattr(one, name), getattr(many, name))


@pytest.mark.parametrize("kind", ["persp", "ortho"])
@pytest.mark.parametrize("block_rows", [None, 1, 3, 64])
def test_depth_only_raster_equals_the_converted_ndc_depth(kind, block_rows, monkeypatch):
    # Rule: rasterize_depth keeps exactly the nearest fragment of rasterize and converts its
    # NDC z with the projection's z row, whatever the blocking (the camera sits among the
    # triangles, so some cross the near plane and are clipped).
    from rendergraph.render.shadow_map import linear_depth_from_ndc

    verts, faces = soup_scene(5)
    cam = persp_camera((0.3, 0.4, 2.2), (0, 0, 0), near=0.2, far=6) if kind == "persp" else \
        ortho_camera((0.3, 4.0, 1.0), (0, 0, 0), half=2.5, near=0.5, far=6.0)
    clip = cam.clip(verts)
    if block_rows is not None:
        binning = kernels.bin_triangles
        monkeypatch.setattr(kernels, "bin_triangles", lambda rows, h, t, b=None: binning(rows, h, t, block_rows))
    got = rasterize_depth(clip, faces, 37, 29, cam.proj, cull="none")
    frags = rasterize(clip, faces, 37, 29, cull="none")
    np.testing.assert_array_equal(got, linear_depth_from_ndc(frags.ndc_z, cam.proj))
    assert np.isinf(got).any() and np.isfinite(got).mean() > 0.3


def test_tall_triangles_get_taller_blocks():
    # Binning lists a triangle once per block it touches: thousands of full-height slivers
    # would list each in every 8-row block, so the blocks grow instead (at most 4 per thread).
    rows = np.tile(np.array([[0, 4095]], np.int32), (5000, 1))
    assert kernels.bin_triangles(rows, 4096, 2)[0] == 512
    assert kernels.bin_triangles(np.array([[0, 7], [8, 30]], np.int32), 4096, 2)[0] == kernels.BLOCK_ROWS
    b, start, items = kernels.bin_triangles(np.array([[0, 7], [5, 20], [30, 30]], np.int32), 32, 2)
    assert b == 8 and start.tolist() == [0, 2, 3, 4, 5] and items.tolist() == [0, 1, 1, 1, 2]


def test_huge_triangles_crossing_the_near_plane_cover_what_their_subdivision_covers():
    """Rule: clipping is exact, so a quad drawn as two huge triangles -- crossing the near
    plane, reaching behind the camera, far beyond the guard band -- covers exactly the pixels
    the same quad covers split into 64 x 64 small ones, from any camera."""
    from rendergraph.render.gbuffer import render_gbuffer
    from rendergraph.scene import Camera, Material, MeshObject, Scene
    from rendergraph.scene.primitives import plane

    rng = np.random.default_rng(7)
    checked = 0
    while checked < 60:
        size = 10 ** rng.uniform(1, 5)
        eye = np.array([rng.uniform(-3, 3), rng.uniform(0.01, 5), rng.uniform(-3, 3)])
        target = np.array([rng.uniform(-10, 10), rng.uniform(-5, 1), rng.uniform(-10, 10)])
        near = 10 ** rng.uniform(-3, 0)
        cam = Camera(position=eye, target=target, fov_y_deg=rng.uniform(20, 90), near=near,
                     far=near * 10 ** rng.uniform(2, 6), width=32, height=24)
        masks = []
        for sub in (1, 64):
            m = plane(size, sub)
            obj = MeshObject.from_arrays("floor", m.positions, m.faces, m.normals)
            masks.append(render_gbuffer(Scene(camera=cam, objects=(obj,), materials=(Material("m"),)),
                                        outputs=("mask",))["mask"])
        # Shared edges between the small triangles follow the same top-left rule, so at most
        # a pixel whose centre lies exactly on a diagonal may go either way.
        assert np.count_nonzero(masks[0] != masks[1]) <= 1, (size, eye, target, near)
        checked += 1
