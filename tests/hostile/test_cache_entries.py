"""Hostile disk-cache entries and cache directories through ``rendergraph run --cache``.

Rule: the disk cache is bound to its key and never stops a render.  An entry that is
truncated, edited, forged, copied over another key's file (a 4x4 ``tm.image`` over an 8x8
run's, ``gb.albedo`` where ``gb.normal`` belongs), of another layout, or not a regular file is
reported once -- one warning naming the entry and what is wrong -- discarded when it can be,
and recomputed; a cache directory that cannot be used (a file in its place or its parent's,
read-only, full) is reported once and the run goes on without it.  Either way the output is
pixel for pixel an uncached run's, and (where the damage could be deleted) the next run is
served from the repaired cache without a warning.  What the cache may ignore (entries of the
old layout, a killed writer's ``.partial`` file, a stray file) gives no warning at all.

Each case is a target entry, a damage, and the outcome class (corpus.py's RENDERED or
REPAIRED) with what the one warning must say.
"""

from __future__ import annotations

import errno
import hashlib
import io
import json
import os
import re
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

import rendergraph.atomic as atomic_mod
from rendergraph import Executor, Graph
from rendergraph.cache import MAGIC, DiskCache, output_key

from .conftest import run_cli
from .corpus import RENDERED, REPAIRED, TINY_GRAPH

GRAPHS = Path(__file__).resolve().parents[2] / "graphs"
#: The shadow graph, small: its shadow map is the resource whose entries are damaged.
SHADOW_ARGS = ("--set", "scene.width=8", "--set", "scene.height=8", "--set", "sun_map.resolution=64")


@dataclass
class Ctx:
    """What a damage works with: the cache, the target entry and a way to find others."""

    root: Path
    target: Path  # the entry to damage
    key: str  # its key
    entry_of: Callable[[str, tuple[str, ...]], Path]  # (output, extra args) -> entry path in a cache of that run
    other_root: Path  # a second cache, for entries of another run
    monkeypatch: pytest.MonkeyPatch


@dataclass(frozen=True)
class CacheCase:
    id: str
    damage: Callable[[Ctx], None]
    outcome: str
    expect: str = ""
    target: str = "tm.image"  # the output whose entry is damaged
    graph: str = "tiny"  # "tiny" or "shadow"
    request: tuple[str, ...] = ()  # --output NODE.PORT (the image written with -o)
    downstream: tuple[str, ...] = ()  # entries deleted so that the target is read
    heals: bool = True  # the next run is served from a repaired cache, without a warning
    cache_arg: str = ""  # --cache given as this path relative to tmp (default: the cache root)
    names: str = "entry"  # what the warning names: "entry" (the target's path) or "root"


# -- forging entries -----------------------------------------------------------------------------


def read_entry(path: Path) -> tuple[dict[str, Any], bytes]:
    raw = path.read_bytes()
    n = int.from_bytes(raw[40:44], "big")
    return json.loads(raw[44:44 + n]), raw[44 + n:]


def write_entry(path: Path, header: Any, payload: bytes, *, header_bytes: bytes | None = None,
                length: int | None = None, magic: bytes = MAGIC) -> None:
    head = header_bytes if header_bytes is not None else json.dumps(header, sort_keys=True,
                                                                    separators=(",", ":")).encode()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(magic + hashlib.sha256(head + payload).digest()
                     + (len(head) if length is None else length).to_bytes(4, "big") + head + payload)


def npz(compressed: bool = False, **arrays: Any) -> bytes:
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, **arrays)
    return buf.getvalue()


def _rewrite(fn: Callable[[dict[str, Any], bytes, Ctx], tuple[Any, bytes] | None]) -> Callable[[Ctx], None]:
    """Re-sign the target entry after ``fn`` edits its header (and maybe its payload)."""
    def damage(ctx: Ctx) -> None:
        header, payload = read_entry(ctx.target)
        out = fn(header, payload, ctx)
        if out is not None:
            header, payload = out
        write_entry(ctx.target, header, payload)
    return damage


def _bytes(fn: Callable[[bytes], bytes]) -> Callable[[Ctx], None]:
    def damage(ctx: Ctx) -> None:
        ctx.target.write_bytes(fn(ctx.target.read_bytes()))
    return damage


def _flip(offset: int) -> Callable[[bytes], bytes]:
    def fn(raw: bytes) -> bytes:
        b = bytearray(raw)
        b[offset] ^= 0x40
        return bytes(b)
    return fn


def _copy_from(output: str, args: tuple[str, ...] = ()) -> Callable[[Ctx], None]:
    """Copy the entry of ``output`` from a run with ``args`` over the target's file."""
    def damage(ctx: Ctx) -> None:
        shutil.copyfile(ctx.entry_of(output, args), ctx.target)
    return damage


def _rekeyed(output: str, args: tuple[str, ...] = ()) -> Callable[[Ctx], None]:
    """A forged entry: another output's entry, re-keyed to the target and re-signed."""
    def damage(ctx: Ctx) -> None:
        header, payload = read_entry(ctx.entry_of(output, args))
        header["key"] = ctx.key
        write_entry(ctx.target, header, payload)
    return damage


def _layout_1(ctx: Ctx) -> None:
    # What version 1 wrote: magic, the payload's checksum, an .npz with its metadata inside.
    _, payload = read_entry(ctx.target)
    with np.load(io.BytesIO(payload)) as z:
        data = z["data"]
    meta = np.frombuffer(json.dumps({"kind": "buffer"}).encode(), np.uint8)
    old = npz(__meta__=meta, data=data)
    ctx.target.write_bytes(b"RGCACHE1" + hashlib.sha256(old).digest() + old)


def _directory(ctx: Ctx) -> None:
    ctx.target.unlink()
    ctx.target.mkdir()
    (ctx.target / "inside").write_text("x")


def _symlink_to(output: str) -> Callable[[Ctx], None]:
    def damage(ctx: Ctx) -> None:
        ctx.target.unlink()
        ctx.target.symlink_to(ctx.entry_of(output, ()))
    return damage


def _symlink_loop(ctx: Ctx) -> None:
    ctx.target.unlink()
    ctx.target.symlink_to(ctx.target.name)


def _fifo(ctx: Ctx) -> None:
    ctx.target.unlink()
    os.mkfifo(ctx.target)


def _dev_zero(ctx: Ctx) -> None:
    ctx.target.unlink()
    ctx.target.symlink_to("/dev/zero")


def _shard_a_file(ctx: Ctx) -> None:
    shard = ctx.target.parent
    shutil.rmtree(shard)
    shard.write_text("not a directory")


def _root_a_file(ctx: Ctx) -> None:
    shutil.rmtree(ctx.root)
    ctx.root.write_text("not a directory")


def _parent_a_file(ctx: Ctx) -> None:
    (ctx.root.parent / "plainfile").write_text("a file where a directory should be")


def _v1_leftovers(ctx: Ctx) -> None:
    old = ctx.root / "v1" / ctx.key[:2] / f"{ctx.key}.rgc"
    old.parent.mkdir(parents=True)
    old.write_bytes(b"RGCACHE1" + b"\0" * 100)


def _partial_leftover(ctx: Ctx) -> None:
    (ctx.target.parent / f".{ctx.target.name}.partial.k2j1x").write_bytes(ctx.target.read_bytes()[:50])


def _stray_file(ctx: Ctx) -> None:
    (ctx.target.parent / "notes.txt").write_text("a stray file")
    (ctx.root / "v2" / "README").write_text("another")


def _delete(ctx: Ctx) -> None:
    ctx.target.unlink()


def _read_only(corrupt: bool) -> Callable[[Ctx], None]:
    """A read-only cache (the process may read but not create, rename or delete anything in it),
    simulated: tests run as root here, which permissions do not stop (``test_limits.py`` runs
    the real thing as an unprivileged user)."""
    def damage(ctx: Ctx) -> None:
        if corrupt:
            ctx.target.write_bytes(ctx.target.read_bytes()[:-20])
        else:
            shutil.rmtree(ctx.root)
            ctx.root.mkdir()
        real_mkstemp, real_unlink = atomic_mod.tempfile.mkstemp, Path.unlink
        root = str(ctx.root)

        def mkstemp(*args: Any, dir: Any = None, **kw: Any) -> Any:  # noqa: A002 - the real parameter name
            if str(dir).startswith(root):
                raise PermissionError(errno.EACCES, "Permission denied", str(dir))
            return real_mkstemp(*args, dir=dir, **kw)

        def unlink(self: Path, missing_ok: bool = False) -> None:
            if str(self).startswith(root):
                raise PermissionError(errno.EACCES, "Permission denied", str(self))
            real_unlink(self, missing_ok=missing_ok)

        real_mkdir = Path.mkdir

        def mkdir(self: Path, *args: Any, **kw: Any) -> None:
            if str(self).startswith(root) and not self.is_dir():
                raise PermissionError(errno.EACCES, "Permission denied", str(self))
            real_mkdir(self, *args, **kw)

        ctx.monkeypatch.setattr(atomic_mod.tempfile, "mkstemp", mkstemp)
        ctx.monkeypatch.setattr(Path, "unlink", unlink)
        ctx.monkeypatch.setattr(Path, "mkdir", mkdir)
    return damage


def _write_fails(code: int) -> Callable[[Ctx], None]:
    """Every entry write fails with ``code`` as the data is written (ENOSPC, EFBIG, EIO ...):
    cache entries are not fsynced, so a full disk or a size limit shows in ``write``."""
    def damage(ctx: Ctx) -> None:
        ctx.target.unlink()  # so the output is recomputed and stored

        root = str(ctx.root)

        class Failing:
            def __init__(self, fh) -> None:  # noqa: ANN001 - the real file
                self.fh = fh

            def __enter__(self) -> Failing:
                return self

            def __exit__(self, *exc: object) -> None:
                self.fh.close()

            def write(self, data: bytes) -> int:
                raise OSError(code, os.strerror(code))

            def flush(self) -> None:
                self.fh.flush()

        def failing_open(path, mode="r", *args, **kwargs):  # noqa: ANN001, ANN202
            fh = open(path, mode, *args, **kwargs)
            return Failing(fh) if "w" in mode and str(path).startswith(root) else fh  # the cache's files only

        ctx.monkeypatch.setattr(atomic_mod, "open", failing_open, raising=False)
    return damage


def _cases() -> list[CacheCase]:
    c = [
        CacheCase("valid", lambda ctx: None, RENDERED),
        CacheCase("entry-deleted", _delete, RENDERED),
        CacheCase("layout-1-entries-beside-ignored", _v1_leftovers, RENDERED),
        CacheCase("killed-writers-partial-file-ignored", _partial_leftover, RENDERED),
        CacheCase("stray-files-ignored", _stray_file, RENDERED),
        CacheCase("truncated-to-half", _bytes(lambda raw: raw[: len(raw) // 2]), REPAIRED,
                  r"(fails its checksum|is truncated)"),
        CacheCase("truncated-to-12-bytes", _bytes(lambda raw: raw[:12]), REPAIRED, r"has no valid header"),
        CacheCase("empty", _bytes(lambda raw: b""), REPAIRED, r"has no valid header"),
        CacheCase("random-bytes", _bytes(lambda raw: np.random.default_rng(3).integers(0, 256, len(raw), np.uint8)
                                         .tobytes()), REPAIRED, r"has no valid header"),
        CacheCase("payload-byte-flipped", _bytes(_flip(-30)), REPAIRED, r"fails its checksum"),
        CacheCase("header-byte-flipped", _bytes(_flip(60)), REPAIRED, r"fails its checksum"),
        CacheCase("checksum-byte-flipped", _bytes(_flip(12)), REPAIRED, r"fails its checksum"),
        CacheCase("layout-1-entry-in-its-place", _layout_1, REPAIRED,
                  r"was written by another version of rendergraph \(magic b'RGCACHE1', expected b'RGCACHE2'\)"),
        CacheCase("copied-from-a-4x4-run", _copy_from("tm.image", ("--set", "scene.width=4", "--set",
                                                                   "scene.height=4")), REPAIRED,
                  r"holds the entry of another key \([0-9a-f]{12}\.\.\.\): it was copied or renamed"),
        CacheCase("albedo-where-normals-belong", _copy_from("gb.albedo"), REPAIRED,
                  r"for node 'gb' output 'normal' holds the entry of another key", target="gb.normal",
                  request=("gb.normal",)),
        CacheCase("symlink-to-another-entry", _symlink_to("gb.albedo"), REPAIRED, r"holds the entry of another key",
                  target="gb.normal", request=("gb.normal",)),
        CacheCase("forged-albedo-re-keyed-as-normal", _rekeyed("gb.albedo"), REPAIRED,
                  r"holds float32x3 albedo/none, expected float32x3 normal/view", target="gb.normal",
                  request=("gb.normal",)),
        CacheCase("header-shape-disagrees", _rewrite(lambda h, p, ctx: h["arrays"]["data"].update(shape=[4, 4, 3])),
                  REPAIRED, r"holds array 'data' as uint8 \(8, 8, 3\), its header says uint8 \(4, 4, 3\)"),
        CacheCase("header-dtype-disagrees", _rewrite(lambda h, p, ctx: h["arrays"]["data"].update(dtype="<f4")),
                  REPAIRED, r"(declares \d+ bytes|holds array 'data' as uint8 .* its header says float32)"),
        CacheCase("header-declares-30-GB", _rewrite(lambda h, p, ctx: h["arrays"]["data"].update(
            shape=[100000, 100000, 3])), REPAIRED, r"declares 30000000000 bytes of arrays in a payload of \d+"),
        CacheCase("header-declares-an-object-array", _rewrite(lambda h, p, ctx: h["arrays"]["data"].update(
            dtype="|O")), REPAIRED, r"declares array 'data' as object"),
        CacheCase("pickled-payload", _rewrite(lambda h, p, ctx: (h, npz(data=np.array([{"x": 1}], dtype=object)))),
                  REPAIRED, r"(holds array|cannot be decoded \(ValueError: Object arrays cannot be loaded)"),
        CacheCase("compressed-payload", _rewrite(lambda h, p, ctx: (h, npz(True, data=np.zeros((8, 8, 3), np.uint8)))),
                  REPAIRED, r"has a compressed payload"),
        CacheCase("an-extra-array", _rewrite(lambda h, p, ctx: (
            {**h, "arrays": {**h["arrays"], "extra": {"shape": [1], "dtype": "|u1"}}},
            npz(data=np.zeros((8, 8, 3), np.uint8), extra=np.zeros(1, np.uint8)))), REPAIRED,
                  r"holds arrays \['data', 'extra'\], expected one 'data' array"),
        CacheCase("payload-arrays-not-the-headers", _rewrite(lambda h, p, ctx: (h, npz(x=np.zeros((8, 8, 3),
                                                                                             np.uint8)))),
                  REPAIRED, r"holds arrays \['x'\], its header lists \['data'\]"),
        CacheCase("payload-not-an-npz", _rewrite(lambda h, p, ctx: (h, b"PK" + b"\0" * 300)), REPAIRED,
                  r"payload that is not an \.npz"),
        CacheCase("nan-in-a-normal", _rewrite(lambda h, p, ctx: (h, npz(data=np.full((8, 8, 3), np.nan,
                                                                                  np.float32)))),
                  REPAIRED, r"does not match its type: 192 NaN or Inf value", target="gb.normal",
                  request=("gb.normal",)),
        CacheCase("header-not-json", lambda ctx: write_entry(ctx.target, None, read_entry(ctx.target)[1],
                                                             header_bytes=b"{not json"), REPAIRED,
                  r"has a header that is not JSON"),
        CacheCase("header-not-utf8", lambda ctx: write_entry(ctx.target, None, read_entry(ctx.target)[1],
                                                             header_bytes=b"\xff\xfe{}"), REPAIRED,
                  r"has a header that is not JSON"),
        CacheCase("header-a-list", _rewrite(lambda h, p, ctx: ([h], p)), REPAIRED,
                  r"has a header that is not a rendergraph cache entry's"),
        CacheCase("header-layout-3", _rewrite(lambda h, p, ctx: h.update(layout=3)), REPAIRED,
                  r"has layout 3, expected 2"),
        CacheCase("header-says-resource", _rewrite(lambda h, p, ctx: h.update(kind="resource")), REPAIRED,
                  r"holds a resource, expected uint8x3 srgb/none"),
        CacheCase("header-without-key", _rewrite(lambda h, p, ctx: h.pop("key") and None), REPAIRED,
                  r"has no key in its header"),
        CacheCase("header-spec-nonsense", _rewrite(lambda h, p, ctx: h.update(spec={"dtype": "complex"})), REPAIRED,
                  r"holds an unknown type \(.*\), expected uint8x3 srgb/none"),
        CacheCase("header-length-past-the-end", lambda ctx: write_entry(ctx.target, read_entry(ctx.target)[0],
                                                                        read_entry(ctx.target)[1],
                                                                        length=10 ** 9), REPAIRED,
                  r"is truncated \(its header is cut short\)"),
        CacheCase("entry-is-a-directory", _directory, REPAIRED,
                  r"is a directory, not a cache file; it was left in place, and the output is recomputed and not "
                  r"stored there", heals=False),
        CacheCase("entry-is-a-fifo", _fifo, REPAIRED, r"is not a regular file \(a pipe, a device\?\)", heals=False),
        CacheCase("entry-links-to-dev-zero", _dev_zero, REPAIRED, r"is not a regular file", heals=False),
        CacheCase("entry-is-a-symlink-loop", _symlink_loop, REPAIRED,
                  r"cannot be read: too many symbolic links \(a link loop\?\); it was left in place", heals=False),
        CacheCase("shard-directory-is-a-file", _shard_a_file, REPAIRED,
                  r"cannot be read: '.*/v2/[0-9a-f]{2}' is a file, not a directory; it was left in place",
                  heals=False),
        CacheCase("cache-dir-is-a-file", _root_a_file, REPAIRED,
                  r"the disk cache .* cannot be used: '.*' is a file, not a directory; the run goes on without it",
                  heals=False, names="root"),
        CacheCase("cache-dirs-parent-is-a-file", _parent_a_file, REPAIRED,
                  r"the disk cache .*plainfile/cache cannot be used: '.*plainfile' is a file, not a directory",
                  heals=False, cache_arg="plainfile/cache", names="root"),
        CacheCase("read-only-with-one-corrupt-entry", _read_only(True), REPAIRED,
                  r"fails its checksum .*; it could not be deleted \(permission denied\) and the output is "
                  r"recomputed; nothing is stored in the cache during this run", heals=False),
        CacheCase("read-only-and-empty", _read_only(False), REPAIRED,
                  r"cannot store entries in the disk cache .*: permission denied \(while writing .*\); nothing more "
                  r"is stored in it during this run, and the render goes on", heals=False, names="root"),
        CacheCase("disk-full-while-writing", _write_fails(errno.ENOSPC), REPAIRED,
                  r"cannot store entries in the disk cache .*: no space left on the device", heals=False,
                  names="root"),
        CacheCase("quota-exhausted-while-writing", _write_fails(errno.EDQUOT), REPAIRED,
                  r"cannot store entries in the disk cache .*: the disk quota is exhausted", heals=False,
                  names="root"),
        CacheCase("file-size-limit-while-writing", _write_fails(errno.EFBIG), REPAIRED,
                  r"cannot store cache entry .*: the file would be larger than the file-size limit .*; entries this "
                  r"large are not stored", heals=False),
        CacheCase("io-error-while-writing", _write_fails(errno.EIO), REPAIRED,
                  r"cannot store entries in the disk cache .*: an input/output error", heals=False, names="root"),
    ]
    # The same on a resource: the shadow map (its consumers' entries are deleted, so it is read).
    shadow = {"target": "sun_map.map", "graph": "shadow", "downstream": ("sun.visibility",)}
    c += [
        CacheCase("shadow-map-valid", lambda ctx: None, RENDERED, **shadow),
        CacheCase("shadow-map-truncated", _bytes(lambda raw: raw[:-100]), REPAIRED, r"fails its checksum", **shadow),
        CacheCase("shadow-map-from-a-128-map", _copy_from("sun_map.map", ("--set", "sun_map.resolution=128")),
                  REPAIRED, r"for node 'sun_map' output 'map' holds the entry of another key", **shadow),
        CacheCase("shadow-map-claims-another-type", _rewrite(lambda h, p, ctx: h.update(type="evil.module:Thing")),
                  REPAIRED, r"holds resource 'shadow_map' \(evil\.module:Thing\), expected resource shadow_map "
                            r"\(rendergraph\.render\.shadow_map:ShadowMap\)", **shadow),
        CacheCase("shadow-map-claims-another-resource", _rewrite(lambda h, p, ctx: h.update(resource="cryptomatte")),
                  REPAIRED, r"holds resource 'cryptomatte'", **shadow),
        CacheCase("shadow-map-a-buffer-entry", _copy_from("gb.normal"), REPAIRED, r"holds the entry of another key",
                  **shadow),
        CacheCase("shadow-map-meta-without-view", _rewrite(lambda h, p, ctx: h["meta"].pop("view") and None),
                  REPAIRED, r"cannot be decoded \(KeyError: 'view'\)", **shadow),
        CacheCase("shadow-map-depth-minus-inf", _rewrite(lambda h, p, ctx: (h, npz(depth=np.full(
            h["arrays"]["depth"]["shape"], -np.inf, np.float32)))), REPAIRED, r"shadow", **shadow),
    ]
    assert len({x.id for x in c}) == len(c)
    return c


CASES = _cases()


def _graph_args(case: CacheCase, graph_file: Path) -> list[str]:
    args = [str(graph_file)] + (list(SHADOW_ARGS) if case.graph == "shadow" else [])
    for ref in case.request:
        args += ["--output", ref]
    return args


@pytest.fixture(scope="module")
def graph_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("graphs")
    (d / "tiny.json").write_text(json.dumps(TINY_GRAPH))
    return {"tiny": d / "tiny.json", "shadow": GRAPHS / "shadow.json"}


@pytest.fixture(scope="module")
def references(graph_files: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[tuple, np.ndarray]:
    """Each distinct run's image without any cache."""
    d = tmp_path_factory.mktemp("refs")
    out: dict[tuple, np.ndarray] = {}
    for case in CASES:
        key = (case.graph, case.request)
        if key not in out:
            png = d / f"{len(out)}.png"
            r = run_cli("run", *_graph_args(case, graph_files[case.graph]), "-o", png, "-q")
            assert r.rc == 0, r.stderr
            out[key] = np.asarray(Image.open(png))
    return out


def _entry_finder(case: CacheCase, graph_files: dict[str, Path], other_root: Path) -> Callable[..., Path]:
    def entry_of(output: str, args: tuple[str, ...]) -> Path:
        base = list(SHADOW_ARGS) if case.graph == "shadow" else []
        run = run_cli("run", graph_files[case.graph], *base, *args, "--output", output, "--cache", other_root, "-q")
        assert run.rc == 0, run.stderr
        return DiskCache(other_root).path(_key(case, graph_files, output, [*base, *args]))
    return entry_of


def _key(case: CacheCase, graph_files: dict[str, Path], output: str, args: list[str]) -> str:
    overrides = [args[i + 1] for i, a in enumerate(args) if a == "--set"]
    node, port = output.split(".")
    keys = Executor().keys(Graph.load(graph_files[case.graph]), outputs=[output], overrides=overrides)
    return output_key(keys[node], port)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_cache_case(case: CacheCase, graph_files: dict[str, Path], references: dict[tuple, np.ndarray],
                    tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    root = tmp_path / "cache"
    args = _graph_args(case, graph_files[case.graph])
    first = run_cli("run", *args, "--cache", root, "-o", tmp_path / "first.png", "-q")
    assert first.rc == 0, first.stderr
    base = list(SHADOW_ARGS) if case.graph == "shadow" else []
    key = _key(case, graph_files, case.target, base)
    target = DiskCache(root).path(key)
    assert target.is_file(), "the first run stored the target entry"
    for ref in case.downstream:
        DiskCache(root).path(_key(case, graph_files, ref, base)).unlink()
    ctx = Ctx(root, target, key, _entry_finder(case, graph_files, tmp_path / "other"), tmp_path / "other",
              monkeypatch)
    case.damage(ctx)
    cache_arg = tmp_path / case.cache_arg if case.cache_arg else root
    image = tmp_path / "out.png"
    out = run_cli("run", *args, "--cache", cache_arg, "-o", image)
    where = f"case {case.id}: rc {out.rc}, stderr:\n{out.stderr}"
    assert out.rc == 0 and "Traceback" not in out.stderr and out.error_lines == [], where
    named = str(target) if case.names == "entry" else str(cache_arg)
    if case.outcome == RENDERED:
        assert out.warning_lines == [], where
    else:
        assert len(out.warning_lines) == 1, f"expected exactly one warning: {where}"
        warning = out.warning_lines[0]
        assert named in warning, f"the warning does not name {named}: {where}"
        assert re.search(case.expect, warning), f"{case.expect!r} not found: {where}"
        assert ".partial" not in warning and "Errno" not in warning, where
    # The output is the uncached run's, pixel for pixel.
    np.testing.assert_array_equal(np.asarray(Image.open(image)), references[(case.graph, case.request)],
                                  err_msg=case.id)
    if case.heals:
        monkeypatch.undo()
        again = run_cli("run", *args, "--cache", cache_arg, "-o", tmp_path / "again.png")
        assert again.rc == 0 and again.warning_lines == [], f"case {case.id}, third run:\n{again.stderr}"
        np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "again.png")),
                                      references[(case.graph, case.request)], err_msg=case.id)
        if case.damage is not _partial_leftover:
            assert DiskCache(root).verify() == {}, "every entry of the repaired cache is self-consistent"


def test_the_repaired_entry_is_served_without_running_anything(graph_files: dict[str, Path], tmp_path: Path) -> None:
    # After a swapped entry is discarded and recomputed, the next run runs nothing.
    root = tmp_path / "cache"
    graph = Graph.from_json(TINY_GRAPH)
    Executor(cache_dir=root).run(graph)
    Executor(cache_dir=tmp_path / "small").run(graph, overrides=["scene.width=4", "scene.height=4"])
    small = next((tmp_path / "small").rglob("*.rgc"))
    keys = Executor().keys(graph)
    shutil.copyfile(DiskCache(tmp_path / "small").path(output_key(Executor().keys(
        graph, overrides=["scene.width=4", "scene.height=4"])["tm"], "image")), DiskCache(root).path(
        output_key(keys["tm"], "image")))
    del small
    with pytest.warns(Warning, match="holds the entry of another key"):
        r = Executor(cache_dir=root).run(graph)
    assert r["tm.image"].shape == (8, 8, 3) and r.status("tm") == "ran"
    r = Executor(cache_dir=root).run(graph)
    assert r.status("tm") == "cached" and r.cache_events == []


def test_each_run_reports_its_own_cache_events(tmp_path: Path) -> None:
    # The event list belongs to one run: a second run of the same executor does not repeat it.
    graph = Graph.from_json(TINY_GRAPH)
    ex = Executor(cache_dir=tmp_path / "c")
    ex.run(graph)
    path = ex.disk.path(output_key(ex.keys(graph)["tm"], "image"))
    path.write_bytes(b"junk")
    ex2 = Executor(cache_dir=tmp_path / "c")
    with pytest.warns(Warning, match="no valid header"):
        first = ex2.run(graph)
    assert len(first.cache_events) == 1
    assert ex2.run(graph).cache_events == []


def test_a_key_collision_across_specs_is_a_miss_in_memory() -> None:
    # Rule: the memory cache never hands a value stored under one spec to a consumer of another.
    from rendergraph.buffers import ALBEDO, NORMAL_VIEW, SRGB8
    from rendergraph.cache import MemoryCache

    mc = MemoryCache(max_bytes=1 << 20)
    mc.put("k", np.zeros((2, 2, 3), np.float32), ALBEDO)
    assert mc.get("k", NORMAL_VIEW) is None and "k" not in mc  # dropped, never served
    mc.put("k", np.zeros((2, 2, 3), np.float32))  # stored without a spec: the array type is still checked
    assert mc.get("k", SRGB8) is None
    mc.put("k", np.zeros((2, 2, 3), np.float32), NORMAL_VIEW)
    assert mc.get("k", NORMAL_VIEW) is not None and mc.get("k") is not None


def test_a_redefined_pass_with_a_pinned_version_is_not_served_its_old_type(tmp_path: Path) -> None:
    # A notebook redefines a pass (same name and qualname) and changes its output's type but not
    # its hand-set version: the key is unchanged, and neither cache may hand the old value on.
    from dataclasses import dataclass as _dataclass

    from rendergraph import Output, Pass, param, register_pass
    from rendergraph.buffers import BufferSpec
    from rendergraph.registry import unregister_pass

    def define(channels: int) -> type:
        @register_pass("hostile_pinned")
        class Pinned(Pass):
            version = "1"
            out = Output(BufferSpec("float32", channels, "scalar"))

            @_dataclass(frozen=True)
            class Params:
                size: int = param(4, range=(1, 64))

            def run(self) -> dict[str, Any]:
                return {"out": np.full((self.params.size, self.params.size, channels), 0.5, np.float32)}
        return Pinned

    graph = Graph(name="pinned")
    graph.add("p", "hostile_pinned")
    graph.request("p.out")
    try:
        define(1)
        for cache_dir in (None, tmp_path / "disk"):
            ex = Executor(cache_dir=cache_dir)
            assert ex.run(graph)["p.out"].shape == (4, 4, 1)
            define(3)
            if cache_dir is not None:
                ex = Executor(cache_dir=cache_dir)  # a new process: only the disk cache remembers
            with pytest.warns(Warning) if cache_dir is not None else _no_warning():
                r = ex.run(graph)
            assert r["p.out"].shape == (4, 4, 3) and r.status("p") == "ran"
            define(1)
    finally:
        unregister_pass("hostile_pinned")


class _no_warning:  # noqa: N801 - a context manager used like pytest.warns
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> None:
        return None
