"""The numba gather kernels against plain numpy references, exactly."""

from __future__ import annotations

import numpy as np
import pytest

from rendergraph.render.raster.gather import (
    gather_per_face,
    interpolate_fast,
    shading_normals,
)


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
    n, p = shading_normals(face_id, bary, faces, tilted, pos)
    np.testing.assert_allclose(np.linalg.norm(n[0, :2], axis=1), 1.0, rtol=1e-6)
    np.testing.assert_allclose(p[0, 1], [0.5, 0.0, -1.0], rtol=1e-6)
    assert (n[0, 2] == 0).all() and (p[0, 2] == 0).all()
    # Opposite normals cancel: the geometric normal (+z, toward the eye) is used.
    cancel = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
    n, _ = shading_normals(face_id, bary, faces, cancel, pos)
    np.testing.assert_allclose(n[0, 1], [0.0, 0.0, 1.0])
    # Seen from behind (clockwise), a two-sided surface's normal is flipped toward the eye.
    back = np.array([[0, 2, 1]])
    n, _ = shading_normals(face_id, bary, back, np.tile([0.0, 0.0, -1.0], (3, 1)), pos)
    np.testing.assert_allclose(n[0, 0], [0.0, 0.0, 1.0])
    n, _ = shading_normals(face_id, bary, back, np.tile([0.0, 0.0, -1.0], (3, 1)), pos, two_sided=False)
    np.testing.assert_allclose(n[0, 0], [0.0, 0.0, -1.0])
