"""The numba gather kernels against plain numpy references, exactly."""

from __future__ import annotations

import numpy as np
import pytest

from rendergraph.render.raster.gather import (
    GRAZING_SINE,
    gather_per_face,
    interpolate_fast,
    shading_normals,
    surface_buffers,
    view_positions,
)
from rendergraph.render.transforms import perspective

PROJ = perspective(60.0, 1.0, 0.1, 100.0)


@pytest.fixture
def frags():
    rng = np.random.default_rng(3)
    h, w, f, v = 5, 7, 9, 12
    face_id = rng.integers(-1, f, size=(h, w)).astype(np.int32)
    bary = rng.random((h, w, 3)).astype(np.float32)
    bary /= bary.sum(axis=2, keepdims=True)
    faces = rng.integers(0, v, size=(f, 3))
    return face_id, bary, faces, v


def _ref_interp(attr, faces, face_id, bary, fill):
    out = np.full(face_id.shape + (attr.shape[1],), fill, np.float64)
    for i in range(face_id.shape[0]):  # loops are fine in a reference
        for j in range(face_id.shape[1]):
            f = face_id[i, j]
            if f >= 0:
                out[i, j] = sum(np.float64(bary[i, j, k]) * attr[faces[f, k]] for k in range(3))
    return out.astype(np.float32)


def test_interpolate_matches_reference(frags):
    face_id, bary, faces, v = frags
    attr = np.random.default_rng(0).normal(size=(v, 4))
    np.testing.assert_array_equal(interpolate_fast(attr, faces, face_id, bary, fill=-2.0),
                                  _ref_interp(attr, faces, face_id, bary, -2.0))


def test_per_face_matches_reference(frags):
    face_id, _, faces, _ = frags
    face_index = np.arange(faces.shape[0]) % 3
    table = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    out = gather_per_face(face_id, face_index, table, fill=7.0)
    expected = np.where((face_id >= 0)[..., None], table[face_index[np.maximum(face_id, 0)]], 7.0)
    np.testing.assert_array_equal(out, expected.astype(np.float32))
    ids = gather_per_face(face_id, face_index, np.arange(3), fill=-1, dtype=np.int32)
    assert ids.dtype == np.int32
    np.testing.assert_array_equal(ids[..., 0], np.where(face_id >= 0, face_index[np.maximum(face_id, 0)], -1))


def test_shading_normals_renormalize_fallback_and_two_sided():
    # One triangle in the z = -1 plane, counter-clockwise seen from the eye at the origin.
    pos = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, -1.0], [0.0, 1.0, -1.0]])
    faces = np.array([[0, 1, 2]])
    face_id = np.zeros((1, 3), np.int32)
    face_id[0, 2] = -1
    bary = np.array([[[1 / 3, 1 / 3, 1 / 3], [0.5, 0.5, 0.0], [0, 0, 0]]], np.float32)
    tilted = np.array([[0.0, 0.6, 0.8], [0.6, 0.0, 0.8], [0.0, 0.0, 1.0]])
    # A 1 x 3 image: pixel (0, 1) is the middle one, whose eye ray is the view axis.
    PROJ3 = perspective(90.0, 3.0, 0.1, 10.0)
    n, p = shading_normals(face_id, bary, faces, tilted, pos, PROJ3)
    np.testing.assert_allclose(np.linalg.norm(n[0, :2], axis=1), 1.0, rtol=1e-6)
    np.testing.assert_allclose(p[0, 1], [0.0, 0.0, -1.0], atol=1e-7)  # on the plane, along its ray
    assert (n[0, 2] == 0).all() and (p[0, 2] == 0).all()
    # Opposite normals cancel: the geometric normal (+z, toward the eye) is used.
    cancel = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
    n, _ = shading_normals(face_id, bary, faces, cancel, pos, PROJ3)
    np.testing.assert_allclose(n[0, 1], [0.0, 0.0, 1.0])
    # Seen from behind (clockwise), a two-sided surface's normal is flipped toward the eye.
    back = np.array([[0, 2, 1]])
    n, _ = shading_normals(face_id, bary, back, np.tile([0.0, 0.0, -1.0], (3, 1)), pos, PROJ3)
    np.testing.assert_allclose(n[0, 0], [0.0, 0.0, 1.0])
    n, _ = shading_normals(face_id, bary, back, np.tile([0.0, 0.0, -1.0], (3, 1)), pos, PROJ3,
                           two_sided=False)
    np.testing.assert_allclose(n[0, 0], [0.0, 0.0, -1.0])


def _ref_positions(face_id, bary, faces, pos, proj):
    """The same arithmetic as the kernel, one pixel at a time (numpy scalars)."""
    h, w = face_id.shape
    out = np.zeros((h, w, 3), np.float64)
    for i in range(h):
        for j in range(w):
            f = face_id[i, j]
            if f < 0:
                continue
            a, b, d = pos[faces[f]]
            e1, e2 = b - a, d - a
            g = np.array([e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]])
            x, y = (2.0 * j + 1.0) / w - 1.0, 1.0 - (2.0 * i + 1.0) / h
            r0, r1 = proj[0] - x * proj[3], proj[1] - y * proj[3]
            c0, c1 = x * proj[3, 3] - proj[0, 3], y * proj[3, 3] - proj[1, 3]
            c2 = g[0] * a[0] + g[1] * a[1] + g[2] * a[2]
            dv = np.array([r0[1] * r1[2] - r0[2] * r1[1], r0[2] * r1[0] - r0[0] * r1[2], r0[0] * r1[1] - r0[1] * r1[0]])
            det = g[0] * dv[0] + g[1] * dv[1] + g[2] * dv[2]
            if not det * det > (GRAZING_SINE * GRAZING_SINE) * (dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2]) * (
                    g[0] * g[0] + g[1] * g[1] + g[2] * g[2]):
                out[i, j] = sum(np.float64(bary[i, j, k]) * pos[faces[f, k]] for k in range(3))
                continue
            u = np.array([r1[1] * g[2] - r1[2] * g[1], r1[2] * g[0] - r1[0] * g[2], r1[0] * g[1] - r1[1] * g[0]])
            v = np.array([g[1] * r0[2] - g[2] * r0[1], g[2] * r0[0] - g[0] * r0[2], g[0] * r0[1] - g[1] * r0[0]])
            out[i, j] = (c0 * u + c1 * v + c2 * dv) * (1.0 / det)
    return out.astype(np.float32)


def test_view_positions_match_reference(frags):
    # Rule: the kernel is the reference's arithmetic, bit for bit (random faces, some grazing
    # or degenerate, which take the interpolated point).
    face_id, bary, faces, v = frags
    pos = np.random.default_rng(1).normal(size=(v, 3)) - [0.0, 0.0, 4.0]
    pos[faces[0]] = [[0.0, 0.0, -1.0], [1.0, 0.0, -2.0], [2.0, 0.0, -3.0]]  # collinear: no plane
    for proj in (PROJ, np.array([[0.5, 0, 0.1, 0.2], [0, 0.7, -0.1, 0.1], [0, 0, -1, -0.2], [0, 0, 0, 1.0]])):
        np.testing.assert_array_equal(view_positions(face_id, bary, faces, pos, proj),
                                      _ref_positions(face_id, bary, faces, pos, proj))
    n, p = shading_normals(face_id, bary, faces, np.tile([0.0, 0.0, 1.0], (v, 1)), pos, PROJ)
    np.testing.assert_array_equal(p, _ref_positions(face_id, bary, faces, pos, PROJ))


@pytest.mark.parametrize("want", [
    {"normal", "position", "depth", "mask", "albedo", "specular", "shininess", "ambient"},
    {"position", "depth"}, {"depth"}, {"mask", "shininess"}, {"normal"}, set()])
def test_surface_buffers_equal_the_separate_gathers(frags, want):
    # Rule: the one-sweep kernel writes exactly what each channel's own gather writes.
    face_id, bary, faces, v = frags
    rng = np.random.default_rng(2)
    pos = rng.normal(size=(v, 3)) - [0.0, 0.0, 4.0]
    nrm = rng.normal(size=(v, 3))
    nrm[faces[1]] = [[0, 0, 1.0], [0, 0, -1.0], [0, 0, 0.0]]  # normals that cancel
    mats = rng.integers(0, 3, len(faces))
    table = rng.random((3, 10))
    got = surface_buffers(face_id, bary, faces, nrm, pos, PROJ, mats, table, want)
    assert set(got) == want
    n, p = shading_normals(face_id, bary, faces, nrm, pos, PROJ)
    covered = (face_id >= 0)[..., None]
    expected = {"normal": n, "position": p, "mask": covered.astype(np.float32),
                "depth": np.where(covered, np.maximum(-p[..., 2:3], np.finfo(np.float32).tiny),
                                  np.inf).astype(np.float32)}
    for name, lo, hi in (("albedo", 0, 3), ("specular", 3, 6), ("shininess", 6, 7), ("ambient", 7, 10)):
        expected[name] = gather_per_face(face_id, mats, table[:, lo:hi])
    for name in want:
        assert got[name].dtype == np.float32 and got[name].flags.c_contiguous
        np.testing.assert_array_equal(got[name], expected[name], err_msg=name)
