"""``depth_to_normal``: normals from depth against analytic surfaces; discontinuities; the pass; baking."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rendergraph import Executor, Graph
from rendergraph.cli.bake import bake_normal_map
from rendergraph.errors import ParameterError
from rendergraph.imageio import read_png
from rendergraph.render.depth_to_normal import (
    MODES,
    depth_to_normal,
    depth_to_normal_reference,
    unproject_depth,
)
from rendergraph.render.transforms import orthographic, perspective

FOV = 50.0


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    dot = np.sum(a.astype(np.float64) * b.astype(np.float64), axis=-1)
    return np.degrees(np.arccos(np.clip(dot, -1.0, 1.0)))


def sine_field(n: int, *, amp: float = 0.15, k: float = 2.0, half: float = 2.0, dist: float = 5.0):
    """Orthographic view of z = -dist + amp sin(k x) cos(k y): (depth, projection, exact normals)."""
    proj = orthographic(-half, half, -half, half, 0.1, 20.0)
    c = (np.arange(n) + 0.5) / n * 2.0 - 1.0
    x, y = np.meshgrid(c * half, -c * half)  # row 0 at the top (y up)
    h = amp * np.sin(k * x) * np.cos(k * y)
    hx = amp * k * np.cos(k * x) * np.cos(k * y)
    hy = -amp * k * np.sin(k * x) * np.sin(k * y)
    normal = np.stack([-hx, -hy, np.ones_like(h)], -1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    return (dist - h)[..., None].astype(np.float32), proj, normal


def sphere_field(n: int, *, radius: float = 1.0, dist: float = 3.0):
    """Perspective view (fov 50) of a sphere at (0, 0, -dist), ray-cast: (depth, projection, normals)."""
    proj = perspective(FOV, 1.0, 0.1, 20.0)
    c = (np.arange(n) + 0.5) / n * 2.0 - 1.0
    t = np.tan(np.radians(FOV) / 2)
    x, y = np.meshgrid(c * t, -c * t)
    d = np.stack([x, y, -np.ones_like(x)], -1)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    centre = np.array([0.0, 0.0, -dist])
    b = d @ centre
    disc = b * b - (centre @ centre - radius * radius)
    hit = disc > 0
    s = np.where(hit, b - np.sqrt(np.where(hit, disc, 0.0)), 0.0)
    p = d * s[..., None]
    depth = np.where(hit, -p[..., 2], np.inf)[..., None].astype(np.float32)
    normal = np.where(hit[..., None], (p - centre) / radius, 0.0)
    return depth, proj, normal


def error_stats(mode: str, field, n: int) -> tuple[float, float]:
    depth, proj, exact = field(n)
    got = depth_to_normal(depth, proj, mode=mode)
    covered = np.isfinite(depth[..., 0])
    err = angle_deg(got[covered], exact[covered])
    return float(err.mean()), float(np.percentile(err, 95))


# -- unprojection ---------------------------------------------------------------------------


def test_unprojection_inverts_the_projection(errstate):
    rng = np.random.default_rng(1)
    for proj in (perspective(60.0, 1.5, 0.1, 50.0), orthographic(-3.0, 2.0, -1.0, 1.5, 0.1, 50.0)):
        depth = rng.uniform(1.0, 20.0, (6, 9, 1)).astype(np.float32)
        pos, covered = unproject_depth(depth, proj)
        assert covered.all()
        clip = pos @ proj[:3, :3].T + proj[:3, 3]
        w = pos @ proj[3, :3] + proj[3, 3]
        ndc = clip[..., :2] / w[..., None]
        jj, ii = np.meshgrid(np.arange(9) + 0.5, np.arange(6) + 0.5)
        np.testing.assert_allclose(ndc[..., 0], jj / 9 * 2 - 1, atol=1e-12)
        np.testing.assert_allclose(ndc[..., 1], 1 - ii / 6 * 2, atol=1e-12)
        np.testing.assert_allclose(-pos[..., 2], depth[..., 0])


@pytest.mark.parametrize("mode", MODES)
def test_kernel_matches_numpy_reference_exactly(mode, errstate):
    # Smooth surfaces, silhouettes against +inf, a depth step, lone pixels and noise.
    rng = np.random.default_rng(7)
    sphere, proj, _ = sphere_field(40)
    step = np.where(np.arange(40)[None, :] < 17, 4.0, 9.0) * np.ones((40, 1))
    noisy = step + rng.normal(scale=0.05, size=step.shape)
    holes = noisy.copy()
    holes[rng.random(holes.shape) < 0.2] = np.inf
    for depth in (sphere, step[..., None], noisy[..., None], holes[..., None]):
        np.testing.assert_array_equal(depth_to_normal(depth, proj, mode=mode),
                                      depth_to_normal_reference(depth, proj, mode=mode))


# -- analytic surfaces ----------------------------------------------------------------------


@pytest.mark.parametrize("mode", MODES)
def test_planes_are_exact(mode, errstate):
    # Rule: differences of positions on a plane lie in it, so every mode recovers its normal.
    n = 24
    proj = perspective(FOV, 1.0, 0.1, 50.0)
    c = (np.arange(n) + 0.5) / n * 2 - 1
    t = np.tan(np.radians(FOV) / 2)
    x, y = np.meshgrid(c * t, -c * t)
    normal = np.array([0.3, -0.4, 0.866])
    normal /= np.linalg.norm(normal)
    point = np.array([0.0, 0.0, -6.0])
    # Depth along each pixel ray r = (x, y, -1): s = (n . q) / (n . r), depth = s.
    ray = np.stack([x, y, -np.ones_like(x)], -1)
    depth = ((normal @ point) / (ray @ normal))[..., None]
    got = depth_to_normal(depth, proj, mode=mode)
    assert angle_deg(got, normal).max() < 1e-4


@pytest.mark.parametrize("mode", MODES)
def test_sine_field_error_falls_with_grid_spacing(mode, errstate):
    means = [error_stats(mode, sine_field, n)[0] for n in (32, 64, 128)]
    assert means[0] > means[1] > means[2]
    order = np.log2(means[1] / means[2])
    # central and sobel are second order, one-sided first order (measured: docs/materials.md).
    assert order > (1.7 if mode != "one_sided" else 0.8)
    assert means[2] < (0.2 if mode != "one_sided" else 1.5)


@pytest.mark.parametrize("mode", MODES)
def test_sphere_error(mode, errstate):
    mean64, p95_64 = error_stats(mode, sphere_field, 64)
    mean128, p95_128 = error_stats(mode, sphere_field, 128)
    assert mean128 < mean64
    assert mean128 < 2.5 and p95_128 < 8.0


def test_one_sided_does_not_smear_across_a_depth_discontinuity(errstate):
    # Two walls facing the camera, at depth 4 (left half) and 9 (right half).
    n = 32
    depth = np.where(np.arange(n)[None, :] < n // 2, 4.0, 9.0) * np.ones((n, 1))
    proj = perspective(FOV, 1.0, 0.1, 50.0)
    facing = np.array([0.0, 0.0, 1.0])
    one = angle_deg(depth_to_normal(depth[..., None], proj, mode="one_sided"), facing)
    assert one.max() < 1e-4  # every pixel, the edge columns included, is its own wall's normal
    central = angle_deg(depth_to_normal(depth[..., None], proj, mode="central"), facing)
    sobel = angle_deg(depth_to_normal(depth[..., None], proj, mode="sobel"), facing)
    assert (central[:, n // 2 - 1:n // 2 + 1] > 30).all()  # the two columns at the step smear
    # Sobel too, where its whole 3x3 neighbourhood is on the image (at the top and bottom rows
    # it falls back to one-sided differences).
    assert (sobel[1:-1, n // 2 - 1:n // 2 + 1] > 30).all() and sobel[[0, -1]].max() < 1e-4
    assert central[:, : n // 2 - 1].max() < 1e-4 and central[:, n // 2 + 1:].max() < 1e-4


def test_background_edges_and_isolated_pixels(errstate):
    depth, proj, exact = sphere_field(32)
    for mode in MODES:
        got = depth_to_normal(depth, proj, mode=mode)
        empty = ~np.isfinite(depth[..., 0])
        assert (got[empty] == 0).all()
        np.testing.assert_allclose(np.linalg.norm(got[~empty], axis=-1), 1.0, atol=1e-6)
        assert np.isfinite(got).all()
    # A single covered pixel has no differences: it faces the eye.
    lone = np.full((5, 5, 1), np.inf, np.float32)
    lone[2, 3] = 4.0
    got = depth_to_normal(lone, proj)
    pos, _ = unproject_depth(lone, proj)
    np.testing.assert_allclose(got[2, 3], -pos[2, 3] / np.linalg.norm(pos[2, 3]), atol=1e-6)
    assert np.count_nonzero(got.any(axis=-1)) == 1


def test_bad_mode_and_projection():
    with pytest.raises(ParameterError, match="mode must be one of"):
        depth_to_normal(np.ones((2, 2, 1)), np.eye(4), mode="forward")
    with pytest.raises(ParameterError, match="projection"):
        depth_to_normal(np.ones((2, 2, 1)), np.zeros((4, 4)))


# -- in a graph, and baking -----------------------------------------------------------------


def _sphere_scene(tmp_path: Path, size: int = 64) -> Path:
    path = tmp_path / "ball.json"
    path.write_text(json.dumps({
        "format": "rendergraph.scene", "version": 1,
        "camera": {"position": [0, 0, 4], "target": [0, 0, 0], "fov_y": 40, "resolution": [size, size]},
        "lights": [{"type": "directional", "direction": [0, 0, -1]}],
        "objects": [{"primitive": "sphere", "radius": 1.0, "segments": 96, "rings": 48}]}))
    return path


def test_pass_in_a_graph_agrees_with_the_gbuffer_normals(tmp_path, errstate):
    g = Graph("d2n")
    g.add("scene", "scene")
    g.add("gb", "gbuffer", {"scene": "scene.scene"})
    g.add("d2n", "depth_to_normal", {"scene": "scene.scene", "depth": "gb.depth"}, mode="one_sided")
    g.request("d2n.normal")
    g.request("gb.normal")
    g.request("gb.mask")
    r = Executor().run(g, scene=str(_sphere_scene(tmp_path)))
    covered = r["gb.mask"][..., 0] > 0
    err = angle_deg(r["d2n.normal"][covered], r["gb.normal"][covered])
    # The G-buffer's normals are smooth; depth follows the 3.75-degree facets (and one-sided
    # differences are first order), so they agree to a few degrees.
    assert np.median(err) < 3.0 and err.mean() < 5.0
    assert (r["d2n.normal"][~covered] == 0).all()


def test_bake_normal_map_writes_the_encoded_normals(tmp_path, errstate):
    out = tmp_path / "out" / "normals.png"
    res = bake_normal_map(_sphere_scene(tmp_path), out, 40, depth_png=tmp_path / "depth.png")
    img = read_png(out)
    assert img.shape == (40, 40, 3)
    np.testing.assert_array_equal(img, res["image"])
    covered = np.isfinite(res["depth"][..., 0])
    assert (img[~covered] == 0).all() and (img[covered, 2] >= 128).all()
    decoded = img[covered] / 255.0 * 2.0 - 1.0
    assert np.abs(decoded - res["normal"][covered]).max() <= 1.0 / 255.0 + 1e-6
    depth_img = read_png(tmp_path / "depth.png")
    assert depth_img[covered].min() >= 32 and depth_img[~covered].max() == 0
    with pytest.raises(ParameterError):
        bake_normal_map(_sphere_scene(tmp_path), out, (0, 10))
