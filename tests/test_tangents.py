"""Tangent frames from uv (MikkTSpace conventions): one rule per test."""

from __future__ import annotations

import numpy as np
import pytest

from rendergraph.render.gbuffer import render_gbuffer
from rendergraph.scene import builtin_scene
from rendergraph.scene.primitives import make_primitive
from rendergraph.scene.tangents import compute_tangents, orthonormal_tangent

RNG = np.random.default_rng(17)


def grid(n: int = 4, *, mirror_right: bool = False):
    """An n x n quad grid in z = 0 facing +z, uv = (x, y); optionally the right half's u mirrored.

    With ``mirror_right`` the column x = 0.5 is shared by both halves (same uv there), the
    seam a mirrored texture layout produces.
    """
    xs = np.linspace(0.0, 1.0, n + 1)
    x, y = np.meshgrid(xs, xs)
    pos = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    uv = pos[:, :2].copy()
    if mirror_right:
        uv[:, 0] = np.where(pos[:, 0] > 0.5, 1.0 - pos[:, 0], pos[:, 0])
    faces = []
    for r in range(n):
        for c in range(n):
            a, b, d, e = r * (n + 1) + c, r * (n + 1) + c + 1, (r + 1) * (n + 1) + c + 1, (r + 1) * (n + 1) + c
            faces += [(a, b, d), (a, d, e)]
    return pos, np.tile([0.0, 0.0, 1.0], (len(pos), 1)), uv, np.array(faces)


def test_plane_tangent_points_along_u():
    # Rule: T = dP/du, normalized; handedness +1 when uv winds like the positions.
    pos, nrm, uv, faces = grid()
    fr = compute_tangents(pos, nrm, uv, faces)
    np.testing.assert_allclose(fr.vertex, np.tile([1.0, 0, 0, 1], (len(pos), 1)), atol=1e-12)
    np.testing.assert_allclose(fr.corner, np.tile([1.0, 0, 0, 1], (len(faces), 3, 1)), atol=1e-12)


def test_affine_uv_gives_the_exact_derivative():
    # Rule: with uv an affine function of position, every tangent is dP/du exactly.
    pos, nrm, _, faces = grid(3)
    a = np.array([[2.0, 1.0], [-0.5, 3.0]])  # uv = A @ (x, y)
    uv = pos[:, :2] @ a.T
    fr = compute_tangents(pos, nrm, uv, faces)
    dp_du = np.linalg.inv(a)[:, 0]  # d(x, y)/du
    expect = np.r_[dp_du / np.linalg.norm(dp_du), 0.0]
    np.testing.assert_allclose(fr.vertex[:, :3], np.tile(expect, (len(pos), 1)), atol=1e-12)
    assert (fr.vertex[:, 3] == np.sign(np.linalg.det(a))).all()


def test_mirrored_uv_has_negative_handedness():
    pos, nrm, uv, faces = grid()
    uv[:, 0] = 1.0 - uv[:, 0]
    fr = compute_tangents(pos, nrm, uv, faces)
    np.testing.assert_allclose(fr.vertex, np.tile([-1.0, 0, 0, -1], (len(pos), 1)), atol=1e-12)
    # Either way the bitangent w * (N x T) points along +v.
    b = fr.vertex[:, 3:] * np.cross(nrm, fr.vertex[:, :3])
    np.testing.assert_allclose(b, np.tile([0.0, 1.0, 0.0], (len(pos), 1)), atol=1e-12)


def test_a_mirror_seam_is_split_not_averaged():
    # Rule: a vertex whose triangles disagree in handedness gets one tangent per handedness
    # (MikkTSpace splits it); averaging +x and -x would give zero.
    pos, nrm, uv, faces = grid(4, mirror_right=True)
    fr = compute_tangents(pos, nrm, uv, faces)
    centre_x = pos[faces].mean(axis=1)[:, 0]
    left, right = centre_x < 0.5, centre_x > 0.5
    np.testing.assert_allclose(fr.corner[left], np.broadcast_to([1.0, 0, 0, 1], fr.corner[left].shape), atol=1e-12)
    np.testing.assert_allclose(fr.corner[right], np.broadcast_to([-1.0, 0, 0, -1], fr.corner[right].shape),
                               atol=1e-12)
    seam = np.isclose(pos[:, 0], 0.5)
    np.testing.assert_allclose(np.abs(fr.vertex[seam, 0]), 1.0, atol=1e-12)  # unit, not garbage


def test_sphere_tangents_are_unit_perpendicular_and_follow_u():
    m = make_primitive("sphere", radius=2.0, segments=24, rings=12)
    fr = compute_tangents(m.positions, m.normals, m.uv, m.faces)
    t = fr.vertex[:, :3]
    np.testing.assert_allclose(np.linalg.norm(t, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", t, m.normals), 0.0, atol=1e-12)
    # Away from the poles, T follows the azimuth, the way u grows around the sphere (up to the
    # small tilt a flat triangulation gives it).
    eq = np.abs(m.normals[:, 1]) < 0.9
    a = np.arctan2(m.positions[eq, 0], m.positions[eq, 2])
    around = np.stack([np.cos(a), np.zeros_like(a), -np.sin(a)], 1)  # d/da of (sin a, ., cos a)
    along = np.einsum("ij,ij->i", t[eq], around)
    assert (np.abs(along) > 0.99).all() and (np.sign(along) == np.sign(along[0])).all()
    assert (fr.vertex[:, 3] == fr.vertex[0, 3]).all()


def test_independent_of_face_and_vertex_order():
    # Rule: permuting faces or vertices gives bit-identical tangents (canonical summation).
    m = builtin_scene("teapot", resolution=4).objects[0]
    fr = compute_tangents(m.positions, m.normals, m.uv, m.faces)
    for seed in range(3):
        rng = np.random.default_rng(seed)
        pv = rng.permutation(len(m.positions))
        inv = np.argsort(pv)
        pf = rng.permutation(len(m.faces))
        fr2 = compute_tangents(m.positions[pv], m.normals[pv], m.uv[pv], inv[m.faces][pf])
        np.testing.assert_array_equal(fr2.vertex, fr.vertex[pv])
        np.testing.assert_array_equal(fr2.corner, fr.corner[pf])


def test_rotating_a_faces_corners_changes_only_rounding():
    m = make_primitive("sphere", segments=16, rings=8)
    fr = compute_tangents(m.positions, m.normals, m.uv, m.faces)
    rolled = np.roll(m.faces, 1, axis=1)
    fr2 = compute_tangents(m.positions, m.normals, m.uv, rolled)
    np.testing.assert_allclose(fr2.vertex, fr.vertex, atol=1e-12)
    np.testing.assert_allclose(fr2.corner, np.roll(fr.corner, 1, axis=1), atol=1e-12)


def test_degenerate_uv_triangles_are_ignored():
    pos, nrm, uv, faces = grid(2)
    base = compute_tangents(pos, nrm, uv, faces)
    # A triangle whose corners share one uv point, fanned onto vertex 4 (the centre).
    extra_pos = np.vstack([pos, [[0.5, 0.5, 0.0], [2.0, 2.0, 0.0], [2.0, 3.0, 0.0]]])
    extra_nrm = np.vstack([nrm, np.tile([0.0, 0, 1], (3, 1))])
    extra_uv = np.vstack([uv, np.full((3, 2), 0.25)])
    faces2 = np.vstack([faces, [[9, 10, 11]]])
    extra_pos[9] = pos[4] + [0.0, 0.0, 0.0]
    fr = compute_tangents(extra_pos, extra_nrm, extra_uv, faces2)
    np.testing.assert_array_equal(fr.vertex[:9], base.vertex)
    # Its own corners have no usable triangle: a fixed unit perpendicular, w = +1.
    np.testing.assert_allclose(fr.vertex[9:], np.tile(np.r_[orthonormal_tangent([[0, 0, 1.0]])[0], 1.0], (3, 1)))


def test_gram_schmidt_against_tilted_normals():
    pos, nrm, uv, faces = grid(3)
    tilted = nrm + RNG.normal(scale=0.3, size=nrm.shape)
    tilted /= np.linalg.norm(tilted, axis=1, keepdims=True)
    fr = compute_tangents(pos, tilted, uv, faces)
    np.testing.assert_allclose(np.einsum("ij,ij->i", fr.vertex[:, :3], tilted), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(fr.vertex[:, :3], axis=1), 1.0, atol=1e-12)
    assert (fr.vertex[:, 0] > 0.7).all()  # still mostly along u


def test_orthonormal_tangent_is_perpendicular_everywhere():
    n = RNG.normal(size=(200, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    n = np.vstack([n, [[0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0]]])
    t = orthonormal_tangent(n)
    np.testing.assert_allclose(np.einsum("ij,ij->i", t, n), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(t, axis=1), 1.0, atol=1e-12)


def test_scene_geometry_tangents_are_lazy():
    # Rule: an untextured render never computes tangents.
    scene = builtin_scene("teapot", resolution=4, width=32, height=32)
    render_gbuffer(scene)
    geo = scene.geometry()
    assert "_tangent_frames" not in geo.__dict__
    assert geo.tangents.shape == (geo.n_vertices, 4)
    assert geo.corner_tangents.shape == (geo.n_faces, 3, 4)
    assert "_tangent_frames" in geo.__dict__


@pytest.mark.parametrize("det", [1.0, -1.0])
def test_world_space_tangents_of_mirrored_objects(det):
    # A mirroring transform flips the handedness but keeps T along the mirrored dP/du.
    from rendergraph.scene import Camera, Material, MeshObject, Scene

    pos, nrm, uv, faces = grid(2)
    obj = MeshObject("g", pos, faces, nrm, uv, transform=np.diag([det, 1.0, 1.0, 1.0]))
    scene = Scene(Camera(position=[0, 0, 5.0], target=[0, 0, 0.0]), (), (obj,), (Material("m"),))
    t = scene.geometry().tangents
    np.testing.assert_allclose(t[:, :3], np.tile([det, 0, 0], (len(pos), 1)), atol=1e-12)
    assert (t[:, 3] == det).all()
