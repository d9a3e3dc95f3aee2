"""EXR dumps of node outputs, and reading them back as typed buffers.

``--dump DIR`` writes ``DIR/<node>.exr`` per executed node: one channel per buffer channel,
named ``<port>.<suffix>`` from the port and its meaning (``normal.X``, ``depth.Z``,
``albedo.R``, ``ao.Y``; see :data:`rendergraph.buffers.CHANNEL_NAMES`).  float32 buffers are
stored as FLOAT, float16 as HALF, integer buffers as UINT (bit-exact, see
:mod:`rendergraph.exr`).  Header attributes (prefixed ``rendergraph:`` in the file):

=============  ==============================================================
``node``       node id
``pass``       pass name
``params``     canonical parameters, JSON
``key``        the node's content key
``graph``      the graph file (empty for graphs built in Python)
``ports``      JSON ``{port: {"spec": {...}, "channels": [...], "key": ...}}``
=============  ==============================================================

Outputs whose size differs from the node's first output go to ``<node>.<port>.exr``.
Resources that know how to serialize (``to_payload``) are written as their arrays, one
file per resource: ``<node>.<port>.exr`` with the metadata in a ``payload`` attribute.
Resources that cannot (the scene) are listed in ``skipped``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .buffers import BufferSpec, ResourceSpec, TypeSpec, spec_from_json
from .errors import ExrError

if False:  # pragma: no cover - typing only, avoids an import cycle
    from .compile import PlannedNode
    from .graph import Graph


def buffer_channels(port: str, spec: BufferSpec, value: np.ndarray) -> dict[str, np.ndarray]:
    """Split an ``(H, W, C)`` buffer into ``{channel name: (H, W)}``."""
    return {name: np.ascontiguousarray(value[..., i]) for i, name in enumerate(spec.channel_names(port))}


def dump_node(directory: Path, node: PlannedNode, values: Mapping[str, Any], *, key: str,
              graph: Graph | None = None) -> Path:
    """Write ``values`` (``{port: value}``) of ``node`` to ``directory/<node>.exr``; return its path."""
    from .exr import write_exr

    base_header: dict[str, str] = {
        "node": node.id, "pass": node.pass_cls.name, "params": json.dumps(node.canonical_params, sort_keys=True),
        "key": key, "graph": (graph.source or "") if graph is not None else "",
    }
    groups: dict[str, tuple[dict[str, np.ndarray], dict[str, Any], list[str]]] = {}
    skipped = []
    main_shape = None
    for port, value in values.items():
        spec = node.output_specs[port]
        if isinstance(spec, BufferSpec):
            shape = value.shape[:2]
            if main_shape is None:
                main_shape = shape
            target = node.id if shape == main_shape else f"{node.id}.{port}"
            chans = buffer_channels(port, spec, value)
            half = [c for c in chans if spec.dtype == "float16"]
            entry = groups.setdefault(target, ({}, {}, []))
            entry[0].update(chans)
            entry[1][port] = {"spec": spec.to_json(), "channels": list(chans)}
            entry[2].extend(half)
        elif isinstance(spec, ResourceSpec) and spec.serializable:
            arrays, meta = value.to_payload()
            chans = {}
            for aname, arr in arrays.items():
                a = np.asarray(arr)
                a = a[..., None] if a.ndim == 2 else a
                if a.ndim != 3:
                    raise ExrError(f"resource '{spec.name}' array '{aname}' has shape {a.shape}; only (H, W[, C]) "
                                   "arrays can be dumped", node=node.id, port=port)
                for c in range(a.shape[2]):
                    chans[f"{port}.{aname}.{c}"] = np.ascontiguousarray(a[..., c])
            groups[f"{node.id}.{port}"] = (chans, {port: {"spec": spec.to_json(), "channels": list(chans),
                                                          "payload": meta,
                                                          "arrays": {k: list(np.asarray(v).shape)
                                                                     for k, v in arrays.items()}}}, [])
        else:
            skipped.append(port)
    directory.mkdir(parents=True, exist_ok=True)
    first = None
    for target, (chans, ports, half) in groups.items():
        if not chans:
            continue
        header = dict(base_header, ports=json.dumps(ports, sort_keys=True), skipped=",".join(skipped))
        path = directory / f"{target}.exr"
        write_exr(path, chans, header=header, half=half)
        first = first or path
    if first is None:
        # Nothing image-like to write (e.g. a scene source): record that the node ran.
        path = directory / f"{node.id}.exr"
        write_exr(path, {"empty.Y": np.zeros((1, 1), np.float32)},
                  header=dict(base_header, ports="{}", skipped=",".join(skipped)))
        first = path
    return first


def read_dump(path: str | Path, resources: Mapping[str, ResourceSpec] | None = None
              ) -> tuple[dict[str, TypeSpec], dict[str, Any], dict[str, Any]]:
    """Read a dump (or any EXR) back as typed values.

    Returns:
        ``(specs, values, header)``: ``{port: spec}``, ``{port: (H, W, C) array or resource}``
        and the custom header.  A file without a ``ports`` attribute (written by another
        tool) is read generically: channels are grouped by the prefix before their last
        dot; ``R, G, B`` groups become ``float32x3 color``, others ``float32xN scalar``.
    """
    from .exr import read_exr

    image = read_exr(path)
    ports_json = image.header.get("ports")
    specs: dict[str, TypeSpec] = {}
    values: dict[str, Any] = {}
    if isinstance(ports_json, str) and ports_json.strip():
        ports = json.loads(ports_json)
        for port, info in ports.items():
            spec = spec_from_json(info["spec"], dict(resources or {}))
            if isinstance(spec, BufferSpec):
                stack = np.stack([image.channels[c] for c in info["channels"]], axis=-1)
                values[port] = stack.astype(spec.dtype, copy=False)
            else:
                arrays = {}
                for aname, shape in info["arrays"].items():
                    cols = [image.channels[c] for c in info["channels"] if c.startswith(f"{port}.{aname}.")]
                    a = np.stack(cols, axis=-1)
                    arrays[aname] = a.reshape(shape)
                values[port] = spec.type.from_payload(arrays, info["payload"])
            specs[port] = spec
        return specs, values, image.header
    groups: dict[str, list[str]] = {}
    for name in image.channels:
        prefix, _, _ = name.rpartition(".")
        groups.setdefault(prefix or "image", []).append(name)
    for prefix, names in groups.items():
        suffixes = [n.rpartition(".")[2] for n in names]
        port = prefix.replace(".", "_").replace("-", "_") or "image"
        if suffixes[:3] == ["R", "G", "B"] or sorted(suffixes[:3]) == ["B", "G", "R"]:
            order = [names[suffixes.index(s)] for s in ("R", "G", "B")]
            specs[port] = BufferSpec("float32", 3, "color")
        else:
            order = names
            specs[port] = BufferSpec("float32", len(names), "scalar")
        values[port] = np.stack([image.channels[c].astype(np.float32) for c in order], axis=-1)
    return specs, values, image.header
