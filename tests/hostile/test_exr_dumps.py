"""Hostile EXR dumps through every reader: the ``exr`` source, ``compare``, ``read_dump`` and ``inspect``.

Rule: a dump that was edited, cut short or forged -- channels renamed or removed, a ``ports``
header that is not JSON, is a list, names an unknown dtype or resource, channels of different
sizes, values its type forbids, a multi-layer file missing a node, a Cryptomatte header that
lies, random bytes named ``.exr`` -- is a clean :class:`~rendergraph.errors.ExrError` naming
the file and the problem (CLI: exit 2, one line); what a reader may ignore (an extra channel,
an extra header key) reads as before.  Never ``KeyError``, ``JSONDecodeError``,
``AttributeError``, and never a buffer its type forbids handed on.

Each case is a base dump (made once per module by a real run) and an edit, with the outcome
each reader must have.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rendergraph import Executor, Graph
from rendergraph.dump import read_dump
from rendergraph.errors import ExrError, RenderGraphError
from rendergraph.exr import ExrPart, read_exr_parts, write_exr_parts
from rendergraph.resources import known_resources

from .conftest import run_cli
from .corpus import ERROR, RENDERED, TINY_GRAPH

GRAPHS = Path(__file__).resolve().parents[2] / "graphs"

#: Readers a case goes through.
EXR_SOURCE, COMPARE, READ_DUMP, INSPECT = "exr-source", "compare", "read_dump", "inspect"


@dataclass
class Parts:
    """An EXR file's parts, editable: ``parts[i]`` is ``{"name", "channels", "header", "attributes"}``."""

    parts: list[dict[str, Any]]

    @property
    def first(self) -> dict[str, Any]:
        return self.parts[0]

    def ports(self, key: str = "ports") -> dict[str, Any]:
        return json.loads(self.first["header"][key])

    def set_ports(self, ports: Any, key: str = "ports") -> None:
        self.first["header"][key] = ports if isinstance(ports, str) else json.dumps(ports)


def rewrite(src: Path, dst: Path, edit: Callable[[Parts], None]) -> None:
    parts = Parts([{"name": p.name, "channels": dict(p.channels), "header": dict(p.header),
                    "attributes": dict(p.attributes)} for p in read_exr_parts(src)])
    edit(parts)
    write_exr_parts(dst, [ExrPart(p["name"], p["channels"], p["header"], p["attributes"]) for p in parts.parts])


@dataclass(frozen=True)
class DumpCase:
    """One hostile dump: the base file, how it is damaged, and each reader's outcome class."""

    id: str
    base: str  # "gb", "tm", "multi", "crypto", "shadow"
    edit: Callable[[Parts], None] | Callable[[Path], None] | None
    outcome: str
    expect: str = ""
    raw: bool = False  # edit(path) works on the file itself, not on its parts
    node: str = ""  # the exr source's node parameter (multi-layer files)
    readers: tuple[str, ...] = (EXR_SOURCE, READ_DUMP, COMPARE)
    outcomes: dict[str, str] = field(default_factory=dict)  # a reader whose outcome differs

    def outcome_for(self, reader: str) -> str:
        return self.outcomes.get(reader, self.outcome)


#: The port each base's consumer graph requests (an image port where there is one).
PORT = {"gb": "normal", "tm": "image", "multi": "normal", "crypto": "object", "shadow": "map"}


def _ports_edit(fn: Callable[[dict[str, Any]], Any], key: str = "ports") -> Callable[[Parts], None]:
    def edit(p: Parts) -> None:
        ports = p.ports(key)
        out = fn(ports)  # edits in place, or returns replacement text
        p.set_ports(out if isinstance(out, str) else ports, key)
    return edit


def _rename(old: str, new: str) -> Callable[[Parts], None]:
    def edit(p: Parts) -> None:
        for part in p.parts:
            if old in part["channels"]:
                part["channels"] = {new if k == old else k: v for k, v in part["channels"].items()}
    return edit


def _drop(name: str) -> Callable[[Parts], None]:
    def edit(p: Parts) -> None:
        for part in p.parts:
            part["channels"].pop(name, None)
    return edit


def _poke(name: str, value: float, everywhere: bool = False) -> Callable[[Parts], None]:
    def edit(p: Parts) -> None:
        for part in p.parts:
            if name in part["channels"]:
                a = np.array(part["channels"][name], dtype=np.float32)
                if everywhere:
                    a[...] = value
                else:
                    a[0, 0] = value
                part["channels"][name] = a
    return edit


def _header(key: str, value: Any) -> Callable[[Parts], None]:
    def edit(p: Parts) -> None:
        if value is None:
            del p.first["header"][key]
        else:
            p.first["header"][key] = value
    return edit


def _split_sizes(p: Parts) -> None:
    # normal.Y moves to a second part of another size: the port's channels disagree in size.
    chans = p.first["channels"]
    small = np.zeros((4, 4), np.float32)
    del chans["normal.Y"]
    p.parts.append({"name": "small", "channels": {"normal.Y": small}, "header": {}, "attributes": {}})
    p.first["name"] = "main"


def _attr(fn: Callable[[dict[str, Any]], None]) -> Callable[[Parts], None]:
    def edit(p: Parts) -> None:
        fn(p.first["attributes"])
    return edit


def _crypto_attr(suffix: str, value: str) -> Callable[[Parts], None]:
    def fn(attrs: dict[str, Any]) -> None:
        for k in list(attrs):
            if k.startswith("cryptomatte/") and k.endswith("/" + suffix) and attrs[k.replace(suffix, "name")] \
                    == "CryptoObject":
                attrs[k] = value
    return _attr(fn)


def _truncate(n: int | None) -> Callable[[Path], None]:
    def edit(path: Path) -> None:
        raw = path.read_bytes()
        path.write_bytes(raw[: len(raw) // 2 if n is None else n])
    return edit


def _random_bytes(path: Path) -> None:
    path.write_bytes(np.random.default_rng(5).integers(0, 256, 3000, dtype=np.uint8).tobytes())


def _magic_then_garbage(path: Path) -> None:
    path.write_bytes(b"v/1\x01" + np.random.default_rng(6).integers(0, 256, 3000, dtype=np.uint8).tobytes())


def _empty(path: Path) -> None:
    path.write_bytes(b"")


def _directory(path: Path) -> None:
    path.unlink()
    path.mkdir()


def _fifo(path: Path) -> None:
    path.unlink()
    os.mkfifo(path)


def _spec(port: str, **changes: Any) -> Callable[[Parts], None]:
    def fn(ports: dict[str, Any]) -> None:
        ports[port]["spec"].update(changes)
    return _ports_edit(fn)


def _cases() -> list[DumpCase]:
    c = []
    gb_only = (EXR_SOURCE, READ_DUMP, COMPARE)
    c += [
        DumpCase("gb-valid", "gb", None, RENDERED),
        DumpCase("gb-extra-channel-ignored", "gb", lambda p: p.first["channels"].update(
            {"junk.Y": np.zeros_like(p.first["channels"]["normal.X"])}), RENDERED),
        DumpCase("gb-extra-header-key-ignored", "gb", _header("comment", "edited by hand"), RENDERED),
        DumpCase("gb-ports-extra-key-ignored", "gb", _ports_edit(lambda ports: ports["normal"].update(note=1)),
                 RENDERED),
        DumpCase("gb-channel-renamed", "gb", _rename("normal.X", "normal.Q"), ERROR,
                 r"port 'normal' lists channel\(s\) the file lacks: normal\.X"),
        DumpCase("gb-channel-removed", "gb", _drop("depth.Z"), ERROR, r"port 'depth' lists channel\(s\) the file "
                                                                       r"lacks: depth\.Z"),
        DumpCase("gb-ports-not-json", "gb", _header("ports", "{not json"), ERROR,
                 r"header 'ports' is not valid JSON: line 1, column 2"),
        DumpCase("gb-ports-a-list", "gb", _header("ports", "[1, 2]"), ERROR,
                 r"header 'ports' must be a JSON object of ports, got a list"),
        DumpCase("gb-ports-a-number", "gb", _header("ports", "7"), ERROR, r"must be a JSON object of ports, got a "
                                                                          r"number"),
        DumpCase("gb-ports-an-int-attribute", "gb", _header("ports", 7), ERROR, r"header 'ports' is a int, not JSON"),
        DumpCase("gb-ports-nested-5000", "gb", _header("ports", "[" * 5000 + "]" * 5000), ERROR,
                 r"not valid JSON: line 1, column \d+: JSON nested deeper than 256 levels"),
        DumpCase("gb-ports-nan", "gb", _ports_edit(lambda ports: json.dumps(ports).replace('"float32"', "NaN", 1)),
                 ERROR, r"not valid JSON: .*NaN is not a JSON number"),
        DumpCase("gb-ports-duplicate-key", "gb", _ports_edit(lambda ports: '{"normal": 1, "normal": 2}'), ERROR,
                 r"not valid JSON: key 'normal' appears twice"),
        DumpCase("gb-port-entry-a-string", "gb", _ports_edit(lambda ports: ports.update(normal="normal")), ERROR,
                 r"describes port 'normal' as a string without a 'spec' object"),
        DumpCase("gb-port-without-channels", "gb", _ports_edit(lambda ports: ports["normal"].pop("channels")), ERROR,
                 r"gives port 'normal' no list of channel names"),
        DumpCase("gb-port-channels-not-strings", "gb", _ports_edit(lambda ports: ports["normal"].update(
            channels=[1, 2, 3])), ERROR, r"gives port 'normal' no list of channel names"),
        DumpCase("gb-unknown-dtype", "gb", _spec("normal", dtype="float64"), ERROR,
                 r"port 'normal' has a type this version cannot read: unknown buffer dtype 'float64'"),
        DumpCase("gb-unknown-semantic", "gb", _spec("normal", semantic="sparkle"), ERROR,
                 r"unknown buffer semantic 'sparkle'"),
        DumpCase("gb-spec-missing-field", "gb", _ports_edit(lambda ports: ports["normal"]["spec"].pop("dtype") and None), ERROR,
                 r"port 'normal' has a type this version cannot read: dtype"),
        DumpCase("gb-channels-disagree-with-spec", "gb", _spec("normal", channels=4), ERROR,
                 r"port 'normal' is a float32x4 normal/view but lists 3 channel\(s\)"),
        DumpCase("gb-unknown-resource", "gb", _ports_edit(lambda ports: ports["normal"].update(
            spec={"kind": "resource", "name": "hologram"})), ERROR, r"unknown resource kind 'hologram'"),
        DumpCase("gb-claims-a-shadow-map", "gb", _ports_edit(lambda ports: ports["normal"].update(
            spec={"kind": "resource", "name": "shadow_map"})), ERROR,
                 r"port 'normal' \(resource shadow_map\) does not decode: KeyError: 'arrays'"),
        DumpCase("gb-claims-the-scene", "gb", _ports_edit(lambda ports: ports["normal"].update(
            spec={"kind": "resource", "name": "scene"})), ERROR,
                 r"port 'normal' claims a resource scene, which cannot be read from a file"),
        DumpCase("gb-unknown-encoding", "gb", _ports_edit(lambda ports: ports["normal"].update(encoding="zstd")),
                 ERROR, r"port 'normal'.*unknown encoding 'zstd'"),
        DumpCase("gb-nan-in-normal", "gb", _poke("normal.X", np.nan), ERROR,
                 r"port 'normal' does not hold a valid float32x3 normal/view: 1 NaN or Inf value"),
        DumpCase("gb-inf-in-position", "gb", _poke("position.Z", np.inf), ERROR,
                 r"port 'position' does not hold a valid float32x3 position/view: 1 NaN or Inf"),
        DumpCase("gb-minus-inf-depth", "gb", _poke("depth.Z", -np.inf), ERROR,
                 r"port 'depth' does not hold a valid .*: 1 NaN or -inf"),
        DumpCase("gb-ids-not-integers", "gb", _poke("object_id.Y", 0.5), ERROR,
                 r"port 'object_id'.*integer ids stored as values that are not integers"),
        DumpCase("gb-ids-beyond-int32", "gb", _poke("object_id.Y", 1e10), ERROR,
                 r"port 'object_id'.*ids in \[-1, 10000000000\] do not fit int32"),
        DumpCase("gb-channel-sizes-disagree", "gb", _split_sizes, ERROR,
                 r"port 'normal' has channels of different sizes"),
        DumpCase("gb-truncated", "gb", _truncate(None), ERROR, r"cannot be read \(truncated or corrupt file\)",
                 raw=True),
        DumpCase("gb-truncated-in-header", "gb", _truncate(40), ERROR, r"the header cannot be read", raw=True),
        DumpCase("gb-random-bytes", "gb", _random_bytes, ERROR, r"not an OpenEXR file", raw=True),
        DumpCase("gb-magic-then-garbage", "gb", _magic_then_garbage, ERROR, r"the header cannot be read", raw=True),
        DumpCase("gb-empty", "gb", _empty, ERROR, r"the file is empty", raw=True),
        DumpCase("gb-a-directory", "gb", _directory, ERROR, r"is a directory, not an EXR file", raw=True),
        DumpCase("gb-a-fifo", "gb", _fifo, ERROR, r"is not a regular file", raw=True),
    ]
    c += [
        DumpCase("tm-valid", "tm", None, RENDERED),
        DumpCase("tm-srgb-out-of-range", "tm", _poke("image.R", 2.0), ERROR,
                 r"port 'image'.*sRGB colour stored as linear values outside \[0, 1\]"),
        DumpCase("tm-srgb-nan", "tm", _poke("image.G", np.nan), ERROR, r"port 'image'.*outside \[0, 1\]"),
    ]
    multi = (EXR_SOURCE, READ_DUMP)
    c += [
        DumpCase("multi-valid", "multi", None, RENDERED, node="gb", readers=multi),
        DumpCase("multi-missing-node-header", "multi", _header("tm/ports", None), ERROR,
                 r"the file lists node 'tm' but has no 'tm/ports' header", node="tm", readers=multi),
        DumpCase("multi-node-not-given", "multi", None, ERROR, r"the file holds 3 nodes \(gb, lit, tm\)",
                 readers=multi),
        DumpCase("multi-unknown-node", "multi", None, ERROR, r"the file holds no node 'zz'", node="zz",
                 readers=multi),
        DumpCase("multi-ports-a-list", "multi", _header("gb/ports", "[]"), ERROR,
                 r"header 'gb/ports' must be a JSON object of ports, got a list", node="gb", readers=multi),
        DumpCase("multi-channel-removed", "multi", _drop("gb.normal.Z"), ERROR,
                 r"port 'normal' lists channel\(s\) the file lacks: gb\.normal\.Z", node="gb", readers=multi),
    ]
    crypto = (EXR_SOURCE, READ_DUMP, INSPECT)
    c += [
        DumpCase("crypto-valid", "crypto", None, RENDERED, readers=crypto),
        DumpCase("crypto-manifest-not-json", "crypto", _crypto_attr("manifest", "{teapot"), ERROR,
                 r"the Cryptomatte manifest of layer 'CryptoObject' .* is not valid JSON", readers=crypto,
                 outcomes={EXR_SOURCE: RENDERED, READ_DUMP: RENDERED}),
        DumpCase("crypto-manifest-a-list", "crypto", _crypto_attr("manifest", '["teapot"]'), ERROR,
                 r"manifest of layer 'CryptoObject' .* is not a JSON object of names to 8 hex digits",
                 readers=crypto, outcomes={EXR_SOURCE: RENDERED, READ_DUMP: RENDERED}),
        DumpCase("crypto-manifest-not-hex", "crypto", _crypto_attr("manifest", '{"teapot": "xyz"}'), ERROR,
                 r"not a JSON object of names to 8 hex digits", readers=crypto,
                 outcomes={EXR_SOURCE: RENDERED, READ_DUMP: RENDERED}),
        DumpCase("crypto-names-a-layer-it-lacks", "crypto", _crypto_attr("name", "CryptoGhost"), ERROR,
                 r"names Cryptomatte layer 'CryptoGhost', but the file has no 'CryptoGhost00' channels",
                 readers=crypto, outcomes={EXR_SOURCE: RENDERED, READ_DUMP: RENDERED}),
        DumpCase("crypto-names-not-a-list", "crypto", _ports_edit(lambda ports: ports["object"]["exr"].update(
            names=5)), ERROR, r"port 'object' \(resource cryptomatte\) does not decode: TypeError", readers=crypto,
                 outcomes={INSPECT: RENDERED}),
        DumpCase("crypto-rank-channel-missing", "crypto", _ports_edit(lambda ports: ports["object"].update(
            channels=ports["object"]["channels"][:-1])), ERROR,
                 r"port 'object' \(resource cryptomatte\) does not decode: ValueError: cryptomatte ranks must be",
                 readers=crypto, outcomes={INSPECT: RENDERED}),
        DumpCase("crypto-nan-coverage", "crypto", _poke("CryptoObject00.G", np.nan, everywhere=True), ERROR,
                 r"(ranks must be finite|coverage channels of Cryptomatte layer 'CryptoObject' hold NaN)",
                 readers=crypto),
    ]
    shadow = (EXR_SOURCE, READ_DUMP)
    c += [
        DumpCase("shadow-valid", "shadow", None, RENDERED, readers=shadow),
        DumpCase("shadow-matrix-missing", "shadow", _ports_edit(lambda ports: ports["map"]["payload"].pop("view")),
                 ERROR, r"port 'map' \(resource shadow_map\) does not decode: KeyError: 'view'", readers=shadow),
        DumpCase("shadow-shape-lies", "shadow", _ports_edit(lambda ports: ports["map"]["arrays"]["depth"].update(
            shape=[32, 32])), ERROR, r"port 'map' \(resource shadow_map\) does not decode: ValueError: cannot "
                                     r"reshape", readers=shadow),
        DumpCase("shadow-minus-inf-depth", "shadow", _poke("map.depth.Z", -np.inf), ERROR,
                 r"port 'map'", readers=shadow),
    ]
    assert len({x.id for x in c}) == len(c)
    del gb_only
    return c


CASES = _cases()
ITEMS = [(case, reader) for case in CASES for reader in case.readers]


@pytest.fixture(scope="module")
def bases(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The undamaged dumps, from real runs: per-node, multi-layer, Cryptomatte and shadow map."""
    d = tmp_path_factory.mktemp("bases")
    ex = Executor(memory_cache_bytes=0)
    tiny = Graph.from_json(TINY_GRAPH)
    # Depth and ids too: every encoding a G-buffer dump uses is in the base.
    ex.run(tiny, outputs=["tm.image", "gb.depth", "gb.object_id"], dump_dir=d / "pernode")
    ex.run(tiny, dump_file=d / "multi.exr")
    ex.run(Graph.load(GRAPHS / "cryptomatte.json"), overrides=["scene.width=8", "scene.height=8"],
           outputs=["tm.image", "cm.object", "cm.material"], dump_dir=d / "crypto", dump_nodes=["cm"])
    ex.run(Graph.load(GRAPHS / "shadow.json"), overrides=["scene.width=8", "scene.height=8",
                                                          "sun_map.resolution=64"],
           dump_dir=d / "shadow", dump_nodes=["sun_map"])
    return {"gb": d / "pernode" / "gb.exr", "tm": d / "pernode" / "tm.exr", "multi": d / "multi.exr",
            "crypto": d / "crypto" / "cm.exr", "shadow": d / "shadow" / "sun_map.exr"}


def _damaged(case: DumpCase, bases: dict[str, Path], folder: Path) -> Path:
    src = bases[case.base]
    dst = folder / f"{case.id}.exr"
    folder.mkdir(parents=True, exist_ok=True)
    if case.edit is None:
        dst.write_bytes(src.read_bytes())
    elif case.raw:
        dst.write_bytes(src.read_bytes())
        case.edit(dst)  # type: ignore[call-arg, arg-type]
    else:
        rewrite(src, dst, case.edit)  # type: ignore[arg-type]
    return dst


def _consumer_graph(path: Path, case: DumpCase, folder: Path) -> Path:
    params: dict[str, Any] = {"path": str(path)}
    if case.node:
        params["node"] = case.node
    doc = {"format": "rendergraph.graph", "version": 1, "name": "replay",
           "nodes": [{"id": "rec", "pass": "exr", "params": params}], "outputs": [f"rec.{PORT[case.base]}"]}
    graph = folder / "replay.json"
    graph.write_text(json.dumps(doc))
    return graph


@pytest.mark.parametrize(("case", "reader"), ITEMS, ids=[f"{c.id}-{r}" for c, r in ITEMS])
def test_hostile_dump(case: DumpCase, reader: str, bases: dict[str, Path], tmp_path: Path) -> None:
    path = _damaged(case, bases, tmp_path / "in")
    outcome = case.outcome_for(reader)
    if reader == READ_DUMP:
        if outcome == RENDERED:
            specs, values, _ = read_dump(path, known_resources(), node=case.node or None)
            assert PORT[case.base] in values and set(specs) == set(values)
            return
        with pytest.raises(ExrError) as info:
            read_dump(path, known_resources(), node=case.node or None)
        assert info.value.file == str(path), info.value
        assert re.search(case.expect, str(info.value)), f"{case.expect!r} not in {info.value}"
        return
    image = tmp_path / "out.png"
    if reader == EXR_SOURCE:
        graph = _consumer_graph(path, case, tmp_path)
        writes_image = case.base in ("gb", "tm", "multi")
        args = ["run", graph, "-q"] + (["-o", image] if writes_image else [])
        out = run_cli(*args)
    elif reader == COMPARE:
        writes_image = False
        out = run_cli("compare", path, bases[case.base])
    else:
        writes_image = outcome == RENDERED
        out = run_cli("inspect", path, "--matte", "teapot", "--png", image)
    where = f"{case.id} via {reader}: rc {out.rc}, stderr:\n{out.stderr}"
    assert "Traceback" not in out.stderr and "internal error" not in out.stderr, where
    if outcome == ERROR:
        assert out.rc == 2, where
        assert len(out.error_lines) == 1 and str(path) in out.error_lines[0], where
        assert re.search(case.expect, out.error_lines[0]), f"{case.expect!r}: {where}"
        assert not image.exists(), where
    else:
        assert out.rc == 0 and out.warning_lines == [], where
        if writes_image:
            assert image.exists(), where


def test_every_case_damages_or_keeps_what_it_says(bases: dict[str, Path], tmp_path: Path) -> None:
    # The edits themselves must do something: a damaged file differs from its base.
    for case in CASES:
        if case.edit is not None:
            path = _damaged(case, bases, tmp_path / case.id)
            if path.is_file() and not path.is_fifo():
                assert path.read_bytes() != bases[case.base].read_bytes(), case.id


def test_read_dump_raises_only_exr_errors_for_any_header(bases: dict[str, Path], tmp_path: Path) -> None:
    # Every top-level shape a ports header can have: an ExrError, or a read.
    for i, text in enumerate(["", " ", "null", "true", "{}", '{"normal": {}}', '{"normal": {"spec": {}}}',
                              '{"normal": {"spec": {"kind": "buffer"}, "channels": ["normal.X"]}}',
                              '{"normal": {"spec": {"kind": 5}, "channels": ["normal.X"]}}', '"text"', "[[[]]]"]):
        path = tmp_path / f"h{i}.exr"
        rewrite(bases["gb"], path, _header("ports", text))
        try:
            read_dump(path, known_resources())
        except RenderGraphError as exc:
            assert isinstance(exc, ExrError) and exc.file == str(path), exc


def test_inspect_reports_a_lying_manifest_and_still_shows_the_file(bases: dict[str, Path], tmp_path: Path) -> None:
    # inspect is how a person looks at a damaged file: it says what is wrong and shows the rest.
    path = tmp_path / "lying.exr"
    rewrite(bases["crypto"], path, _crypto_attr("manifest", "{teapot"))
    out = run_cli("inspect", path)
    assert out.rc == 0 and "Traceback" not in out.stderr, out.stderr
    assert "cryptomatte: the Cryptomatte manifest of layer 'CryptoObject'" in out.stdout
    assert "CryptoObject00.R" in out.stdout
