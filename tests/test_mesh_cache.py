"""The mesh cache (rendergraph.scene.meshcache): a cached load is the uncached load, exactly."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from rendergraph.cache import CacheWarning, DiskCache
from rendergraph.executor import Executor
from rendergraph.graph import Graph
from rendergraph.scene import load_scene
from rendergraph.scene import meshcache
from rendergraph.scene.meshcache import MeshCache
from rendergraph.scene.primitives import sphere

ROOT = Path(__file__).resolve().parent.parent


def write_obj(folder: Path, *, segments: int = 24, kd: str = "0.8 0.3 0.2", name: str = "ball") -> Path:
    """A UV sphere as OBJ with uv and normals, an MTL and two defects the loader repairs (a
    zero-area triangle, a normal of zero length)."""
    m = sphere(1.0, segments=segments, rings=segments // 2)
    normals = m.normals.copy()
    normals[3] = 0.0
    obj = folder / f"{name}.obj"
    with open(obj, "w") as fh:
        fh.write(f"mtllib {name}.mtl\nusemtl paint\n")
        fh.writelines(f"v {x:.9f} {y:.9f} {z:.9f}\n" for x, y, z in m.positions)
        fh.writelines(f"vt {u:.6f} {v:.6f}\n" for u, v in m.uv)
        fh.writelines(f"vn {x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in normals)
        faces = np.vstack([m.faces, [[0, 0, 1]]]) + 1
        fh.writelines(f"f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}\n" for a, b, c in faces)
    (folder / f"{name}.mtl").write_text(f"newmtl paint\nKd {kd}\nKs 0.1 0.1 0.1\nNs 20\n")
    return obj


def loaded(path: Path, cache) -> tuple:
    """``load_scene(path)`` and the warnings it issued, as ``(category, message)``."""
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        scene = load_scene(path, mesh_cache=cache)
    return scene, [(w.category, str(w.message)) for w in said]


def assert_same(a, b) -> None:
    assert a.content_key() == b.content_key()
    assert a.source_files == b.source_files
    assert len(a.objects) == len(b.objects)
    for x, y in zip(a.objects, b.objects):
        assert (x.name, x.material_index, x.source) == (y.name, y.material_index, y.source)
        for field in ("positions", "faces", "normals", "uv", "transform"):
            u, v = getattr(x, field), getattr(y, field)
            assert (u is None) == (v is None), field
            if u is not None:
                assert u.dtype == v.dtype and u.shape == v.shape and np.array_equal(u, v), field
    assert [m.describe() for m in a.materials] == [m.describe() for m in b.materials]
    assert np.array_equal(a.camera.position, b.camera.position) and a.camera.far == b.camera.far


@pytest.fixture
def no_parse(monkeypatch):
    """Make parsing a mesh file fail: what loads now comes from the cache."""
    def refuse(*args, **kwargs):
        raise AssertionError("the mesh file was parsed, not served from the cache")
    return lambda: monkeypatch.setattr(meshcache, "read_mesh_file", refuse)


def test_cached_load_is_the_uncached_load(tmp_path, no_parse):
    obj = write_obj(tmp_path)
    cache = MeshCache(tmp_path / "cache", min_bytes=0)
    plain, plain_said = loaded(obj, False)
    assert any("zero-area" in m for _, m in plain_said), "the fixture needs repairs"
    cold, cold_said = loaded(obj, cache)
    assert len(cache.entries()) == 1
    no_parse()
    warm, warm_said = loaded(obj, cache)
    for scene, said in ((cold, cold_said), (warm, warm_said)):
        assert_same(plain, scene)
        assert said == plain_said  # the repair warning again, word for word
    assert warm.objects[0].positions.flags.writeable is False


def test_a_scene_file_naming_the_mesh_twice(tmp_path, no_parse):
    obj = write_obj(tmp_path)
    scene_file = tmp_path / "two.json"
    scene_file.write_text(json.dumps({"format": "rendergraph.scene", "version": 1, "lights": [],
                                      "objects": [{"name": "a", "mesh": obj.name},
                                                  {"name": "b", "mesh": obj.name, "transform": {"translate": [3, 0, 0]}}]}))
    cache = MeshCache(tmp_path / "cache", min_bytes=0)
    plain, plain_said = loaded(scene_file, False)
    loaded(scene_file, cache)
    no_parse()
    warm, warm_said = loaded(scene_file, cache)
    assert_same(plain, warm)
    assert warm_said == plain_said


def test_an_edited_mesh_or_mtl_misses(tmp_path):
    obj = write_obj(tmp_path)
    cache = MeshCache(tmp_path / "cache", min_bytes=0)
    first, _ = loaded(obj, cache)
    write_obj(tmp_path, segments=16)  # the mesh changes
    second, _ = loaded(obj, cache)
    assert len(second.objects[0].positions) != len(first.objects[0].positions)
    assert_same(loaded(obj, False)[0], second)
    (tmp_path / "ball.mtl").write_text("newmtl paint\nKd 0.1 0.9 0.1\n")  # only the MTL changes
    third, _ = loaded(obj, cache)
    assert third.materials[0].diffuse.tolist() == [0.1, 0.9, 0.1]
    assert_same(loaded(obj, False)[0], third)


def test_a_moved_folder_still_hits(tmp_path, no_parse):
    a = tmp_path / "a"
    a.mkdir()
    write_obj(a)
    cache = MeshCache(tmp_path / "cache", min_bytes=0)
    loaded(a / "ball.obj", cache)
    b = tmp_path / "b"
    a.rename(b)
    plain, _ = loaded(b / "ball.obj", False)
    no_parse()
    warm, _ = loaded(b / "ball.obj", cache)
    assert_same(plain, warm)  # paths (the MTL's, source_files) are the new folder's


def test_a_damaged_entry_is_discarded_and_the_file_loaded_again(tmp_path):
    obj = write_obj(tmp_path)
    cache = MeshCache(tmp_path / "cache", min_bytes=0)
    loaded(obj, cache)
    (entry, _), = cache.entries()
    raw = bytearray(entry.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    entry.write_bytes(bytes(raw))
    scene, said = loaded(obj, MeshCache(tmp_path / "cache", min_bytes=0))
    assert_same(loaded(obj, False)[0], scene)
    damaged = [m for c, m in said if c is CacheWarning]
    assert len(damaged) == 1 and "fails its checksum" in damaged[0] and str(obj) in damaged[0]
    assert len(cache.entries()) == 1 and entry.read_bytes() != bytes(raw)  # stored afresh


def test_loads_that_fell_back_are_not_stored(tmp_path):
    obj = write_obj(tmp_path)
    (tmp_path / "ball.mtl").write_text("newmtl paint\nKd 0.5 0.5 0.5\nmap_Kd missing.png\n")
    cache = MeshCache(tmp_path / "cache", min_bytes=0)
    for _ in range(2):  # the fallback warning comes from a real load every time
        _, said = loaded(obj, cache)
        assert any("missing.png" in m for _, m in said)
    assert cache.entries() == []


def test_small_files_are_not_stored(tmp_path):
    obj = write_obj(tmp_path, segments=8)
    cache = MeshCache(tmp_path / "cache")  # the default min_bytes
    loaded(obj, cache)
    assert obj.stat().st_size < meshcache.MIN_BYTES and cache.entries() == []


def test_least_recently_used_entries_go_first(tmp_path):
    cache = MeshCache(tmp_path / "cache", min_bytes=0)
    paths = []
    for i in range(3):
        folder = tmp_path / f"m{i}"
        folder.mkdir()
        paths.append(write_obj(folder, segments=24 + 8 * i))
        loaded(paths[-1], cache)
    sizes = {p.stem: st.st_size for p, st in cache.entries()}
    assert len(sizes) == 3
    by_age = sorted(cache.entries(), key=lambda e: e[1].st_mtime_ns)
    os.utime(by_age[0][0], ns=(1, 1))  # the first stored: used long ago
    os.utime(by_age[1][0], ns=(2, 2))
    cache.max_bytes = sum(sizes.values()) - 1
    assert cache.evict() == 1
    left = {p.stem for p, _ in cache.entries()}
    assert by_age[0][0].stem not in left and by_age[1][0].stem in left


def test_the_switch_and_the_default_location(tmp_path, monkeypatch):
    obj = write_obj(tmp_path)
    monkeypatch.setenv("RENDERGRAPH_CACHE_DIR", str(tmp_path / "user"))
    monkeypatch.setattr(meshcache, "MIN_BYTES", 0)
    meshcache._user_cache.cache_clear()
    try:
        monkeypatch.setenv("RENDERGRAPH_MESH_CACHE", "off")
        assert meshcache.cache_from_env() is None
        loaded(obj, None)
        assert not (tmp_path / "user").exists()
        monkeypatch.delenv("RENDERGRAPH_MESH_CACHE")
        monkeypatch.setenv("RENDERGRAPH_MESH_CACHE_MB", "12")
        cache = meshcache.cache_from_env()
        assert cache.disk.root == tmp_path / "user" / "meshes" and cache.max_bytes == 12 << 20
        cache.min_bytes = 0
        loaded(obj, None)
        assert len(cache.entries()) == 1
        loaded(obj, False)  # the API's off switch
        monkeypatch.delenv("RENDERGRAPH_CACHE_DIR")
        monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
        assert meshcache.user_cache_dir() == tmp_path / "xdg" / "rendergraph"
    finally:
        meshcache._user_cache.cache_clear()


def test_an_unusable_cache_directory_costs_one_warning(tmp_path):
    obj = write_obj(tmp_path)
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("a file where the cache should be")
    cache = MeshCache(blocker / "meshes", min_bytes=0)
    plain, plain_said = loaded(obj, False)
    extra = []
    for _ in range(2):
        scene, said = loaded(obj, cache)
        assert_same(plain, scene)
        extra.append([w for w in said if w not in plain_said])
    assert len(extra[0]) == 1 and extra[0][0][0] is CacheWarning and "cannot be used" in extra[0][0][1]
    assert extra[1] == []  # once per cache, not once per load


def test_the_runs_disk_cache_holds_the_entries(tmp_path, monkeypatch):
    obj = write_obj(tmp_path, segments=96)  # past MIN_BYTES
    assert obj.stat().st_size >= meshcache.MIN_BYTES
    g = Graph.from_json({"format": "rendergraph.graph", "version": 1, "scene": str(obj),
                         "nodes": [{"id": "scene", "pass": "scene", "params": {"width": 8, "height": 8}},
                                   {"id": "gbuffer", "pass": "gbuffer", "inputs": {"scene": "scene.scene"}}],
                         "outputs": ["gbuffer.depth"]})
    Executor(cache_dir=tmp_path / "run-cache").run(g)
    ours = MeshCache(DiskCache(tmp_path / "run-cache"))
    keys = {p.stem for p, _ in ours.entries()}
    digest = meshcache._sha256(obj)
    assert meshcache.entry_key(digest, ".obj", "flat", str(tmp_path / "run-cache")) in keys


CHILD = """
import json, sys
from rendergraph.scene import load_scene
scene = load_scene(sys.argv[1])
print(json.dumps({"key": scene.content_key(), "parsed": "trimesh" in sys.modules}))
"""


def test_a_second_process_hits(tmp_path):
    obj = write_obj(tmp_path, segments=96)
    assert obj.stat().st_size >= meshcache.MIN_BYTES
    env = dict(os.environ, RENDERGRAPH_CACHE_DIR=str(tmp_path / "user"), PYTHONPATH=str(ROOT))
    env.pop("RENDERGRAPH_MESH_CACHE", None)
    runs = [json.loads(subprocess.run([sys.executable, "-c", CHILD, str(obj)], env=env, capture_output=True,
                                      text=True, check=True).stdout) for _ in range(2)]
    assert runs[0]["parsed"] and not runs[1]["parsed"]  # the second never imported trimesh
    assert runs[0]["key"] == runs[1]["key"] == load_scene(obj, mesh_cache=False).content_key()
