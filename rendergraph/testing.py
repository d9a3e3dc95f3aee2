"""Helpers for testing passes and graphs: run one node alone, compare buffers by meaning, golden files.

They are public so that a user's tests of their own passes have the same tools as ours::

    from rendergraph.buffers import AO
    from rendergraph.testing import assert_buffers_close, run_node

    out = run_node("ssao", dump="dump/gb.exr", scene="builtin:teapot", params={"samples": 8})
    assert_buffers_close(out["ao"], expected_ao, AO, atol=1e-3, mask=out_mask)

* :func:`run_node` runs **one node** on arrays, resources (a loaded scene) or a dump file
  (``rendergraph run ... --dump DIR`` writes ``DIR/<node>.exr``), through the real
  :class:`~rendergraph.executor.Executor`: parameters are validated, inputs are checked
  against the pass's declared specs, and every output against its own spec (shape, dtype,
  no NaN/Inf) exactly as in a full render.
* :func:`assert_buffers_close` compares two buffers **by the meaning** of their spec: the
  angle between normals, the relative error of depth, exact ids and masks unless told
  otherwise, the absolute difference of colours and coverages.  A failure names the largest
  difference, the pixel it is at and how many pixels differ, and writes got / expected /
  difference PNGs where a person can look at them.
* :func:`check_golden` stores buffers as reference files (PNG for 8-bit images, EXR
  otherwise) and compares later runs against them.  The pytest plugin
  (:mod:`rendergraph.pytest_plugin`, loaded automatically once rendergraph is installed)
  wraps it as the ``golden`` fixture and adds ``pytest --rendergraph-update-golden``.

See ``docs/testing.md`` for worked examples.
"""

from __future__ import annotations

import difflib
import json
import math
import os
import re
import tempfile
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from .buffers import SCENE, BufferSpec, ResourceSpec, TypeSpec, spec_from_json
from .dump import read_dump
from .errors import PassExecutionError, RenderGraphError
from .executor import Executor, NodeReport, RunResult
from .exr import read_exr, write_exr
from .graph import Graph
from .imageio import preview_channel, read_png, write_png
from .passdef import Output, Pass, param
from .registry import get_pass, register_pass, unregister_pass
from .resources import known_resources

__all__ = [
    "OUTPUT_ENV",
    "NodeOutputs",
    "RunNodeError",
    "Tolerance",
    "assert_buffers_close",
    "check_golden",
    "failure_output_dir",
    "golden_paths",
    "run_node",
]

#: Environment variable naming the directory where failing comparisons write their images.
OUTPUT_ENV = "RENDERGRAPH_TEST_OUTPUT"


class RunNodeError(RenderGraphError, ValueError):
    """:func:`run_node` was called with inputs that do not fit the pass."""


# -- run one node --------------------------------------------------------------------------------


class NodeOutputs(dict):
    """What :func:`run_node` returns: ``{output port: value}``, plus what the run knew.

    Attributes:
        specs: ``{output port: spec}`` as the executor checked them.
        report: the node's :class:`~rendergraph.executor.NodeReport` (status, seconds, key).
        result: the whole :class:`~rendergraph.executor.RunResult` (sources included).
    """

    specs: dict[str, TypeSpec]
    report: NodeReport
    result: RunResult


#: Values handed to the in-memory source while one :func:`run_node` call runs, by slot.
_GIVEN: dict[str, dict[str, tuple[TypeSpec, Any]]] = {}
_GIVEN_PASS = "testing_given"


class GivenValues(Pass):
    """In-memory source used by :func:`run_node`: outputs the arrays and resources it was given.

    It is registered (as ``testing_given``) only while a :func:`run_node` call runs, so it never
    shows in ``rendergraph passes``; its outputs are the node's input ports, typed with the
    declared input spec (open fields filled from the array), so the executor checks them
    like any pass output.
    """

    is_source: ClassVar[bool] = True
    dynamic_outputs: ClassVar[bool] = True

    @dataclass(frozen=True)
    class Params:
        slot: str = param("", doc="which run_node call's values to output")

    @classmethod
    def resolve_outputs(cls, params: Any, context: Any) -> dict[str, Output]:
        outs = {}
        for port, (spec, _) in _GIVEN[params.slot].items():
            o = Output(spec, doc="given to run_node")
            o.name = port
            outs[port] = o
        return outs

    def cache_token(self) -> str:
        return self.params.slot  # unique per call: nothing given is ever served from a cache

    def run(self) -> dict[str, Any]:
        # A view, so that the executor's freezing of its outputs leaves the caller's array writable.
        return {port: (value.view() if isinstance(value, np.ndarray) else value)
                for port, (_, value) in _GIVEN[self.params.slot].items() if port in self.demanded}


def run_node(
    pass_name_or_class: str | type[Pass],
    *,
    inputs: Mapping[str, Any] | None = None,
    params: Mapping[str, Any] | None = None,
    dump: str | os.PathLike[str] | Sequence[str | os.PathLike[str]] | None = None,
    outputs: Sequence[str] | None = None,
    scene: Any = None,
    node_id: str | None = None,
) -> NodeOutputs:
    """Run one node alone, with the executor's checks, and return its outputs.

    The node is wired into a small graph of sources (the ``exr`` pass for each dump, the
    ``scene`` pass for a scene path, an in-memory source for arrays) and run by a fresh
    :class:`~rendergraph.executor.Executor`, so parameters are validated, the given values
    must satisfy the declared input specs, and each output is checked against its spec
    (shape, dtype, no NaN or Inf) before it is returned.

    Args:
        pass_name_or_class: a registered pass name, or a pass class (registered or not; an
            unregistered class is registered only for this call).
        inputs: ``{input port: value}``.  A value is an ``(H, W, C)`` array of the declared
            dtype, a resource (e.g. a loaded :class:`~rendergraph.scene.model.Scene`), a pair
            ``(array, BufferSpec)`` to give an input that accepts a family its exact type, or
            a string naming a port of ``dump`` (when the names differ, e.g.
            ``{"ao_in": "ao"}``).  Arrays are typed with the declared input spec, its open
            fields filled in (channels from the array, semantic ``scalar``, space ``none``).
        params: parameter values, validated as in a graph file.
        dump: one dump file (``gb.exr``) or several; every input not in ``inputs`` is wired
            to the dump port of the same name, with the recorded type.
        outputs: which outputs to compute (default: every declared output).
        scene: for the node's scene input(s): a loaded scene, a path or ``builtin:NAME``
            (loaded by the ``scene`` pass at the size of the node's buffer inputs, so a
            dumped G-buffer and the camera agree), or a mapping of ``scene`` pass
            parameters (``{"path": ..., "width": ..., "height": ...}``) used as given.
        node_id: the node's id in messages (default: the pass name).

    Returns:
        :class:`NodeOutputs`: ``{port: value}`` with ``.specs``, ``.report`` and ``.result``.

    Not thread-safe: the in-memory source (and an unregistered class) is registered for the
    duration of the call.

    Raises:
        RunNodeError: an input that the pass does not declare, a required input given no
            value, a given value that is not a valid buffer of its spec, or a dump port that
            does not exist.
        RenderGraphError: whatever the executor raises (bad parameters, a pass failure, an
            output with NaN).
    """
    inputs = dict(inputs or {})
    with _registered(pass_name_or_class) as cls, _registered(GivenValues, _GIVEN_PASS):
        nid = node_id or cls.name
        unknown = [p for p in inputs if p not in cls.inputs]
        if unknown:
            close = difflib.get_close_matches(unknown[0], list(cls.inputs), n=1)
            raise RunNodeError(f"run_node: pass '{cls.name}' has no input '{unknown[0]}'", node=nid,
                               port=unknown[0], hint=f"did you mean '{close[0]}'?" if close else
                               f"its inputs are: {', '.join(cls.inputs) or '(none)'}")
        if outputs is None and cls.dynamic_outputs:
            raise RunNodeError(f"run_node: pass '{cls.name}' has outputs that depend on its parameters",
                               node=nid, hint="name the outputs to compute with outputs=[...]")
        requested = list(outputs) if outputs is not None else list(cls.outputs)

        g = Graph(f"run_node:{cls.name}")
        taken = {nid}
        dumps = _add_dumps(g, dump, taken)
        given, wiring = _wire_inputs(cls, inputs, dumps, scene, g, taken, nid)
        slot = uuid.uuid4().hex
        if given:
            given_node = _fresh_id("given", taken)
            g.add(given_node, _GIVEN_PASS, slot=slot)
            wiring.update({p: f"{given_node}.{p}" for p in given})
        g.add(nid, cls.name, wiring, params=dict(params or {}))
        _GIVEN[slot] = given
        try:
            result = Executor(memory_cache_bytes=0).run(g, outputs=[f"{nid}.{p}" for p in requested])
        except PassExecutionError as exc:
            if given and exc.node == given_node and exc.port in given:
                spec, value = given[exc.port]
                why = spec.check_array(value)
                raise RunNodeError(f"run_node: input '{exc.port}' is not a valid {spec.describe()}: {why}",
                                   node=nid, port=exc.port,
                                   hint="build it as an (H, W, C) array of that dtype (no silent casts)") from exc
            raise
        finally:
            _GIVEN.pop(slot, None)
    out = NodeOutputs({p: result[f"{nid}.{p}"] for p in requested})
    out.specs = {p: result.plan.node(nid).output_specs[p] for p in requested}
    out.report = next(r for r in result.nodes if r.node == nid)
    out.result = result
    return out


def _wire_inputs(cls: type[Pass], inputs: Mapping[str, Any], dumps: Sequence[_Dump], scene: Any, g: Graph,
                 taken: set[str], nid: str) -> tuple[dict[str, tuple[TypeSpec, Any]], dict[str, str]]:
    """Decide where each input of the node comes from: ``(given values by port, wiring by port)``.

    Given values feed the in-memory source; the wiring names ``node.port`` of a dump or scene
    source (added to ``g`` here).  Precedence: ``inputs``, then ``scene`` for scene inputs,
    then a dump port of the same name.
    """
    given: dict[str, tuple[TypeSpec, Any]] = {}
    wiring: dict[str, str] = {}
    for port, value in inputs.items():
        if isinstance(value, str):
            wiring[port] = _dump_port(dumps, value, nid, port)
        elif isinstance(value, tuple) and len(value) == 2 and isinstance(value[1], (BufferSpec, ResourceSpec)):
            given[port] = (value[1], value[0])
        else:
            given[port] = (_concrete(cls.inputs[port].spec, value), value)
    scene_ports = [p for p, i in cls.inputs.items()
                   if isinstance(i.spec, ResourceSpec) and i.spec.name == SCENE.name and p not in inputs]
    if scene is not None and not scene_ports:
        raise RunNodeError(f"run_node: pass '{cls.name}' has no scene input left to give scene= to", node=nid,
                           hint="drop scene=, or give the scene in inputs=")
    for port in cls.inputs:
        if port in given or port in wiring or (port in scene_ports and scene is not None):
            continue
        found = [f"{d.node}.{port}" for d in dumps if port in d.specs]
        if found:
            wiring[port] = found[0]
    if scene is not None:
        if isinstance(scene, (str, os.PathLike, Mapping)):
            scene_node = _fresh_id("scene_input", taken)
            g.add(scene_node, "scene", params=_scene_params(scene, given, wiring, dumps))
            wiring.update({p: f"{scene_node}.scene" for p in scene_ports})
        else:
            given.update({p: (cls.inputs[p].spec, scene) for p in scene_ports})
    missing = [p for p, i in cls.inputs.items() if not i.optional and p not in given and p not in wiring]
    if missing:
        raise RunNodeError(
            f"run_node: required input(s) {', '.join(map(repr, missing))} of pass '{cls.name}' got no value",
            node=nid, port=missing[0],
            hint="give them in inputs={...}" + (", scene=..." if set(missing) & set(scene_ports) else "")
            + (" or a dump that records them" if not dumps else
               f"; the dump(s) have {', '.join(sorted({p for d in dumps for p in d.specs}))}"))
    return given, wiring


@contextmanager
def _registered(pass_: str | type[Pass], name: str | None = None) -> Iterator[type[Pass]]:
    """The pass class, registered for the duration of the block if it was not already."""
    if isinstance(pass_, str):
        yield get_pass(pass_)
        return
    if not (isinstance(pass_, type) and issubclass(pass_, Pass)):
        raise TypeError(f"run_node needs a pass name or a Pass subclass, got {pass_!r}")
    if pass_.name:
        try:
            already = get_pass(pass_.name) is pass_
        except RenderGraphError:
            already = False
        if already:
            yield pass_
            return
    had_name = "name" in pass_.__dict__
    old_name = pass_.__dict__.get("name")
    name = name or pass_.name or _pass_name_for(pass_)
    register_pass(name)(pass_)
    try:
        yield pass_
    finally:
        unregister_pass(name)
        if had_name:
            pass_.name = old_name
        else:
            del pass_.name


def _pass_name_for(cls: type) -> str:
    word = re.sub(r"[^0-9a-zA-Z_]", "_", cls.__name__)
    return "testing_" + re.sub(r"(?<!^)(?=[A-Z])", "_", word).lower()


def _fresh_id(base: str, taken: set[str]) -> str:
    nid, i = base, 2
    while nid in taken:
        nid, i = f"{base}_{i}", i + 1
    taken.add(nid)
    return nid


@dataclass(frozen=True)
class _Dump:
    node: str
    path: Path
    specs: dict[str, TypeSpec]
    shapes: dict[str, tuple[int, ...]]


def _add_dumps(g: Graph, dump: Any, taken: set[str]) -> list[_Dump]:
    """An ``exr`` source node per dump file; what each records is read here to wire it."""
    if dump is None:
        return []
    paths = [dump] if isinstance(dump, (str, os.PathLike)) else list(dump)
    found = []
    for path in paths:
        p = Path(path).resolve()
        specs, values, _ = read_dump(p, known_resources())
        nid = _fresh_id("dump", taken)
        g.add(nid, "exr", path=str(p))
        found.append(_Dump(nid, p, specs, {k: np.shape(v) for k, v in values.items()}))
    return found


def _dump_port(dumps: Sequence[_Dump], port: str, nid: str, input_port: str) -> str:
    hits = [f"{d.node}.{port}" for d in dumps if port in d.specs]
    if not hits:
        have = sorted({p for d in dumps for p in d.specs})
        raise RunNodeError(f"run_node: input '{input_port}' names dump port '{port}', which "
                           + ("no dump was given for" if not dumps else "the dump(s) do not have"),
                           node=nid, port=input_port,
                           hint="pass dump=PATH" if not dumps else f"the dump ports are: {', '.join(have)}")
    return hits[0]


def _concrete(declared: TypeSpec, value: Any) -> TypeSpec:
    """The declared input spec with its open fields filled from ``value``."""
    if isinstance(declared, ResourceSpec):
        return declared
    channels = declared.channels
    if channels is None:
        shape = np.shape(value)
        channels = int(shape[-1]) if len(shape) == 3 and 1 <= shape[-1] <= 16 else 1
    return BufferSpec(declared.dtype, channels, "scalar" if declared.semantic == "any" else declared.semantic,
                      "none" if declared.space == "any" else declared.space, allow_inf=declared.allow_inf)


def _scene_params(scene: Any, given: Mapping[str, tuple[TypeSpec, Any]], wiring: Mapping[str, str],
                  dumps: Sequence[_Dump]) -> dict[str, Any]:
    """``scene`` pass parameters: as given for a mapping, else the path at the size of the
    first buffer input (so the camera matches a dumped G-buffer)."""
    if isinstance(scene, Mapping):
        return dict(scene)
    params: dict[str, Any] = {"path": os.fspath(scene)}
    shapes = [np.shape(v) for s, v in given.values() if isinstance(s, BufferSpec)]
    by_node = {d.node: d for d in dumps}
    for ref in wiring.values():
        node, _, port = ref.partition(".")
        if node in by_node and isinstance(by_node[node].specs.get(port), BufferSpec):
            shapes.append(by_node[node].shapes[port])
    shapes = [s for s in shapes if len(s) == 3]
    if shapes:
        params["height"], params["width"] = int(shapes[0][0]), int(shapes[0][1])
    return params


# -- compare by meaning --------------------------------------------------------------------------

_ANGLE = ("normal", "tangent")
_RELATIVE = ("depth",)
_DISTANCE = ("position",)


def assert_buffers_close(
    actual: Any,
    expected: Any,
    spec: BufferSpec | None = None,
    *,
    atol: float = 0.0,
    rtol: float = 0.0,
    mask: Any = None,
    max_fraction: float = 0.0,
    name: str = "buffer",
    out_dir: str | os.PathLike[str] | None = None,
) -> None:
    """Assert two ``(H, W, C)`` buffers agree, comparing by the meaning of ``spec.semantic``.

    ============================  =====================================================
    semantic                      a pixel differs when
    ============================  =====================================================
    ``normal``, ``tangent``       the angle between the vectors exceeds ``atol``
                                  **degrees** (a zero vector, the empty background, must
                                  meet a zero vector; a tangent's handedness ``w`` must
                                  match exactly); ``rtol`` is refused
    ``depth``                     ``|a - e| > atol + rtol * |e|``; the error reported is
                                  relative; ``+inf`` (empty) must meet ``+inf`` exactly
    ``position``                  the distance between the points exceeds
                                  ``atol + rtol * |e|``
    anything else (colour, ao,    any channel has ``|a - e| > atol + rtol * |e|``;
    visibility, mask, id, srgb,   with the default ``atol = rtol = 0`` ids, masks and
    scalar, ...)                  everything else must match exactly
    ============================  =====================================================

    In every case NaN never matches, and an infinite value matches only the same infinity.

    Args:
        actual, expected: ``(H, W, C)`` (or ``(H, W)``) arrays of the same shape; any real
            dtype (compared in float64, exact for float32 and int32).
        spec: the buffer's spec (only ``semantic`` and ``dtype`` matter); ``None`` compares
            as a plain scalar field.
        atol, rtol: the allowed difference, in the unit of the semantic (degrees for normals).
        mask: ``(H, W)`` or ``(H, W, 1)``; pixels where it is zero / False are ignored.
        max_fraction: the fraction of the compared pixels that may differ (golden-image
            style: a few pixels on a silhouette may flip); 0 requires every pixel to agree.
        name: what to call the buffer in the message and the image files.
        out_dir: where a failure writes ``<name>.got.png``, ``<name>.expected.png`` and
            ``<name>.diff.png``; default :func:`failure_output_dir`.  The difference image is
            grey (black = equal, white = the largest difference within tolerance), red where
            a pixel differs beyond the tolerance, dark blue where ``mask`` ignores it.

    Raises:
        AssertionError: the shapes differ, the mask selects no pixel, or more than
            ``max_fraction`` of the pixels differ; the message names the largest difference,
            its pixel, the count of differing pixels and the images written.
        ValueError: a tolerance that is negative or not finite, or ``rtol`` for normals.
    """
    for label, v in (("atol", atol), ("rtol", rtol), ("max_fraction", max_fraction)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise ValueError(f"assert_buffers_close: {label} must be a finite number >= 0, got {v!r}")
    if max_fraction > 1:
        raise ValueError(f"assert_buffers_close: max_fraction must be <= 1, got {max_fraction!r}")
    spec = spec if spec is not None else BufferSpec("float32", None, "scalar")
    if not isinstance(spec, BufferSpec):
        raise TypeError(f"assert_buffers_close compares image buffers; got a {spec.describe()}")
    semantic = spec.semantic
    if semantic in _ANGLE and rtol:
        raise ValueError("assert_buffers_close: rtol has no meaning for normals; atol is the angle in degrees")
    a, e = _as_hwc(actual), _as_hwc(expected)
    if a.shape != e.shape:
        raise AssertionError(f"{name}: shape {a.shape} does not match the expected {e.shape}")
    if semantic in _ANGLE and a.shape[2] < 3:
        raise ValueError(f"assert_buffers_close: {semantic} buffers have 3 or 4 channels, got shape {a.shape}")
    considered = _mask(mask, a.shape[:2], name)
    n_considered = int(np.count_nonzero(considered))
    if n_considered == 0:
        raise AssertionError(f"{name}: the mask selects no pixel, so nothing would be compared")

    measure, bad, how, unit = _difference(a, e, semantic, float(atol), float(rtol))
    bad &= considered
    n_bad = int(np.count_nonzero(bad))
    if n_bad <= math.floor(max_fraction * n_considered + 1e-9):
        return

    ranked = np.where(considered, np.nan_to_num(measure, nan=np.inf), -1.0)
    y, x = np.unravel_index(int(np.argmax(ranked)), ranked.shape)
    if not bad[y, x]:  # the largest difference is within tolerance (rtol): show a failing pixel
        y, x = np.unravel_index(int(np.argmax(np.where(bad, ranked, -1.0))), ranked.shape)
    written = _write_failure_images(a, e, measure, bad, considered, semantic, spec, name, out_dir)
    tol = f"{atol:g} degrees" if semantic in _ANGLE else f"atol={atol:g}, rtol={rtol:g}"
    raise AssertionError(
        f"{name} ({spec.describe()}, compared {how}): {n_bad} of {n_considered} pixels differ beyond {tol} "
        f"({n_bad / n_considered:.3%}; at most {max_fraction:.3%} may); largest difference "
        f"{measure[y, x]:.6g}{unit} at pixel (x={x}, y={y}): got {_show(a[y, x])}, expected {_show(e[y, x])}; "
        f"images: {', '.join(str(p) for p in written)}"
    )


def _as_hwc(value: Any) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind not in "fiub":
        raise TypeError(f"assert_buffers_close compares real arrays, got dtype {arr.dtype}")
    if arr.ndim == 2:
        arr = arr[..., np.newaxis]
    if arr.ndim != 3:
        raise AssertionError(f"expected an (H, W, C) buffer, got shape {arr.shape}")
    return arr


def _mask(mask: Any, shape: tuple[int, int], name: str) -> np.ndarray:
    if mask is None:
        return np.ones(shape, bool)
    m = np.asarray(mask)
    if m.ndim == 3 and m.shape[2] == 1:
        m = m[..., 0]
    if m.shape != shape:
        raise AssertionError(f"{name}: mask shape {np.shape(mask)} does not match the buffer's {shape}")
    return m.astype(bool) if m.dtype == bool else np.nan_to_num(m.astype(np.float64)) > 0


def _elementwise(a: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """float64 copies and ``|a - e|`` per element: 0 for equal infinities, inf for NaN or a
    finite value against an infinite one."""
    af, ef = a.astype(np.float64), e.astype(np.float64)
    finite = np.isfinite(af) & np.isfinite(ef)
    same_inf = np.isinf(af) & (af == ef)
    with np.errstate(invalid="ignore"):
        diff = np.where(finite, np.abs(np.where(finite, af - ef, 0.0)), np.where(same_inf, 0.0, np.inf))
    return af, ef, diff


def _difference(a: np.ndarray, e: np.ndarray, semantic: str, atol: float, rtol: float
                ) -> tuple[np.ndarray, np.ndarray, str, str]:
    """Per pixel ``(measure, bad, how it was compared, unit)``; ``measure`` is what the message reports."""
    af, ef, diff = _elementwise(a, e)
    scale = np.where(np.isfinite(ef), np.abs(ef), 0.0)
    if semantic in _ANGLE:
        va, ve = af[..., :3], ef[..., :3]
        la, le = np.linalg.norm(va, axis=-1), np.linalg.norm(ve, axis=-1)
        ok = np.isfinite(la) & np.isfinite(le)
        va, ve = np.where(ok[..., None], va, 0.0), np.where(ok[..., None], ve, 0.0)
        angle = np.degrees(np.arctan2(np.linalg.norm(np.cross(va, ve), axis=-1), np.sum(va * ve, axis=-1)))
        angle = np.where((la == 0) & (le == 0), 0.0, np.where((la == 0) | (le == 0) | ~ok, np.inf, angle))
        if a.shape[2] > 3:  # tangent handedness
            angle = np.where(np.any(diff[..., 3:] > 0, axis=-1), np.inf, angle)
        return angle, angle > atol, "by angle", " degrees"
    if semantic in _DISTANCE:
        dist = np.sqrt(np.sum(np.where(np.isfinite(diff), diff, 0.0) ** 2, axis=-1))
        dist = np.where(np.all(np.isfinite(diff), axis=-1), dist, np.inf)
        return dist, dist > atol + rtol * np.linalg.norm(scale, axis=-1), "by distance", ""
    bad = np.any(diff > atol + rtol * scale, axis=-1)
    if semantic in _RELATIVE:
        rel = np.where(scale > 0, diff / np.where(scale > 0, scale, 1.0), diff)
        return np.max(rel, axis=-1), bad, "by relative error, +inf matching exactly", " (relative)"
    return np.max(diff, axis=-1), bad, "by absolute difference", ""


def _show(v: np.ndarray) -> str:
    vals = [int(x) if v.dtype.kind in "iub" else float(x) for x in v]
    text = ", ".join(str(x) if isinstance(x, int) else f"{x:.6g}" for x in vals)
    return text if len(vals) == 1 else f"[{text}]"


# -- failure images ------------------------------------------------------------------------------

_test_output: Callable[[], Path] | None = None


def _use_test_output(provider: Callable[[], Path] | None) -> None:
    """Set by the pytest plugin around each test: where that test's failure images go."""
    global _test_output
    _test_output = provider


def failure_output_dir(out_dir: str | os.PathLike[str] | None = None) -> Path:
    """Where a failing comparison writes its images (the directory is created).

    In order: ``out_dir``; ``$RENDERGRAPH_TEST_OUTPUT`` (:data:`OUTPUT_ENV`); under pytest
    with rendergraph installed, the current test's own temporary directory (the one
    ``tmp_path`` uses, so ``--basetemp`` moves it); otherwise a new temporary directory.
    """
    if out_dir is not None:
        path = Path(out_dir)
    elif os.environ.get(OUTPUT_ENV):
        path = Path(os.environ[OUTPUT_ENV])
    elif _test_output is not None:
        path = _test_output()
    else:
        path = Path(tempfile.mkdtemp(prefix="rendergraph-failure-"))
    path.mkdir(parents=True, exist_ok=True)
    return path


def _preview_range(a: np.ndarray, e: np.ndarray, semantic: str, dtype: str) -> tuple[float, float]:
    if semantic in _ANGLE:
        return -1.0, 1.0
    if dtype == "uint8":
        return 0.0, 255.0
    values = np.concatenate([x[np.isfinite(x)].ravel() for x in (a.astype(np.float64), e.astype(np.float64))])
    return (float(values.min()), float(values.max())) if values.size else (0.0, 1.0)


def _preview(arr: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``(H, W, C)`` to an 8-bit grey (one channel) or RGB (the first three) picture."""
    chans = [preview_channel(arr[..., c], lo=lo, hi=hi) for c in range(min(arr.shape[2], 3))]
    if len(chans) == 1:
        return chans[0]
    if len(chans) == 2:
        chans.append(np.zeros_like(chans[0]))
    return np.stack(chans, axis=-1)


def _write_failure_images(a: np.ndarray, e: np.ndarray, measure: np.ndarray, bad: np.ndarray,
                          considered: np.ndarray, semantic: str, spec: BufferSpec, name: str,
                          out_dir: Any) -> list[Path]:
    directory = failure_output_dir(out_dir)
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", name) or "buffer"
    lo, hi = _preview_range(a, e, semantic, spec.dtype)
    ok = considered & ~bad
    finite_ok = measure[ok & np.isfinite(measure)]
    top = float(finite_ok.max()) if finite_ok.size else 0.0
    grey = preview_channel(np.where(ok, measure, 0.0), lo=0.0, hi=top) if top > 0 else np.zeros(measure.shape, np.uint8)
    diff = np.stack([grey] * 3, axis=-1)
    diff[bad] = (255, 0, 0)
    diff[~considered] = (0, 0, 96)
    paths = [directory / f"{stem}.got.png", directory / f"{stem}.expected.png", directory / f"{stem}.diff.png"]
    for path, picture in zip(paths, (_preview(a, lo, hi), _preview(e, lo, hi), diff)):
        write_png(path, picture)
    return paths


# -- golden files --------------------------------------------------------------------------------

_GOLDEN_FORMAT = "rendergraph.golden/1"
_HALF_MAX = 65504.0
#: Largest relative rounding error of storing a float as half (round to nearest, 11-bit significand).
_HALF_RELATIVE = 2.0 ** -11 / (1.0 - 2.0 ** -11)
#: Largest absolute rounding error among half's subnormals (spacing 2**-24).
_HALF_ABSOLUTE = 2.0 ** -25


@dataclass(frozen=True)
class Tolerance:
    """One rule a golden comparison must satisfy (see :func:`assert_buffers_close`).

    Several rules may be given for one buffer; all must hold.  ``[Tolerance(max_fraction=0.01),
    Tolerance(atol=1, max_fraction=0.001)]`` on an 8-bit image says: at most 1% of the pixels
    may change at all, and at most 0.1% by more than one level.
    """

    atol: float = 0.0
    rtol: float = 0.0
    max_fraction: float = 0.0

    def describe(self) -> str:
        return f"atol={self.atol:g}, rtol={self.rtol:g}, max_fraction={self.max_fraction:g}"


ToleranceArg = Tolerance | Sequence[Tolerance] | Mapping[str, Tolerance | Sequence[Tolerance]] | None


def golden_paths(reference: str | os.PathLike[str], values: Any, spec: TypeSpec | None = None) -> dict[str | None, Path]:
    """The files :func:`check_golden` reads or writes for ``values``: ``{port: path}`` (port
    ``None`` for a single array).  8-bit buffers are PNG files, everything else EXR."""
    return {port: _golden_path(Path(reference), port, s) for port, _, s in _buffers(values, spec)}


def check_golden(
    reference: str | os.PathLike[str],
    values: Any,
    spec: TypeSpec | Mapping[str, TypeSpec] | None = None,
    *,
    tolerance: ToleranceArg = None,
    mask: Any = None,
    update: bool = False,
    precision: str = "half",
    out_dir: str | os.PathLike[str] | None = None,
) -> list[Path]:
    """Compare buffers with stored reference files, or (``update=True``) write those files.

    Args:
        reference: path of the references without suffix, e.g. ``tests/golden/deferred``.
            A single array is stored as ``deferred.png`` / ``deferred.exr``; several as
            ``deferred.<port>.png`` / ``.exr`` (8-bit buffers as PNG, others as EXR).
        values: what :func:`run_node` returns, a :class:`~rendergraph.executor.RunResult`
            (its requested outputs), a mapping ``{port: array}`` with ``spec`` a mapping of
            their specs, or one array with its ``spec``.
        tolerance: a :class:`Tolerance`, a list of them (all must hold), or a mapping from
            port to either; default exact.
        mask: pixels to compare: an ``(H, W[, 1])`` array, or the name of one of ``values``
            (e.g. ``"gb.mask"``); applied to the buffers of its size.
        update: write the references instead of comparing.
        precision: ``"half"`` stores float buffers as half floats (small files; the
            comparison then also allows the rounding that storing cost: at most ``2**-11``
            relative, ``2**-25`` absolute, or the angle it makes for normals) or
            ``"float"`` (float32, exact).  Values beyond half's range are stored as float32.
        out_dir: where failure images go (see :func:`assert_buffers_close`).

    Returns:
        The reference files read or written.

    Raises:
        AssertionError: a reference is missing, holds another type or size, or differs;
            one message lists every buffer that failed, each with its images.
    """
    if precision not in ("half", "float"):
        raise ValueError(f"check_golden: precision must be 'half' or 'float', got {precision!r}")
    buffers = _buffers(values, spec)
    base = Path(reference)
    paths: list[Path] = []
    if update:
        for port, array, s in buffers:
            path = _golden_path(base, port, s)
            _write_golden(path, array, s, precision)
            paths.append(path)
        return paths
    mask_array = values[mask] if isinstance(mask, str) else mask
    failures = []
    for port, array, s in buffers:
        path = _golden_path(base, port, s)
        paths.append(path)
        label = base.name if port is None else f"{base.name}.{port}"
        try:
            expected, storage = _read_golden(path, s)
            if expected.shape != np.shape(array):
                raise AssertionError(f"{path}: the reference is {expected.shape}, the output {np.shape(array)}")
            m = mask_array if mask_array is not None and np.shape(mask_array)[:2] == np.shape(array)[:2] else None
            for rule in _rules(tolerance, port):
                atol, rtol = rule.atol, rule.rtol
                if storage == "half":
                    if s.semantic in _ANGLE:
                        atol += math.degrees(math.asin(_HALF_RELATIVE + 2 * _HALF_ABSOLUTE))
                    else:
                        atol, rtol = atol + 2 * _HALF_ABSOLUTE, rtol + _HALF_RELATIVE
                assert_buffers_close(array, expected, s, atol=atol, rtol=rtol, mask=m, max_fraction=rule.max_fraction,
                                     name=label, out_dir=out_dir)
        except AssertionError as exc:
            failures.append(f"{exc}" if str(exc).startswith(str(path)) else f"{path}: {exc}")
    if failures:
        raise AssertionError(
            "golden comparison failed:\n" + "\n".join(f"- {f}" for f in failures)
            + "\nIf the change is intended, regenerate the references (pytest --rendergraph-update-golden, or "
              "check_golden(..., update=True)) and say why in the commit that changes them.")
    return paths


def _buffers(values: Any, spec: Any) -> list[tuple[str | None, np.ndarray, BufferSpec]]:
    if isinstance(values, RunResult):
        items = [(str(r), values[r], values.plan.node(r.node).output_specs[r.port]) for r in values.plan.requested]
    elif isinstance(values, NodeOutputs):
        items = [(p, v, values.specs[p]) for p, v in values.items()]
    elif isinstance(values, Mapping):
        if not isinstance(spec, Mapping):
            raise TypeError("check_golden: with a mapping of buffers, give spec as a mapping {name: BufferSpec}")
        missing = [p for p in values if p not in spec]
        if missing:
            raise TypeError(f"check_golden: no spec for {', '.join(missing)}")
        items = [(p, v, spec[p]) for p, v in values.items()]
    else:
        if not isinstance(spec, BufferSpec):
            raise TypeError("check_golden: give the buffer's BufferSpec as spec=")
        items = [(None, values, spec)]
    out = []
    for port, value, s in items:
        if not isinstance(s, BufferSpec):
            raise TypeError(f"check_golden: '{port}' is a {s.describe()}; golden files hold image buffers")
        why = s.check_array(value)
        if why:
            raise TypeError(f"check_golden: '{port or 'the buffer'}' is not a valid {s.describe()}: {why}")
        out.append((port, value, s))
    return out


def _rules(tolerance: ToleranceArg, port: str | None) -> list[Tolerance]:
    if isinstance(tolerance, Mapping):
        tolerance = tolerance.get(port) if port in tolerance else tolerance.get("*")
    if tolerance is None:
        return [Tolerance()]
    return [tolerance] if isinstance(tolerance, Tolerance) else list(tolerance)


def _golden_path(base: Path, port: str | None, spec: BufferSpec) -> Path:
    suffix = ".png" if _as_png(spec) else ".exr"
    return base.with_name(base.name + ("" if port is None else f".{port}") + suffix)


def _as_png(spec: BufferSpec) -> bool:
    return spec.dtype == "uint8" and spec.channels in (1, 2, 3, 4)


def _write_golden(path: Path, array: np.ndarray, spec: BufferSpec, precision: str) -> None:
    if _as_png(spec):
        write_png(path, array)
        return
    a = np.asarray(array)
    storage = "int" if a.dtype.kind in "iu" else "float"
    if storage == "float" and precision == "half":
        finite = a[np.isfinite(a)]
        storage = "half" if not finite.size or float(np.max(np.abs(finite))) <= _HALF_MAX else "float"
    names = [f"c{i}" for i in range(a.shape[2])]
    info = {"format": _GOLDEN_FORMAT, "spec": spec.to_json(), "storage": storage, "channels": names}
    write_exr(path, {n: np.ascontiguousarray(a[..., i]) for i, n in enumerate(names)},
              header={"golden": json.dumps(info, sort_keys=True)}, half=names if storage == "half" else ())


def _read_golden(path: Path, spec: BufferSpec) -> tuple[np.ndarray, str]:
    """The stored reference as an array of ``spec.dtype``, and how it was stored."""
    if not path.exists():
        raise AssertionError(f"{path}: no golden reference; create it with pytest --rendergraph-update-golden "
                             "(or check_golden(..., update=True)) and commit it")
    if path.suffix == ".png":
        return read_png(path), "exact"
    image = read_exr(path)
    try:
        info = json.loads(str(image.header["golden"]))
        stored = spec_from_json(info["spec"])
        planes = [image.channels[n] for n in info["channels"]]
    except (KeyError, TypeError, ValueError) as exc:
        raise AssertionError(f"{path}: not a golden reference written by check_golden ({exc!r})") from None
    if stored != spec:
        raise AssertionError(f"{path}: the reference holds {stored.describe()}, the output is {spec.describe()}")
    return np.stack(planes, axis=-1).astype(spec.dtype), str(info["storage"])
