"""Analytic primitives: exact normals, outward winding, expected extents."""

from __future__ import annotations

import numpy as np
import pytest

from rendergraph.errors import SceneError
from rendergraph.scene.primitives import (
    box,
    cone,
    cylinder,
    disk,
    make_primitive,
    plane,
    sphere,
)

CASES = {
    "plane": (plane(size=[4, 2], subdivisions=3), [[-2, 0, -1], [2, 0, 1]]),
    "box": (box([1, 2, 3]), [[-0.5, -1, -1.5], [0.5, 1, 1.5]]),
    "sphere": (sphere(2.0, 12, 6), [[-2, -2, -2], [2, 2, 2]]),
    "cylinder": (cylinder(0.5, 2.0, 16), [[-0.5, -1, -0.5], [0.5, 1, 0.5]]),
    "cone": (cone(1.0, 1.0, 16), [[-1, -0.5, -1], [1, 0.5, 1]]),
    "disk": (disk(1.5, 16), [[-1.5, 0, -1.5], [1.5, 0, 1.5]]),
}


@pytest.mark.parametrize("name", CASES)
def test_unit_normals_and_uv_in_range(name: str) -> None:
    mesh, _ = CASES[name]
    np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-12)
    assert mesh.uv.shape == (len(mesh.positions), 2)
    assert mesh.uv.min() >= 0 and mesh.uv.max() <= 1
    assert mesh.faces.dtype == np.int32


@pytest.mark.parametrize("name", CASES)
def test_winding_agrees_with_normals_and_no_triangle_is_degenerate(name: str) -> None:
    mesh, _ = CASES[name]
    p = mesh.positions[mesh.faces]
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert np.linalg.norm(cross, axis=1).min() > 1e-9
    assert (np.einsum("fj,fcj->fc", cross, mesh.normals[mesh.faces]) > 0).all()


@pytest.mark.parametrize("name", CASES)
def test_bounds(name: str) -> None:
    mesh, expected = CASES[name]
    np.testing.assert_allclose([mesh.positions.min(axis=0), mesh.positions.max(axis=0)], expected, atol=1e-12)


@pytest.mark.parametrize("name", ["box", "sphere", "cylinder", "cone"])
def test_closed_solids_face_outwards(name: str) -> None:
    mesh, _ = CASES[name]
    p = mesh.positions[mesh.faces]
    assert np.einsum("fj,fj->f", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() > 0


def test_sphere_normals_are_radial() -> None:
    m = sphere(3.0, 8, 4)
    np.testing.assert_allclose(m.normals, m.positions / 3.0, atol=1e-12)


def test_plane_faces_up_and_uv_follows_x_and_minus_z() -> None:
    m = plane(2.0)
    np.testing.assert_array_equal(m.normals, [[0, 1, 0]] * 4)
    corner = np.argmin(m.positions[:, 0] - m.positions[:, 2])  # x = -1, z = +1
    assert m.uv[corner].tolist() == [0, 0]


@pytest.mark.parametrize("call, fragment", [
    (lambda: sphere(-1.0), "sphere radius must be positive, got -1"),
    (lambda: box([1, 0, 1]), "box size must be positive"),
    (lambda: sphere(1.0, segments=2), "sphere segments must be an integer in [3, 4096]"),
    (lambda: plane(1.0, subdivisions=1.5), "plane subdivisions must be an integer"),
])
def test_bad_parameters(call, fragment: str) -> None:
    with pytest.raises(SceneError) as info:
        call()
    assert fragment in str(info.value)


def test_make_primitive_dispatches_including_teapot() -> None:
    assert len(make_primitive("box").faces) == 12
    assert len(make_primitive("teapot", resolution=2).faces) == 240
