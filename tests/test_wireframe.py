"""The ``wireframe`` pass: every edge once, projected and rounded as documented, hidden lines removed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rendergraph import Executor, Graph, compile_graph
from rendergraph.errors import ParameterError
from rendergraph.passes.wireframe import WireframePass
from rendergraph.render.gbuffer import render_gbuffer
from rendergraph.render.lines import bresenham_reference, scene_topology
from rendergraph.render.wireframe import render_wireframe
from rendergraph.scene import Camera, Material, MeshObject, Scene
from rendergraph.scene.primitives import box

GRAPHS = Path(__file__).parent.parent / "graphs"


def camera(size=64, fov=90.0, near=0.5):
    return Camera(position=np.zeros(3), target=np.array([0.0, 0.0, -1.0]), fov_y_deg=fov, near=near, far=100.0,
                  width=size, height=size)


def scene_of(*meshes, cam=None):
    objs = tuple(MeshObject.from_arrays(f"m{i}", p, f) for i, (p, f) in enumerate(meshes))
    return Scene(camera=cam or camera(), objects=objs, materials=(Material("m"),))


def pixel(p, size=64):
    """Pixel (col, row) of a view-space point for camera() (fov 90: NDC = x / -z)."""
    x, y, z = p
    return int(np.floor((x / -z + 1) * size / 2)), int(np.floor((1 - y / -z) * size / 2))


TRI = (np.array([[-2.0, -1.5, -5.0], [2.5, -2.0, -5.0], [0.3, 3.0, -5.0]]), np.array([[0, 1, 2]]))


def test_single_triangle_is_three_reference_lines(errstate):
    # Rule: the mask is the union of the Bresenham pixel sets of the three edges between
    # the floor-rounded projected corners.
    s = scene_of(TRI)
    corners = [pixel(p) for p in TRI[0]]
    expected = np.zeros((64, 64), dtype=bool)
    for i in range(3):
        for x, y in bresenham_reference(*corners[i], *corners[(i + 1) % 3]):
            expected[y, x] = True
    np.testing.assert_array_equal(render_wireframe(s), expected)


def test_shared_and_split_edges_are_drawn_once():
    # Two triangles sharing an edge: 5 segments.  A flat-shaded cube (24 vertices): its
    # coincident vertices weld, giving 12 edges + 6 diagonals.
    quad = (np.array([[-1.0, -1, -5], [1, -1, -5], [1, 1, -5], [-1, 1, -5]]), np.array([[0, 1, 2], [0, 2, 3]]))
    assert len(scene_topology(scene_of(quad))["edges"]) == 5
    cube = box(1.0)
    s = scene_of((cube.positions + [0, 0, -4.0], cube.faces))
    assert len(scene_topology(s)["edges"]) == 18
    # Two objects never share edges, even where they coincide.
    assert len(scene_topology(scene_of(quad, quad))["edges"]) == 10


def test_hidden_lines_are_removed_against_the_gbuffer_depth(errstate):
    # A square at z = -4 in front of a bigger one at z = -8 whose diagonal passes behind it.
    front = (np.array([[-1.0, -1, -4], [1, -1, -4], [1, 1, -4], [-1, 1, -4]]), np.array([[0, 1, 2], [0, 2, 3]]))
    back = (np.array([[-6.0, -5, -8], [5, -6, -8], [6, 5, -8], [-5, 6, -8]]), np.array([[0, 1, 2], [0, 2, 3]]))
    s = scene_of(front, back)
    depth = render_gbuffer(s, outputs=("depth",))["depth"]
    all_lines = render_wireframe(s)
    visible = render_wireframe(s, depth=depth)
    own = render_wireframe(scene_of(front))  # the front square's edges and diagonal
    inner = np.zeros((64, 64), dtype=bool)
    inner[26:38, 26:38] = True  # well inside the front square (it spans pixels 24..40)
    assert (all_lines & ~own)[inner].any()  # the back diagonal shows through without depth
    np.testing.assert_array_equal(visible[inner], own[inner])  # and is hidden with it
    assert (visible <= all_lines).all()
    # Everything outside the front square is unchanged, and the front square's own edges stay.
    outside = np.ones((64, 64), dtype=bool)
    outside[23:42, 23:42] = False
    np.testing.assert_array_equal(visible[outside], all_lines[outside])
    for p in front[0]:
        c, r = pixel(p)
        assert visible[min(r, 63), min(c, 63)]


def test_triangle_crossing_the_near_plane(errstate):
    # A long thin triangle on the floor running from in front of the camera to behind it:
    # its edges are clipped at the near plane, so the lines run from the far corners down
    # to the bottom of the image and never wrap round to the top.
    tri = (np.array([[-0.5, -1.0, -6.0], [0.5, -1.0, -6.0], [0.0, -1.0, 6.0]]), np.array([[0, 1, 2]]))
    m = render_wireframe(scene_of(tri))
    far_row = pixel(tri[0][0])[1]
    rows = np.nonzero(m.any(axis=1))[0]
    assert rows.min() == far_row and m[63].any()


def test_width_and_colour_outputs(errstate):
    s = scene_of(TRI)
    thin = render_wireframe(s)
    for shape in ("square", "disk"):
        from rendergraph.render.lines import dilate

        np.testing.assert_array_equal(render_wireframe(s, width=3, shape=shape), dilate(thin, 3, shape))
    p = WireframePass.Params(line_color=(1.0, 0.5, 0.0), background_color=(0.0, 0.0, 0.2))
    r = WireframePass(p).run(scene=s, depth=None, background=None)
    for name, value in r.items():
        assert WireframePass.outputs[name].spec.check_array(value) is None
    lines, color = r["lines"], r["color"]
    assert lines.dtype == np.float32 and lines.shape == (64, 64, 1)
    np.testing.assert_array_equal(lines[..., 0] > 0, thin)
    np.testing.assert_array_equal(color[thin], np.tile([1.0, 0.5, 0.0], (thin.sum(), 1)).astype(np.float32))
    np.testing.assert_array_equal(color[~thin], np.tile([0.0, 0.0, 0.2], ((~thin).sum(), 1)).astype(np.float32))
    # Over a background image; only the demanded outputs are computed.
    bg = np.full((64, 64, 3), 0.25, np.float32)
    r = WireframePass(p, demanded=frozenset({"color"})).run(scene=s, depth=None, background=bg)
    assert set(r) == {"color"} and (r["color"][~thin] == 0.25).all()


def test_mismatched_depth_is_refused():
    s = scene_of(TRI)
    with pytest.raises(ParameterError, match="depth is 8x8"):
        render_wireframe(s, depth=np.ones((8, 8, 1), np.float32))


def test_empty_scene_draws_nothing():
    s = Scene(camera=camera(16))
    assert not render_wireframe(s).any()


def test_wireframe_graph_validates_and_renders():
    data = json.loads((GRAPHS / "wireframe.json").read_text())
    assert [n["pass"] for n in data["nodes"]] == ["scene", "gbuffer", "wireframe", "tonemap"]
    g = Graph.load(GRAPHS / "wireframe.json")
    compile_graph(g)
    r = Executor().run(g, overrides=["scene.width=48", "scene.height=48"])
    img = r["tm.image"]
    assert img.shape == (48, 48, 3) and img.dtype == np.uint8 and img.min() == 0 and img.max() == 255
