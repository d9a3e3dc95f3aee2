"""The process memo's consumers: loaded scenes, decoded textures, BVHs, line topology, tables.

Each keeps its derived data in :data:`rendergraph.memo.MEMO` under a key that identifies the
content (a file's version, a content digest), never an object's identity.  The memo is shared
by the whole test session, so these tests look at how its counters *change*.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rendergraph import Executor, Graph
from rendergraph.errors import SceneFileNotFoundError
from rendergraph.memo import MEMO
from rendergraph.passes.scene import _loaded
from rendergraph.render import raytrace
from rendergraph.render.halftone import dot_radius_table
from rendergraph.render.lines import scene_topology
from rendergraph.scene import builtin_scene, load_scene
from rendergraph.scene.geometry import flatten
from rendergraph.scene.model import MeshObject
from rendergraph.scene.placement import translation
from rendergraph.scene.teapot import teapot_mesh
from rendergraph.scene.textures import load_texture

ROOT = Path(__file__).parent.parent

QUAD = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n"
BIGGER_QUAD = "v 0 0 0\nv 2 0 0\nv 2 2 0\nv 0 2 0\nf 1 2 3\nf 1 3 4\n"


def count(kind: str, what: str) -> int:
    return MEMO.stats().get(kind, {}).get(what, 0)


def scene_file(folder: Path, mesh_text: str = QUAD) -> Path:
    (folder / "quad.obj").write_text(mesh_text)
    doc = {"format": "rendergraph.scene", "version": 1,
           "camera": {"position": [0.5, 0.5, 3], "target": [0.5, 0.5, 0], "resolution": [16, 16]},
           "lights": [{"type": "directional", "direction": [0, 0, -1], "casts_shadows": True}],
           "objects": [{"mesh": "quad.obj"}]}
    (folder / "scene.json").write_text(json.dumps(doc))
    return folder / "scene.json"


def rewrite(path: Path, text: str) -> None:
    """Replace a file's content and make sure its mtime moves too (coarse clocks)."""
    st = path.stat()
    path.write_text(text)
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))


# -- loaded scenes -------------------------------------------------------------------------------


def test_a_second_run_finds_the_scene_and_the_bvh_in_the_memo(tmp_path):
    graph = Graph.load(ROOT / "graphs" / "shadow_reference.json")
    path = str(scene_file(tmp_path))
    Executor().run(graph, scene=path)
    scene_hits, bvh_hits = count("scene", "hits"), count("bvh", "hits")
    bvh_misses = count("bvh", "misses")
    Executor().run(graph, scene=path)  # a new executor: its output cache is empty, every node runs
    assert count("scene", "hits") > scene_hits
    assert count("bvh", "hits") > bvh_hits
    assert count("bvh", "misses") == bvh_misses  # nothing was built again


def test_a_held_scene_is_revalidated_and_an_edited_file_replaces_it(tmp_path):
    path = str(scene_file(tmp_path))
    first = _loaded(path, load_scene)
    hits, entries = count("scene", "hits"), count("scene", "entries")
    assert _loaded(path, load_scene) is first
    assert count("scene", "hits") == hits + 1
    # The scene file itself is unchanged: only the mesh it names is edited.
    rewrite(tmp_path / "quad.obj", BIGGER_QUAD)
    misses = count("scene", "misses")
    second = _loaded(path, load_scene)
    assert second is not first and count("scene", "misses") == misses + 1
    assert second.bounds()[1].tolist() == [2.0, 2.0, 0.0]
    assert count("scene", "entries") == entries  # the stale entry was replaced, not kept beside it
    assert _loaded(path, load_scene) is second


def test_a_held_scene_whose_file_is_gone_is_loaded_again_and_fails(tmp_path):
    path = str(scene_file(tmp_path))
    _loaded(path, load_scene)
    (tmp_path / "quad.obj").unlink()
    with pytest.raises(SceneFileNotFoundError, match="quad.obj"):
        _loaded(path, load_scene)


def test_the_scene_key_is_the_absolute_path(tmp_path, monkeypatch):
    path = scene_file(tmp_path)
    first = _loaded(str(path), load_scene)
    monkeypatch.chdir(tmp_path)
    assert _loaded("scene.json", load_scene) is first


# -- decoded textures ----------------------------------------------------------------------------


def test_a_texture_is_decoded_once_per_file_version(tmp_path):
    png = tmp_path / "t.png"
    Image.new("RGB", (4, 4), (255, 0, 0)).save(png)
    first = load_texture(png, srgb=True)
    hits = count("texture", "hits")
    assert load_texture(png, srgb=True) is first and count("texture", "hits") == hits + 1
    assert load_texture(png, srgb=False) is not first  # decoded differently: another entry
    st = png.stat()
    Image.new("RGB", (4, 4), (0, 0, 255)).save(png)
    os.utime(png, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    edited = load_texture(png, srgb=True)
    assert edited is not first and edited.levels[0][0, 0].tolist() == [0.0, 0.0, 1.0]


# -- BVHs, topology: keyed on content, not on objects ----------------------------------------------


def test_equal_geometries_share_a_bvh_and_a_topology():
    a, b = builtin_scene("teapot", resolution=3), builtin_scene("teapot", resolution=3)
    assert a.geometry() is not b.geometry()
    assert a.geometry().content_key() == b.geometry().content_key()
    assert raytrace.bvh_for(a) is raytrace.bvh_for(b)
    hits = count("topology", "hits")
    assert scene_topology(a) is scene_topology(b.with_resolution(8, 8))
    assert count("topology", "hits") >= hits + 1


def test_a_geometry_key_covers_object_space_positions_and_placement():
    # The same world-space triangle, once placed by its transform and once built in place:
    # the line topology welds in object space, so the two must not share a key.
    tri = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    face = np.array([[0, 1, 2]])
    normals = np.tile([0.0, 0.0, 1.0], (3, 1))
    placed = MeshObject("t", tri, face, normals, transform=translation([5.0, 0.0, 0.0]))
    built = MeshObject("t", tri + [5.0, 0.0, 0.0], face, normals)
    g_placed, g_built = flatten([placed]), flatten([built])
    np.testing.assert_array_equal(g_placed.positions, g_built.positions)
    assert g_placed.content_key() != g_built.content_key()
    assert flatten([placed]).content_key() == g_placed.content_key()


def test_an_object_changed_in_place_gets_a_new_bvh():
    # Objects without a content_key() are keyed by a digest of their triangles, never by id():
    # editing the arrays in place must not return the old accelerator.
    class Soup:
        def __init__(self) -> None:
            self.positions = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
            self.faces = np.array([[0, 1, 2]])

    soup = Soup()
    ray = ([[0.25, 0.25, 1.0]], [[0.0, 0.0, -1.0]])
    assert raytrace.first_hit_distance(soup, *ray).tolist() == [1.0]
    soup.positions[:, 2] = -1.0
    assert raytrace.first_hit_distance(soup, *ray).tolist() == [2.0]


# -- small derived tables ------------------------------------------------------------------------


def test_teapot_tessellations_and_halftone_tables_come_from_the_memo():
    teapot_mesh(5)
    hits = count("teapot", "hits")
    assert teapot_mesh(5) is teapot_mesh(5) and count("teapot", "hits") == hits + 2
    table = dot_radius_table(7.0, 30.0, False)
    hits = count("halftone_radius", "hits")
    assert dot_radius_table(7.0, 30.0, False) is table and count("halftone_radius", "hits") == hits + 1
    assert not table.flags.writeable
