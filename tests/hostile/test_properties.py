"""Property tests: damaged documents and hostile values end in success or a RenderGraphError.

Rule: whatever a graph file, a scene file or a mesh file holds, and whatever values reach the
Python API, the outcome is a result or a :class:`~rendergraph.errors.RenderGraphError` (the
CLI: exit 0, or exit 2 with one error line) -- never another exception, never a hang.  A
result is never garbage: every float buffer it holds is finite (depth may be +inf where there
is no surface).

Examples are derandomized (the same every run, as in ``tests/test_properties.py``); set
``RENDERGRAPH_HOSTILE_EXAMPLES`` to run more of them locally.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from rendergraph import Executor, Graph
from rendergraph.compile import compile_graph, parse_override
from rendergraph.errors import RenderGraphError
from rendergraph.scene import load_scene
from rendergraph.scene.loader import scene_from_json
from rendergraph.scene.model import Camera, Material, MeshObject

from .conftest import run_cli
from .corpus import SCENE, TINY_GRAPH, TRI_OBJ, V3, F1, _ply, _stl, TWO, TRI_OFF, ASCII_STL, gltf, gltf_file, glb_file
from .mutate import dumps, json_values, mutated_bytes, mutated_json

_SCALE = float(os.environ.get("RENDERGRAPH_HOSTILE_EXAMPLES", "1"))


def examples(n: int) -> settings:
    return settings(max_examples=max(1, int(n * _SCALE)), deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                           HealthCheck.data_too_large])


EXECUTOR = Executor()
SCENE_WITH_EVERYTHING = {
    **SCENE,
    "lights": [{"type": "ambient", "intensity": 0.3},
               {"type": "directional", "direction": [-1, -2, -1], "casts_shadows": True},
               {"type": "point", "position": [0, 3, 0], "falloff": "inverse_square"}],
    "materials": [{"name": "clay", "diffuse": 0.7, "specular": [0.2, 0.2, 0.2], "shininess": 16}],
    "objects": [{"name": "ball", "primitive": "sphere", "segments": 8, "rings": 4, "material": "clay"},
                {"primitive": "box", "size": [1, 2, 0.5], "transform": {"translate": [1, 0, 0], "rotate": [0, 45, 0],
                                                                        "scale": [1, 1, 2]}},
                {"primitive": "plane", "size": 6, "transform": {"matrix": [[1, 0, 0, 0], [0, 1, 0, -1],
                                                                           [0, 0, 1, 0], [0, 0, 0, 1]]}}],
}


def assert_finite(outputs: dict[str, Any]) -> None:
    for key, buf in outputs.items():
        if isinstance(buf, np.ndarray) and buf.dtype.kind == "f":
            bad = ~np.isfinite(buf) & ~(np.isposinf(buf) if "depth" in key else False)
            assert not bad.any(), f"{key}: {int(bad.sum())} non-finite values in a successful result"


def _small(graph: Graph) -> None:
    """Keep a mutated graph cheap: its scene nodes render 8x8 (a mutation may have asked for 16384)."""
    for spec in graph.nodes.values():
        if spec.pass_name == "scene":
            spec.params.update(width=8, height=8, supersample=1)
        if spec.pass_name == "shadow_map":
            spec.params["resolution"] = 64


def _run_api(graph: Graph, **kw: Any) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # repairs may warn; the outcome is what is checked
        try:
            result = EXECUTOR.run(graph, **kw)
        except RenderGraphError:
            return
    assert_finite(result.outputs)


def _check_cli(outcome: Any) -> None:
    assert "Traceback" not in outcome.stderr and "internal error" not in outcome.stderr, outcome.stderr
    assert outcome.rc in (0, 2), outcome.stderr
    if outcome.rc == 2:
        assert len(outcome.error_lines) == 1, outcome.stderr


# -- graph files -----------------------------------------------------------------------------

TOON = json.loads((Path(__file__).resolve().parents[2] / "graphs" / "toon.json").read_text())


@examples(120)
@given(st.sampled_from([TINY_GRAPH, TOON]).flatmap(mutated_json))
def test_mutated_graph_json_through_the_api(tmp_path_factory: pytest.TempPathFactory, doc: Any) -> None:
    path = tmp_path_factory.mktemp("g") / "graph.json"
    path.write_bytes(dumps(doc))
    try:
        graph = Graph.load(path)
        _small(graph)
        compile_graph(graph)
    except RenderGraphError:
        return
    _run_api(graph)


@examples(60)
@given(st.data())
def test_mutated_graph_bytes_through_the_cli(tmp_path_factory: pytest.TempPathFactory, data: st.DataObject) -> None:
    doc = data.draw(mutated_json(TINY_GRAPH, max_mutations=2))
    raw = data.draw(st.one_of(st.just(dumps(doc)), mutated_bytes(dumps(doc))))
    folder = tmp_path_factory.mktemp("g")
    (folder / "graph.json").write_bytes(raw)
    _check_cli(run_cli("run", folder / "graph.json", "-o", folder / "out.png", "-q"))


@examples(60)
@given(st.lists(st.text(min_size=0, max_size=12) | st.sampled_from(
    ["tm.exposure=NaN", "scene.width=1e999", "lit.background=[1,2]", "tm.operator=7", "scene.path=[]"]),
    min_size=1, max_size=3))
def test_hostile_set_values_through_the_api(overrides: list[str]) -> None:
    graph = Graph.from_json(TINY_GRAPH)
    try:
        parsed = [parse_override(o) for o in overrides]
    except RenderGraphError:
        return
    parsed = [p for p in parsed if not (p[0] == "scene" and p[1] in ("width", "height", "supersample"))]
    _run_api(graph, overrides=parsed)


# -- scene files -----------------------------------------------------------------------------

#: Lights are mutated like everything else.
KEEP_LIGHTS: tuple[str, ...] = ()


def test_a_huge_light_direction_is_only_a_direction(tmp_path: Path) -> None:
    """Rule: a direction is normalised without overflow (1e154 squared is inf)."""
    path = tmp_path / "light.json"
    path.write_bytes(dumps({**SCENE_WITH_EVERYTHING, "lights": [{"type": "directional",
                                                                "direction": [1.34e154, -2, -1]}]}))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        scene = load_scene(path)
        EXECUTOR.run(Graph.from_json(TINY_GRAPH), scene=str(path))
    assert np.allclose(scene.lights[0].direction, [1.0, 0.0, 0.0])


def test_a_radiance_that_overflows_float32_is_refused_on_load(tmp_path: Path) -> None:
    path = tmp_path / "light.json"
    path.write_bytes(dumps({**SCENE_WITH_EVERYTHING, "lights": [{"type": "directional", "direction": [-1, -2, -1],
                                                                "intensity": 1e308}]}))
    with pytest.raises(RenderGraphError, match="radiance"):
        load_scene(path)


@examples(150)
@given(mutated_json(SCENE_WITH_EVERYTHING, keep=KEEP_LIGHTS))
def test_mutated_scene_json_through_the_api(tmp_path_factory: pytest.TempPathFactory, doc: Any) -> None:
    path = tmp_path_factory.mktemp("s") / "scene.json"
    path.write_bytes(dumps(doc))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        try:
            load_scene(path)
        except RenderGraphError:
            return
    _run_api(Graph.from_json(TINY_GRAPH), scene=str(path))


@examples(60)
@given(st.data())
def test_mutated_scene_bytes_through_the_cli(tmp_path_factory: pytest.TempPathFactory, data: st.DataObject) -> None:
    doc = data.draw(mutated_json(SCENE_WITH_EVERYTHING, max_mutations=2, keep=KEEP_LIGHTS))
    raw = data.draw(st.one_of(st.just(dumps(doc)), mutated_bytes(dumps(doc))))
    folder = tmp_path_factory.mktemp("s")
    (folder / "scene.json").write_bytes(raw)
    (folder / "tiny.json").write_text(json.dumps(TINY_GRAPH))
    _check_cli(run_cli("run", folder / "tiny.json", "--scene", folder / "scene.json", "-o", folder / "out.png"))


# -- mesh files ------------------------------------------------------------------------------

_DOC, _BLOB = gltf(textured=True)
MESHES = {
    "m.obj": (TRI_OBJ + "vt 0 0\nvt 1 0\nvt 0 1\nvn 0 0 1\nf 1/1/1 2/2/1 3/3/1\n").encode(),
    "m.stl": _stl(TWO),
    "a.stl": ASCII_STL.encode(),
    "a.ply": _ply("ascii", V3, F1),
    "b.ply": _ply("binary_little_endian", V3, F1),
    "m.off": TRI_OFF.encode(),
    "m.gltf": gltf_file(_DOC, _BLOB),
    "m.glb": glb_file(_DOC, _BLOB),
}


@examples(200)
@given(st.sampled_from(sorted(MESHES)).flatmap(lambda name: st.tuples(st.just(name), mutated_bytes(MESHES[name]))))
def test_mutated_mesh_files_load_or_fail_cleanly(tmp_path_factory: pytest.TempPathFactory,
                                                 case: tuple[str, bytes]) -> None:
    name, raw = case
    path = tmp_path_factory.mktemp("m") / name
    path.write_bytes(raw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        try:
            scene = load_scene(path)
        except RenderGraphError:
            return
    geometry = scene.geometry()
    assert np.isfinite(geometry.positions).all() and np.isfinite(geometry.normals).all()
    _run_api(Graph.from_json(TINY_GRAPH), scene=str(path), outputs=["gb.normal", "gb.depth", "tm.image"])


# -- the Python API: RenderGraphError is the base of every bad-input exception ---------------

_any = json_values


@examples(150)
@given(st.one_of(
    st.fixed_dictionaries({}, optional={"position": _any, "target": _any, "up": _any, "fov_y_deg": _any,
                                        "near": _any, "far": _any, "width": _any, "height": _any}).map(
        lambda kw: ("Camera", {"position": [0, 0, 5], "target": [0, 0, 0], **kw})),
    st.fixed_dictionaries({"name": st.text(max_size=4)}, optional={
        "ambient": _any, "diffuse": _any, "specular": _any, "shininess": _any, "normal_scale": _any}).map(
        lambda kw: ("Material", kw)),
    st.builds(lambda v: ("scene_from_json", v), _any),
    st.builds(lambda v: ("Graph.from_json", v), _any),
    st.builds(lambda v: ("load_scene", v), st.text(max_size=12) | st.sampled_from(["builtin:", "builtin:x", "a.json",
                                                                                    "/", ".gltf", "x.glb"])),
))
def test_api_raises_only_rendergraph_errors_for_bad_values(call: tuple[str, Any]) -> None:
    name, arg = call
    try:
        if name == "Camera":
            Camera(**arg)
        elif name == "Material":
            Material(**arg)
        elif name == "scene_from_json":
            scene_from_json(arg)
        elif name == "Graph.from_json":
            compile_graph(Graph.from_json(arg))
        else:
            load_scene(arg)
    except RenderGraphError:
        pass


_coords = hnp.arrays(np.float64, st.tuples(st.integers(0, 6), st.sampled_from([2, 3, 4])),
                     elements=st.floats(allow_nan=True, allow_infinity=True, width=64) | st.sampled_from([0.0, 1.0]))
_faces = hnp.arrays(st.sampled_from([np.int64, np.int32, np.float64]),
                    st.tuples(st.integers(0, 4), st.sampled_from([2, 3])), elements=st.integers(-3, 8))


@examples(150)
@given(_coords, _faces, st.one_of(st.none(), _coords), st.one_of(st.none(), _coords),
       st.one_of(st.none(), hnp.arrays(np.float64, st.sampled_from([(4, 4), (3, 3), (4,)]),
                                       elements=st.floats(-1e20, 1e20) | st.sampled_from([0.0, np.nan, 1.0]))))
def test_mesh_arrays_raise_only_rendergraph_errors(positions, faces, normals, uv, transform) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        try:
            MeshObject.from_arrays("m", positions, faces, normals, uv, transform=transform)
        except RenderGraphError:
            pass


@examples(100)
@given(st.text(max_size=10), st.sampled_from(["scene", "gbuffer", "phong", "tonemap", "nope", "", "a.b"]),
       st.dictionaries(st.sampled_from(["width", "height", "exposure", "model", "background", "x", "path"]), _any,
                       max_size=3),
       st.dictionaries(st.text(max_size=6), st.text(max_size=8), max_size=2))
def test_graph_building_raises_only_rendergraph_errors(node_id, pass_name, params, inputs) -> None:
    graph = Graph(scene="builtin:teapot")
    try:
        graph.add(node_id, pass_name, inputs, params=params)
        graph.request(f"{node_id}.image")
        _small(graph)
        compile_graph(graph)
    except RenderGraphError:
        return
    _run_api(graph)


# -- cache entries, EXR headers and paths: the executor, cache and dump paths ------------------

from rendergraph.cache import DiskCache, output_key  # noqa: E402
from rendergraph.dump import read_dump  # noqa: E402
from rendergraph.errors import ExrError  # noqa: E402
from rendergraph.resources import known_resources  # noqa: E402

from .test_cache_entries import read_entry, write_entry  # noqa: E402
from .test_exr_dumps import rewrite  # noqa: E402

_TINY = Graph.from_json(TINY_GRAPH)


@pytest.fixture(scope="module")
def cached_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, bytes, np.ndarray]:
    """A cache of the tiny graph: its folder, the bytes of the tm.image entry, the image."""
    root = tmp_path_factory.mktemp("cache")
    image = Executor(cache_dir=root).run(_TINY)["tm.image"].copy()
    entry = DiskCache(root).path(output_key(Executor().keys(_TINY)["tm"], "image"))
    return entry, entry.read_bytes(), image


def _run_on_damaged_cache(entry: Path, raw: bytes, image: np.ndarray) -> None:
    entry.parent.mkdir(parents=True, exist_ok=True)
    entry.write_bytes(raw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # a damaged entry is reported: the outcome is what counts
        result = Executor(cache_dir=entry.parents[2]).run(_TINY)  # never raises: the cache is an optimisation
    np.testing.assert_array_equal(result["tm.image"], image)


@examples(80)
@given(st.data())
def test_mutated_cache_entry_bytes_never_change_the_output(cached_run: tuple[Path, bytes, np.ndarray],
                                                           data: st.DataObject) -> None:
    entry, raw, image = cached_run
    _run_on_damaged_cache(entry, data.draw(mutated_bytes(raw)), image)


@examples(80)
@given(st.data())
def test_mutated_cache_entry_headers_never_change_the_output(cached_run: tuple[Path, bytes, np.ndarray],
                                                             data: st.DataObject) -> None:
    # Re-signed after the edit, so the checks behind the checksum are what is tested.
    entry, raw, image = cached_run
    entry.write_bytes(raw)
    header, payload = read_entry(entry)
    mutated = data.draw(mutated_json(header, keep=("key",)))
    write_entry(entry, None, payload, header_bytes=dumps(mutated))
    _run_on_damaged_cache(entry, entry.read_bytes(), image)


@pytest.fixture(scope="module")
def dump_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("dump")
    Executor(memory_cache_bytes=0).run(_TINY, outputs=["tm.image", "gb.depth", "gb.object_id"], dump_dir=d,
                                       dump_nodes=["gb"])
    return d / "gb.exr"


def _read_or_exr_error(path: Path) -> None:
    try:
        specs, values, _ = read_dump(path, known_resources())
    except RenderGraphError as exc:
        assert isinstance(exc, ExrError) and exc.file == str(path), exc
        return
    for port, value in values.items():
        assert specs[port].check_array(value) is None, port  # nothing its type forbids is handed on


@examples(80)
@given(st.data())
def test_mutated_dump_headers_read_or_raise_an_exr_error(dump_file: Path, tmp_path_factory: pytest.TempPathFactory,
                                                         data: st.DataObject) -> None:
    ports = json.loads(read_dump(dump_file, known_resources())[2]["ports"])
    mutated = data.draw(mutated_json(ports))
    path = tmp_path_factory.mktemp("h") / "gb.exr"

    def edit(p: Any) -> None:
        p.first["header"]["ports"] = dumps(mutated).decode("utf-8", "surrogatepass").encode(
            "utf-8", "replace").decode()

    rewrite(dump_file, path, edit)
    _read_or_exr_error(path)


@examples(60)
@given(st.data())
def test_mutated_dump_bytes_read_or_raise_an_exr_error(dump_file: Path, tmp_path_factory: pytest.TempPathFactory,
                                                       data: st.DataObject) -> None:
    path = tmp_path_factory.mktemp("b") / "gb.exr"
    path.write_bytes(data.draw(mutated_bytes(dump_file.read_bytes())))
    _read_or_exr_error(path)


_PATHS = st.sampled_from(["{file}", "{file}/sub", "{file}/a/b", "{dir}", "{dir}/new", "{t}/" + "n" * 300, "",
                          "{t}/a\x00b", "{t}/fresh/dir", "/proc/version/x", "{t}/link-loop/x"])


@examples(60)
@given(_PATHS, st.sampled_from(["cache_dir", "dump_dir", "dump_file"]))
def test_hostile_paths_through_the_api(tmp_path_factory: pytest.TempPathFactory, template: str, role: str) -> None:
    # Rule: whatever path the API is given for its cache or its dumps, the outcome is a result
    # (the cache degrades with a warning) or a RenderGraphError -- never an OSError or ValueError.
    t = tmp_path_factory.mktemp("p")
    (t / "plain").write_text("x")
    (t / "folder").mkdir()
    if not (t / "link-loop").is_symlink():
        (t / "link-loop").symlink_to("link-loop")
    path = template.format(file=t / "plain", dir=t / "folder", t=t)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        try:
            if role == "cache_dir":
                result = Executor(cache_dir=path).run(_TINY)
            else:
                result = Executor().run(_TINY, **{role: path})
        except RenderGraphError:
            return
    assert result["tm.image"].shape == (8, 8, 3)
