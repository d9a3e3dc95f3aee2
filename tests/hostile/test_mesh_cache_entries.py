"""Hostile mesh-cache entries: whatever is in the entry's place, the mesh loads as from its file.

Each case damages the one entry a load stored (or puts something else where it lives), then
loads again with a fresh cache object (a new process, as far as the cache can tell): the scene
must equal the uncached load, exactly one CacheWarning must name the entry and say what is
wrong with it, and a damaged file must be replaced by a good entry (a directory in its place is
left alone, and the load is not stored there).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from rendergraph.cache import CacheWarning
from rendergraph.scene import load_scene
from rendergraph.scene.meshcache import MeshCache
from rendergraph.scene.primitives import sphere


def _obj(folder: Path, segments: int = 20, name: str = "ball") -> Path:
    m = sphere(1.0, segments=segments, rings=segments // 2)
    p = folder / f"{name}.obj"
    with open(p, "w") as fh:
        fh.writelines(f"v {x:.9f} {y:.9f} {z:.9f}\n" for x, y, z in m.positions)
        fh.writelines(f"f {a} {b} {c}\n" for a, b, c in m.faces + 1)
    return p


def _flip(raw: bytes, at: int) -> bytes:
    out = bytearray(raw)
    out[at] ^= 0x01
    return bytes(out)


def _other_key(tmp: Path) -> bytes:
    """A good entry of another mesh, copied over this one's file."""
    folder = tmp / "other"
    folder.mkdir()
    cache = MeshCache(tmp / "other-cache", min_bytes=0)
    load_scene(_obj(folder, segments=12, name="other"), mesh_cache=cache)
    (entry, _), = cache.entries()
    return entry.read_bytes()


CASES = {  # id -> (new bytes from (old bytes, tmp), what the warning says)
    "truncated": (lambda raw, tmp: raw[:len(raw) // 2], "fails its checksum"),
    "empty": (lambda raw, tmp: b"", "no valid header"),
    "header-cut": (lambda raw, tmp: raw[:20], "no valid header"),
    "payload-bit": (lambda raw, tmp: _flip(raw, len(raw) - 100), "fails its checksum"),
    "checksum-bit": (lambda raw, tmp: _flip(raw, 10), "fails its checksum"),
    "foreign": (lambda raw, tmp: os.urandom(4096), "no valid header"),
    "old-layout": (lambda raw, tmp: b"RGCACHE1" + raw[8:], "another version"),
    "another-key": (lambda raw, tmp: _other_key(tmp), "another key"),
}


def _load(path: Path, cache) -> tuple:
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        scene = load_scene(path, mesh_cache=cache)
    return scene, [w for w in said if w.category is CacheWarning]


def _same(a, b) -> None:
    assert a.content_key() == b.content_key()
    for x, y in zip(a.objects, b.objects, strict=True):
        for field in ("positions", "faces", "normals"):
            assert np.array_equal(getattr(x, field), getattr(y, field))


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_damaged_entry_is_never_trusted(tmp_path, case):
    obj = _obj(tmp_path)
    root = tmp_path / "cache"
    load_scene(obj, mesh_cache=MeshCache(root, min_bytes=0))
    (entry, _), = MeshCache(root).entries()
    good = entry.read_bytes()
    damage, says = CASES[case]
    entry.write_bytes(damage(good, tmp_path))
    scene, said = _load(obj, MeshCache(root, min_bytes=0))
    _same(load_scene(obj, mesh_cache=False), scene)
    assert len(said) == 1, [str(w.message) for w in said]
    message = str(said[0].message)
    assert str(entry) in message and says in message and "discarded" in message
    assert entry.read_bytes() == good  # stored afresh, the same bytes
    again, said = _load(obj, MeshCache(root, min_bytes=0))
    _same(scene, again)
    assert said == []


def test_a_directory_in_the_entrys_place(tmp_path):
    obj = _obj(tmp_path)
    root = tmp_path / "cache"
    load_scene(obj, mesh_cache=MeshCache(root, min_bytes=0))
    (entry, _), = MeshCache(root).entries()
    entry.unlink()
    entry.mkdir()
    (entry / "x").write_text("not ours")
    scene, said = _load(obj, MeshCache(root, min_bytes=0))
    _same(load_scene(obj, mesh_cache=False), scene)
    assert len(said) == 1 and "is a directory" in str(said[0].message)
    assert (entry / "x").read_text() == "not ours"


def test_a_wrong_but_well_formed_payload(tmp_path):
    """An entry whose checksum holds but whose arrays are not a mesh's (another version's
    metadata, a part without faces): decoded, refused, discarded, reloaded."""
    from rendergraph.scene import meshcache

    obj = _obj(tmp_path)
    root = tmp_path / "cache"
    cache = MeshCache(root, min_bytes=0)
    load_scene(obj, mesh_cache=cache)
    (entry, _), = cache.entries()
    key = entry.stem
    value = cache.disk.get(key, meshcache.MESH_FILE)
    broken = meshcache.CachedMeshFile(value.parts, {}, ((obj, "0" * 64),), (), None)
    real = meshcache.CachedMeshFile.to_payload

    def payload(self):
        arrays, meta = real(self)
        meta["version"] = 99
        return arrays, meta

    meshcache.CachedMeshFile.to_payload = payload
    try:
        cache.disk.put(key, broken, meshcache.MESH_FILE)
    finally:
        meshcache.CachedMeshFile.to_payload = real
    scene, said = _load(obj, MeshCache(root, min_bytes=0))
    _same(load_scene(obj, mesh_cache=False), scene)
    assert len(said) == 1 and "version 99" in str(said[0].message)
