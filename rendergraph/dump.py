"""EXR dumps of node outputs, and reading them back as typed buffers.

Two writers share one encoding (``docs/cache-and-dumps.md`` is the user's guide):

* :class:`DirectoryDump` (``--dump DIR``): ``DIR/<node>.exr`` per dumped node, one layer per
  output port (``normal.X``, ``depth.Z``, ``albedo.R``, ``CryptoObject00.R``); outputs of
  another size or seen from another camera than the node's first go to
  ``DIR/<node>.<port>.exr``.
* :class:`MultiLayerDump` (``--dump-file run.exr``): every dumped node in one file, layers
  ``<node>.<port>.<channel>``.  All layers of one size and camera share one part, so the
  usual run is a single-part file (what Blender's multilayer reader, Nuke and OIIO's tools
  all read as layers); a shadow map or supersampled buffer adds a part of its own size.

How values are stored (see :func:`encode_port`):

==========================  =================================================================
float32 buffers             FLOAT, or HALF when the precision policy allows it
float16 buffers             HALF
int32 / uint32 / uint8 ids  FLOAT holding the exact integers (exact up to 2**24; beyond, two
                            layers ``<port>.hi`` / ``<port>.lo`` with ``v = hi * 65536 + lo``)
uint8 ``srgb`` colour       the linear colour it encodes (FLOAT or HALF), never UINT
resources with ``to_exr``   their own channels and attributes (Cryptomatte)
resources with a payload    each array as ``<port>.<array>.<suffix>`` (``map.depth.Z``)
other resources             nothing (the scene): a node with nothing to show is not dumped
==========================  =================================================================

Precision (``--dump-precision``): ``float`` stores float32 buffers as FLOAT; ``half`` as
HALF; ``auto`` (the default) as HALF where the buffer's meaning is in
:data:`HALF_SEMANTICS` and its finite values fit half's range, else FLOAT.  Replay through
:func:`read_dump` restores the original dtype: ids and sRGB bytes exactly, float32 bit for
bit from FLOAT and within half's rounding from HALF.

Header (under ``rendergraph/``; in a multi-layer file each node's keys are
``rendergraph/<node>/<key>``): ``node``, ``pass``, ``params`` (JSON), ``key``, ``graph``,
``ports`` (JSON: each port's spec, channel names and encoding, so a dump loads back with its
exact types), ``skipped`` (ports with nothing to show); per file or part: ``camera``,
``near``, ``far``, ``depth`` and the standard ``worldToCamera``, ``worldToNDC``,
``screenWindowWidth``, ``screenWindowCenter`` (:mod:`rendergraph.render.camera_attributes`).
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .buffers import CHANNEL_NAMES, BufferSpec, ResourceSpec, TypeSpec, spec_from_json
from .errors import ExrError, RenderGraphError
from .exr import ExrPart, read_exr_parts, write_exr, write_exr_parts
from .fileerrors import check_directory_target, check_file_target, check_name, ensure_directory
from .graph import PortRef
from .imageio import linear_to_srgb, srgb_to_linear
from .jsonfile import parse_json

if TYPE_CHECKING:
    from .compile import Plan, PlannedNode
    from .graph import Graph

__all__ = [
    "HALF_SEMANTICS",
    "ID_EXACT_LIMIT",
    "PRECISIONS",
    "DirectoryDump",
    "Dump",
    "MultiLayerDump",
    "buffer_channels",
    "encode_port",
    "make_dump",
    "read_dump",
]

PRECISIONS = ("auto", "half", "float")
#: Meanings for which half (11 significant bits, finite up to 65504) is enough in a dump:
#: display colour, reflectances, unit vectors and [0, 1] fractions.  Depth, position, uv,
#: shininess, ids and every plugin semantic stay float.  The measured error of each is in
#: docs/cache-and-dumps.md (``benchmarks/dump_precision.py``).
HALF_SEMANTICS = frozenset({"color", "srgb", "albedo", "specular", "normal", "tangent", "ao", "visibility",
                            "mask", "lines"})
HALF_MAX = 65504.0
#: Every integer of magnitude up to this is exact in float32.
ID_EXACT_LIMIT = 1 << 24
_HI_LO = 1 << 16

#: Resources that give the *view* camera of every buffer computed from them (the scene),
#: and resources that carry their own camera (a shadow map's light): resource name ->
#: ``"module:function"`` returning ``(standard attributes, rendergraph header)``, imported
#: on first use so the framework names, but does not import, the render code.
VIEW_CAMERAS: dict[str, str] = {"scene": "rendergraph.render.camera_attributes:scene_camera_attributes"}
OWN_CAMERAS: dict[str, str] = {"shadow_map": "rendergraph.render.camera_attributes:shadow_map_camera_attributes"}


def _function(name: str) -> Callable[..., Any]:
    module, _, attr = name.partition(":")
    return getattr(importlib.import_module(module), attr)


# -- encoding one port ---------------------------------------------------------------------------


@dataclass
class Layer:
    """One port's channels as they go into a file.

    Attributes:
        port: the output port.
        channels: ``{full channel name: (H, W) float32 or float16}``, in order.
        half: names among ``channels`` stored as HALF.
        info: the port's entry in the ``ports`` header (spec, channels, encoding ...).
        attributes: standard attributes the port contributes (Cryptomatte's).
        camera: ``(standard attributes, rendergraph header)`` of the camera the port is
            seen from, or ``None``.
    """

    port: str
    channels: dict[str, np.ndarray]
    half: list[str]
    info: dict[str, Any]
    attributes: dict[str, Any] = field(default_factory=dict)
    camera: tuple[dict[str, Any], dict[str, Any]] | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return next(iter(self.channels.values())).shape  # type: ignore[return-value]


def buffer_channels(port: str, spec: BufferSpec, value: np.ndarray) -> dict[str, np.ndarray]:
    """Split an ``(H, W, C)`` buffer into ``{channel name: (H, W)}`` (names as :meth:`BufferSpec.channel_names`)."""
    return {name: np.ascontiguousarray(value[..., i]) for i, name in enumerate(spec.channel_names(port))}


def _suffixes(semantic: str, n: int) -> list[str]:
    names = list(CHANNEL_NAMES.get(semantic, ()))
    if n == 1 and not names:
        return ["Y"]
    if len(names) < n:
        return [f"c{i}" for i in range(n)]
    return names[:n]


def _wants_half(spec: BufferSpec, value: np.ndarray, precision: str, where: str) -> bool:
    if spec.dtype == "float16":
        return True
    if precision == "float":
        return False
    finite = value[np.isfinite(value)]
    fits = finite.size == 0 or float(np.abs(finite).max()) <= HALF_MAX
    if precision == "half":
        if not fits:
            raise ExrError(f"{where} holds values up to {float(np.abs(finite).max()):g}, beyond half's range "
                           f"({HALF_MAX:g}); they would be stored as infinity",
                           hint="use --dump-precision auto (float where half does not fit) or float")
        return True
    return spec.semantic in HALF_SEMANTICS and fits


def encode_port(prefix: str, port: str, spec: TypeSpec, value: Any, *, precision: str = "auto",
                where: str = "") -> Layer | None:
    """The :class:`Layer` of one output, channel names prefixed with ``prefix`` (``""`` in a
    per-node file, ``"<node>."`` in a multi-layer file); ``None`` when there is nothing to show."""
    if precision not in PRECISIONS:
        raise ExrError(f"unknown dump precision {precision!r}", hint=f"use one of {', '.join(PRECISIONS)}")
    where = where or f"output '{port}'"
    if isinstance(spec, BufferSpec):
        return _encode_buffer(prefix, port, spec, np.asarray(value), precision, where)
    if not isinstance(spec, ResourceSpec):
        return None
    camera = _function(OWN_CAMERAS[spec.name])(value) if spec.name in OWN_CAMERAS else None
    if hasattr(value, "to_exr") and hasattr(spec.type, "from_exr"):
        channels, attributes, meta = value.to_exr(prefix)
        channels = {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in channels.items()}
        return Layer(port, channels, [], {"spec": spec.to_json(), "channels": list(channels), "exr": meta},
                     dict(attributes), camera)
    if spec.serializable:
        arrays, meta = value.to_payload()
        channels: dict[str, np.ndarray] = {}
        layout = {}
        for aname, arr in arrays.items():
            a = np.asarray(arr)
            a3 = a[..., None] if a.ndim == 2 else a
            if a3.ndim != 3 or a.dtype.kind != "f":
                raise ExrError(f"resource '{spec.name}' array '{aname}' is {a.dtype} {a.shape}; only float "
                               "(H, W[, C]) arrays can be dumped", port=port)
            names = [f"{prefix}{port}.{aname}.{s}" for s in _suffixes(aname, a3.shape[2])]
            for c, name in enumerate(names):
                channels[name] = np.ascontiguousarray(a3[..., c], dtype=np.float32)
            layout[aname] = {"shape": list(a.shape), "channels": names}
        return Layer(port, channels, [], {"spec": spec.to_json(), "channels": list(channels), "payload": meta,
                                          "arrays": layout}, {}, camera)
    return None


def _encode_buffer(prefix: str, port: str, spec: BufferSpec, value: np.ndarray, precision: str,
                   where: str) -> Layer:
    names = [prefix + n for n in spec.channel_names(port)]
    info: dict[str, Any] = {"spec": spec.to_json()}
    if value.dtype.kind == "f":
        half = _wants_half(spec, value, precision, where)
        channels = {n: np.ascontiguousarray(value[..., i]) for i, n in enumerate(names)}
        info.update(channels=names, encoding="half" if half else "float")
        return Layer(port, channels, list(channels) if half else [], info)
    if spec.semantic == "srgb" and value.dtype == np.uint8:
        linear = srgb_to_linear(value.astype(np.float64) / 255.0)
        if value.shape[2] in (2, 4):  # the last channel is linear alpha (as encode_srgb8 writes it)
            linear[..., -1] = value[..., -1] / 255.0
        linear = linear.astype(np.float32)
        half = precision != "float"  # every code survives half exactly (tests/test_dump.py)
        channels = {n: np.ascontiguousarray(linear[..., i]) for i, n in enumerate(names)}
        info.update(channels=names, encoding="srgb8_linear")
        return Layer(port, channels, list(channels) if half else [], info)
    wide = value.astype(np.int64)
    lo, hi = (int(wide.min()), int(wide.max())) if wide.size else (0, 0)
    if -ID_EXACT_LIMIT <= lo and hi <= ID_EXACT_LIMIT:
        channels = {n: np.ascontiguousarray(wide[..., i], dtype=np.float32) for i, n in enumerate(names)}
        info.update(channels=names, encoding="float_int")
        return Layer(port, channels, [], info)
    # Beyond 2**24 a float32 cannot hold every integer: split into two exact halves.
    high, low = np.divmod(wide, _HI_LO)
    sfx = [n[len(prefix) + len(port) + 1:] for n in names]
    hi_names = [f"{prefix}{port}.hi.{s}" for s in sfx]
    lo_names = [f"{prefix}{port}.lo.{s}" for s in sfx]
    channels = {n: np.ascontiguousarray(high[..., i], dtype=np.float32) for i, n in enumerate(hi_names)}
    channels.update({n: np.ascontiguousarray(low[..., i], dtype=np.float32) for i, n in enumerate(lo_names)})
    info.update(channels=hi_names + lo_names, encoding="float_int_hi_lo", hi=hi_names, lo=lo_names)
    return Layer(port, channels, [], info)


# -- the writers -----------------------------------------------------------------------------------


class Dump:
    """Base of the dump writers; the executor drives it (one instance per run):

    1. :meth:`start` with the plan: returns the outputs the dump needs (the dumped nodes'
       outputs and the scenes their cameras come from);
    2. :meth:`node_done` after every node, in schedule order, with the values it has;
    3. :meth:`close`: writes what is left; returns the paths written.
    """

    def __init__(self, *, nodes: Iterable[str] | None = None, precision: str = "auto") -> None:
        if precision not in PRECISIONS:
            raise RenderGraphError(f"unknown dump precision {precision!r}", hint=f"use one of {', '.join(PRECISIONS)}")
        self.only = None if nodes is None else list(nodes)
        self.precision = precision
        self.to_dump: set[str] = set()
        self.written: list[str] = []
        self._graph: Graph | None = None
        self._view_source: dict[str, PortRef | None] = {}
        self._view_camera: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {}
        self._requested: list[tuple[str, str]] = []

    def start(self, plan: Plan, graph: Graph) -> set[PortRef]:
        scheduled = [n.id for n in plan.order]
        if self.only is not None:
            unknown = [n for n in self.only if n not in graph.nodes]
            if unknown:
                raise RenderGraphError(f"--dump-nodes names unknown node(s) {', '.join(unknown)}",
                                       file=graph.source, hint=f"the nodes are: {', '.join(graph.nodes)}")
        self.to_dump = set(scheduled) if self.only is None else set(self.only) & set(scheduled)
        self._graph = graph
        self._requested = [(r.node, r.port) for r in plan.requested]
        needed = set()
        for node in plan.order:
            self._view_source[node.id] = src = _view_source(plan, node)
            if node.id in self.to_dump:
                needed |= {PortRef(node.id, p) for p in node.demanded}
                if src is not None:
                    needed.add(src)
        return needed

    def node_done(self, node: PlannedNode, values: Mapping[str, Any], *, key: str) -> None:
        for port, value in values.items():
            spec = node.output_specs.get(port)
            if isinstance(spec, ResourceSpec) and spec.name in VIEW_CAMERAS:
                self._view_camera[f"{node.id}.{port}"] = _function(VIEW_CAMERAS[spec.name])(value)
        if node.id not in self.to_dump:
            return
        src = self._view_source.get(node.id)
        view = self._view_camera.get(str(src)) if src is not None else None
        layers, skipped = [], []
        for port, value in values.items():
            layer = encode_port(self._prefix(node.id), port, node.output_specs[port], value,
                                precision=self.precision, where=f"node '{node.id}' output '{port}'")
            if layer is None:
                skipped.append(port)
                continue
            if layer.camera is None:
                layer.camera = view
            layers.append(layer)
        if layers:
            self._add(node, layers, skipped, key)

    def close(self) -> list[str]:
        return self.written

    def _node_header(self, node: PlannedNode, layers: list[Layer], skipped: list[str], key: str) -> dict[str, Any]:
        graph = self._graph
        return {"node": node.id, "pass": node.pass_cls.name,
                "params": json.dumps(node.canonical_params, sort_keys=True), "key": key,
                "graph": (graph.source or "") if graph is not None else "",
                "ports": json.dumps({layer.port: layer.info for layer in layers}, sort_keys=True),
                "skipped": ",".join(skipped)}

    def _prefix(self, node_id: str) -> str:  # pragma: no cover - abstract
        raise NotImplementedError

    def _add(self, node: PlannedNode, layers: list[Layer], skipped: list[str], key: str) -> None:  # pragma: no cover
        raise NotImplementedError


def _view_source(plan: Plan, node: PlannedNode) -> PortRef | None:
    """The nearest upstream output (breadth-first over inputs) whose resource gives the view
    camera: the scene the node's buffers were rendered from."""
    seen: set[str] = set()
    frontier = [node]
    while frontier:
        nxt = []
        for n in frontier:
            for port in sorted(n.inputs):
                ref = n.inputs[port]
                producer = plan.node(ref.node)
                spec = producer.output_specs.get(ref.port)
                if isinstance(spec, ResourceSpec) and spec.name in VIEW_CAMERAS:
                    return ref
                if ref.node not in seen:
                    seen.add(ref.node)
                    nxt.append(producer)
        frontier = nxt
    return None


def _groups(layers: list[Layer]) -> list[list[Layer]]:
    """Layers grouped by (size, camera), in first-seen order."""
    out: dict[tuple[Any, ...], list[Layer]] = {}
    for layer in layers:
        out.setdefault((layer.shape, _camera_id(layer.camera)), []).append(layer)
    return list(out.values())


def _camera_id(camera: tuple[dict[str, Any], dict[str, Any]] | None) -> Any:
    if camera is None:
        return None
    std, custom = camera
    return json.dumps({k: np.asarray(v, dtype=np.float32).tolist() if not isinstance(v, str) else v
                       for k, v in {**std, **custom}.items()}, sort_keys=True)


def _camera_parts(camera: tuple[dict[str, Any], dict[str, Any]] | None) -> tuple[dict[str, Any], dict[str, Any]]:
    return ({}, {}) if camera is None else (dict(camera[0]), dict(camera[1]))


class DirectoryDump(Dump):
    """``--dump DIR``: ``DIR/<node>.exr`` per dumped node (see the module docstring)."""

    def __init__(self, directory: str | Path, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.directory = Path(directory)

    def _prefix(self, node_id: str) -> str:
        return ""

    def start(self, plan: Plan, graph: Graph) -> set[PortRef]:
        check_directory_target(self.directory, "write dumps to")  # before anything runs
        return super().start(plan, graph)

    def _add(self, node: PlannedNode, layers: list[Layer], skipped: list[str], key: str) -> None:
        ensure_directory(self.directory, "write dumps to")
        for i, group in enumerate(_groups(layers)):
            std, custom = _camera_parts(group[0].camera)
            channels: dict[str, np.ndarray] = {}
            half: list[str] = []
            for layer in group:
                channels.update(layer.channels)
                half += layer.half
                std.update(layer.attributes)
            header = {**custom, **self._node_header(node, group, skipped, key), "precision": self.precision}
            path = self.directory / (f"{node.id}.exr" if i == 0 else f"{node.id}.{group[0].port}.exr")
            write_exr(path, channels, header=header, attributes=std, half=half)
            self.written.append(str(path))


class MultiLayerDump(Dump):
    """``--dump-file run.exr``: every dumped node in one multi-layer EXR, written by :meth:`close`.

    Layers are ``<node>.<port>.<channel>``.  One part per (size, camera): the one holding
    the run's first requested output (else the first dumped layer's) comes first and is
    named ``main``; any other is named after its first layer (``sun_map.map``).  Each node's header keys are
    ``rendergraph/<node>/<key>`` in every part that holds one of its layers.
    """

    def __init__(self, path: str | Path, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.path = Path(path)
        self._layers: list[tuple[PlannedNode, Layer, list[str], str]] = []

    def start(self, plan: Plan, graph: Graph) -> set[PortRef]:
        check_file_target(self.path)  # before anything runs
        return super().start(plan, graph)

    def _prefix(self, node_id: str) -> str:
        return f"{node_id}."

    def _add(self, node: PlannedNode, layers: list[Layer], skipped: list[str], key: str) -> None:
        self._layers += [(node, layer, skipped, key) for layer in layers]

    def close(self) -> list[str]:
        if not self._layers:
            return self.written
        groups: dict[tuple[Any, ...], list[tuple[PlannedNode, Layer, list[str], str]]] = {}
        for entry in self._layers:
            groups.setdefault((entry[1].shape, _camera_id(entry[1].camera)), []).append(entry)
        # The part holding the run's first requested output comes first and is "main": it
        # is what a viewer (and OIIO, subimage 0) shows when it opens the file.
        ordered = list(groups.values())
        first = next((i for i, entries in enumerate(ordered)
                      if any((n.id, layer.port) in self._requested[:1] for n, layer, _, _ in entries)), 0)
        ordered.insert(0, ordered.pop(first))
        parts = []
        for i, entries in enumerate(ordered):
            std, custom = _camera_parts(entries[0][1].camera)
            channels: dict[str, np.ndarray] = {}
            half: list[str] = []
            by_node: dict[str, tuple[PlannedNode, list[Layer], list[str], str]] = {}
            for node, layer, skipped, key in entries:
                channels.update(layer.channels)
                half += layer.half
                std.update(layer.attributes)
                by_node.setdefault(node.id, (node, [], skipped, key))[1].append(layer)
            header: dict[str, Any] = {**custom, "nodes": ",".join(by_node), "precision": self.precision,
                                      "graph": (self._graph.source or "") if self._graph is not None else ""}
            for nid, (node, node_layers, skipped, key) in by_node.items():
                for k, v in self._node_header(node, node_layers, skipped, key).items():
                    if k not in ("node", "graph"):
                        header[f"{nid}/{k}"] = v
            name = "main" if i == 0 else f"{entries[0][0].id}.{entries[0][1].port}"
            parts.append(ExrPart(name, channels, header, std, half))
        write_exr_parts(self.path, parts)
        self.written.append(str(self.path))
        return self.written


def make_dump(*, dump_dir: str | Path | None = None, dump_file: str | Path | None = None,
              nodes: Iterable[str] | None = None, precision: str = "auto") -> Dump | None:
    """The writer for ``--dump DIR`` or ``--dump-file FILE`` (not both), or ``None``."""
    if dump_dir is not None and dump_file is not None:
        raise RenderGraphError("--dump and --dump-file are exclusive", hint="choose one")
    if nodes is not None and dump_dir is None and dump_file is None:
        raise RenderGraphError("--dump-nodes needs --dump DIR or --dump-file FILE", hint="add --dump DIR")
    if dump_dir is not None:
        check_name(dump_dir, "write dumps to")  # "" would be the current directory
        return DirectoryDump(dump_dir, nodes=nodes, precision=precision)
    if dump_file is not None:
        check_name(dump_file)
        return MultiLayerDump(dump_file, nodes=nodes, precision=precision)
    return None


# -- reading back ----------------------------------------------------------------------------------


def read_dump(path: str | Path, resources: Mapping[str, ResourceSpec] | None = None, *, node: str | None = None
              ) -> tuple[dict[str, TypeSpec], dict[str, Any], dict[str, Any]]:
    """Read a dump (or any EXR) back as typed values.

    Args:
        path: a per-node dump, a multi-layer ``--dump-file``, or an EXR from another tool.
        resources: resource kinds by name (:func:`rendergraph.resources.known_resources`).
        node: which node of a multi-layer file; may be omitted when it holds one node.

    Returns:
        ``(specs, values, header)``: ``{port: spec}``, ``{port: (H, W, C) array or resource}``
        and the node's header (keys without prefix).  A file without a ``ports`` attribute
        (written by another tool) is read generically: channels are grouped by the prefix
        before their last dot; a group with ``R, G, B`` becomes ``float32x3 color`` (the bare
        top-level ``R, G, B`` is the port ``color``, a bare ``A`` the port ``alpha``), any
        other group ``float32xN scalar``.

    Raises:
        ExrError: the file cannot be read as a dump -- not an EXR, truncated, a multi-layer
            file and ``node`` is missing or not in it, or its header does not describe its
            channels (a ``ports`` header that is not a JSON object, names an unknown dtype or
            resource, lists channels the file lacks or of different sizes, values its type
            forbids, a Cryptomatte or payload that does not decode).  The message names the
            file, the port and what is wrong.
    """
    where = str(path)
    parts = read_exr_parts(path)
    channels: dict[str, np.ndarray] = {}
    for part in parts:
        channels.update(part.channels)
    nodes = _multi_layer_nodes(parts)
    if nodes:
        if node is None:
            if len(nodes) != 1:
                raise ExrError(f"the file holds {len(nodes)} nodes ({', '.join(nodes)})", file=where,
                               hint="name one with the exr pass's 'node' parameter")
            node = nodes[0]
        if node not in nodes:
            raise ExrError(f"the file holds no node '{node}'", file=where, param="node",
                           hint=f"it holds: {', '.join(nodes)}")
        ports: dict[str, Any] = {}
        header: dict[str, Any] = {"node": node}
        found = False
        for part in parts:
            if f"{node}/ports" in part.header:
                found = True
                ports.update(_ports_json(part.header[f"{node}/ports"], where, f"header '{node}/ports'"))
                header.update({k[len(node) + 1:]: v for k, v in part.header.items() if k.startswith(f"{node}/")})
                header.update({k: v for k, v in part.header.items() if "/" not in k and k != "nodes"})
        if not found:
            raise ExrError(f"the file lists node '{node}' but has no '{node}/ports' header for it", file=where,
                           hint="the file was edited or written incompletely; dump it again")
        header["ports"] = json.dumps(ports, sort_keys=True)
        return (*_decode_ports(ports, channels, resources, where), header)
    if node is not None:
        raise ExrError(f"parameter 'node' is '{node}' but the file is not a multi-layer dump", file=where,
                       param="node", hint="leave 'node' empty for a per-node file")
    header = dict(parts[0].header)
    ports_json = header.get("ports")
    if isinstance(ports_json, str) and ports_json.strip():
        return (*_decode_ports(_ports_json(ports_json, where, "header 'ports'"), channels, resources, where), header)
    if ports_json is not None and not isinstance(ports_json, str):
        raise ExrError(f"its header 'ports' is a {type(ports_json).__name__}, not JSON text", file=where,
                       hint="the file was edited; dump it again")
    specs, values = _read_generic(channels)
    return specs, values, header


def _ports_json(text: Any, where: str, what: str) -> dict[str, Any]:
    """The ``ports`` header as a dict of port -> dict, or an :class:`ExrError` saying why not."""
    if not isinstance(text, str):
        raise ExrError(f"its {what} is a {type(text).__name__}, not JSON text", file=where,
                       hint="the file was edited; dump it again")
    try:
        ports = parse_json(text, source=None, error=ExrError)
    except ExrError as exc:
        raise ExrError(f"its {what} is not valid JSON: {exc.message}", file=where,
                       hint="the file was edited; dump it again") from None
    if not isinstance(ports, dict):
        raise ExrError(f"its {what} must be a JSON object of ports, got {_json_kind(ports)}", file=where,
                       hint="the file was edited; dump it again")
    for port, info in ports.items():
        if not isinstance(info, dict) or not isinstance(info.get("spec"), dict):
            raise ExrError(f"its {what} describes port '{port}' as {_json_kind(info)} without a 'spec' object",
                           file=where, port=port, hint="the file was edited; dump it again")
        names = info.get("channels")
        if not isinstance(names, list) or not names or not all(isinstance(c, str) for c in names):
            raise ExrError(f"its {what} gives port '{port}' no list of channel names", file=where, port=port,
                           hint="the file was edited; dump it again")
    return ports


def _json_kind(value: Any) -> str:
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, bool) or value is None:
        return json.dumps(value)
    return "a number"


def _multi_layer_nodes(parts: list[Any]) -> list[str]:
    out: list[str] = []
    for part in parts:
        listed = part.header.get("nodes")
        if isinstance(listed, str) and listed:
            out += [n for n in listed.split(",") if n not in out]
    return out


def _decode_ports(ports: Mapping[str, Any], channels: Mapping[str, np.ndarray],
                  resources: Mapping[str, ResourceSpec] | None,
                  where: str) -> tuple[dict[str, TypeSpec], dict[str, Any]]:
    specs: dict[str, TypeSpec] = {}
    values: dict[str, Any] = {}
    for port, info in ports.items():
        try:
            spec = spec_from_json(info["spec"], dict(resources or {}))
        except (KeyError, TypeError, ValueError) as exc:
            text = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
            raise ExrError(f"port '{port}' has a type this version cannot read: {text}", file=where, port=port,
                           hint="the file was edited, or written by a plugin that is not installed") from None
        missing = [c for c in info["channels"] if c not in channels]
        if missing:
            raise ExrError(f"port '{port}' lists channel(s) the file lacks: {', '.join(missing)}", file=where,
                           port=port, hint="the file was edited or truncated; dump it again")
        sizes = {channels[c].shape for c in info["channels"]}
        if len(sizes) > 1:
            raise ExrError(f"port '{port}' has channels of different sizes ({', '.join(sorted(map(str, sizes)))})",
                           file=where, port=port, hint="the file was edited; dump it again")
        try:
            value = _decode_value(port, spec, info, channels)
        except ExrError as exc:
            raise ExrError(f"port '{port}' ({spec.describe()}): {exc.message}", file=where, port=port,
                           hint=exc.hint or "the file was edited; dump it again") from None
        except Exception as exc:  # noqa: BLE001 - the header describes channels it does not hold
            raise ExrError(f"port '{port}' ({spec.describe()}) does not decode: {type(exc).__name__}: {exc}",
                           file=where, port=port, hint="the file was edited; dump it again") from None
        why = spec.check_array(value)
        if why:
            raise ExrError(f"port '{port}' does not hold a valid {spec.describe()}: {why}", file=where, port=port,
                           hint="the file was edited; dump it again")
        values[port] = value
        specs[port] = spec
    return specs, values


def _decode_value(port: str, spec: TypeSpec, info: Mapping[str, Any], channels: Mapping[str, np.ndarray]) -> Any:
    """One port's value from its channels, as its ``ports`` entry describes them."""
    if isinstance(spec, BufferSpec):
        if spec.channels is not None and info.get("encoding") != "float_int_hi_lo" \
                and len(info["channels"]) != spec.channels:
            raise ExrError(f"port '{port}' is a {spec.describe()} but lists {len(info['channels'])} channel(s)")
        return _decode_buffer(spec, info, channels)
    if not spec.serializable and not hasattr(spec.type, "from_exr"):
        raise ExrError(f"port '{port}' claims a {spec.describe()}, which cannot be read from a file")
    if "exr" in info:
        return spec.type.from_exr({c: channels[c] for c in info["channels"]}, info["exr"])
    arrays = {}
    for aname, layout in info["arrays"].items():
        if isinstance(layout, dict):
            cols, shape = [channels[c] for c in layout["channels"]], layout["shape"]
        else:  # before the layout was recorded: channels "<port>.<array>.<i>", shape alone
            cols, shape = [channels[c] for c in info["channels"] if c.startswith(f"{port}.{aname}.")], layout
        arrays[aname] = np.stack(cols, axis=-1).reshape(shape)
    return spec.type.from_payload(arrays, info["payload"])


#: The ``encoding`` values of a buffer's ``ports`` entry (``""``: dumps of older versions).
ENCODINGS = ("", "float", "half", "srgb8_linear", "float_int", "float_int_hi_lo")


def _decode_buffer(spec: BufferSpec, info: Mapping[str, Any], channels: Mapping[str, np.ndarray]) -> np.ndarray:
    """The buffer a ``ports`` entry describes; an :class:`ExrError` when the stored values
    cannot be what the encoding wrote (ids that are not integers or out of their dtype's
    range, sRGB outside [0, 1])."""
    encoding = info.get("encoding", "")
    if encoding not in ENCODINGS:
        raise ExrError(f"unknown encoding {encoding!r}", hint=f"this version reads {', '.join(ENCODINGS[1:])}")
    if encoding == "float_int_hi_lo":
        hi = _integers(np.stack([channels[c] for c in info["hi"]], axis=-1))
        lo = _integers(np.stack([channels[c] for c in info["lo"]], axis=-1))
        return _in_range((hi * _HI_LO + lo), spec)
    stack = np.stack([channels[c] for c in info["channels"]], axis=-1)
    if encoding == "srgb8_linear":
        linear = stack.astype(np.float64)
        if linear.size and not (np.isfinite(linear).all() and linear.min() >= 0.0 and linear.max() <= 1.0):
            raise ExrError("sRGB colour stored as linear values outside [0, 1]")
        codes = np.floor(255.0 * linear_to_srgb(linear) + 0.5)
        if stack.shape[2] in (2, 4):
            codes[..., -1] = np.floor(255.0 * linear[..., -1] + 0.5)
        return np.clip(codes, 0, 255).astype(np.uint8)
    if encoding == "float_int" or (spec.dtype not in ("float32", "float16") and stack.dtype.kind == "f"):
        return _in_range(_integers(stack), spec)
    if spec.dtype not in ("float32", "float16"):
        return _in_range(stack.astype(np.int64), spec)  # UINT ids of older dumps
    return stack.astype(spec.dtype, copy=False)  # float / half


def _integers(stack: np.ndarray) -> np.ndarray:
    wide = stack.astype(np.float64)
    if wide.size and not (np.isfinite(wide).all() and (np.rint(wide) == wide).all()):
        raise ExrError("integer ids stored as values that are not integers")
    return wide.astype(np.int64)


def _in_range(values: np.ndarray, spec: BufferSpec) -> np.ndarray:
    info = np.iinfo(np.dtype(spec.dtype))
    if values.size and (values.min() < info.min or values.max() > info.max):
        raise ExrError(f"ids in [{int(values.min())}, {int(values.max())}] do not fit {spec.dtype}")
    return values.astype(spec.dtype)


def _read_generic(channels: Mapping[str, np.ndarray]) -> tuple[dict[str, TypeSpec], dict[str, Any]]:
    specs: dict[str, TypeSpec] = {}
    values: dict[str, Any] = {}
    groups: dict[str, list[str]] = {}
    for name in channels:
        prefix, _, _ = name.rpartition(".")
        groups.setdefault(prefix, []).append(name)
    for prefix, names in groups.items():
        by_suffix = {n.rpartition(".")[2]: n for n in names}
        port = prefix.replace(".", "_").replace("-", "_")
        if {"R", "G", "B"} <= by_suffix.keys():
            rgb = port or "color"
            specs[rgb] = BufferSpec("float32", 3, "color")
            values[rgb] = np.stack([channels[by_suffix[s]].astype(np.float32) for s in "RGB"], axis=-1)
            rest = [n for s, n in by_suffix.items() if s not in ("R", "G", "B")]
            if "A" in by_suffix:
                alpha = f"{port}_alpha" if port else "alpha"
                specs[alpha] = BufferSpec("float32", 1, "mask")
                values[alpha] = channels[by_suffix["A"]].astype(np.float32)[..., None]
                rest.remove(by_suffix["A"])
            names = rest
            port = f"{port}_other" if port else "image"
        if names:
            port = port or "image"
            specs[port] = BufferSpec("float32", len(names), "scalar")
            values[port] = np.stack([channels[c].astype(np.float32) for c in names], axis=-1)
    return specs, values
