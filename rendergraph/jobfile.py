"""``JOBS.json``: a batch of runs as a file, for ``rendergraph batch JOBS.json``.

A jobs file lists runs -- graphs, scenes, parameter settings, the outputs to write -- and
may expand a grid of settings or a corpus of scenes into many runs::

    {
      "format": "rendergraph.batch",
      "version": 1,
      "defaults": {"graph": "builtin:deferred", "set": {"scene.width": 256, "scene.height": 256}},
      "jobs": [
        {"name": "teapot", "out": "out/teapot.png"},
        {"name": "toon", "graph": "builtin:toon", "scene": ["builtin:teapot", "models/spider.glb"],
         "out": "out/toon_{scene}.png"},
        {"graph": "builtin:ssao", "vary": {"ao.samples": [4, 16], "ao.radius": [0.3, 0.6]},
         "outputs": ["ao_blur.ao"], "out": {"ao_blur.ao": "out/ao_{ao.samples}_{ao.radius}.exr"}}
      ]
    }

Top level: ``version`` (1, required), ``format`` (``"rendergraph.batch"``, optional),
``defaults`` (optional) and ``jobs`` (a non-empty list).  Each job, and ``defaults``, may have:

* ``graph``: a graph file or ``builtin:NAME`` (required, here or in ``defaults``);
* ``scene``: a scene or model file, or ``builtin:NAME``, instead of the graph's own; a list
  of them runs the job once per scene;
* ``set``: ``{"node.param": value}``, parameter overrides (a job's own are applied after the
  defaults', so they win);
* ``vary``: ``{"node.param": [v1, v2, ...]}``: run the job once per combination (the
  cartesian product, the first key varying slowest);
* ``outputs``: ``["node.port", ...]``, the outputs to compute (default: the graph's);
* ``out``: where to write them: a path for the first output, or ``{"node.port": path}``;
  ``.png`` (the output's picture) or ``.exr`` (linear float; an 8-bit output is written as
  the linear colour it was encoded from).  Without ``out`` the job only fills the cache.
* ``name`` (jobs only): the job's name in progress and errors (default: the graph's name,
  the scene's and the varied settings); names must be unique.

``name`` and ``out`` may hold placeholders: ``{name}``, ``{index}`` (from 0, over the
expanded jobs), ``{scene}`` (the scene file's stem, or the builtin's name) and
``{node.param}`` for any setting the job has.  Relative paths -- graphs, scenes, outputs --
are relative to the jobs file's folder.  Two jobs writing one file is an error.

The file is read strictly (:mod:`rendergraph.jsonfile`): an unknown key, a wrong type or a
duplicate key stops the whole batch before anything runs, naming the job and the key.  A
job whose graph file cannot be loaded is a failed job instead (:attr:`FileJob.error`): it
fails alone, with the rest of the batch running.
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .batch import Job
from .errors import RenderGraphError
from .graph import Graph, PortRef
from .jsonfile import parse_json
from .textfile import decode_text

__all__ = ["FORMAT", "VERSION", "FileJob", "JobFileError", "load_jobs", "parse_jobs"]

FORMAT = "rendergraph.batch"
VERSION = 1

_TOP_KEYS = ("format", "version", "defaults", "jobs")
_JOB_KEYS = ("name", "graph", "scene", "set", "vary", "outputs", "out")
_DEFAULT_KEYS = ("graph", "scene", "set", "outputs")
_OUT_SUFFIXES = (".png", ".exr")
_PLACEHOLDER = re.compile(r"\{([^{}]*)\}")


class JobFileError(RenderGraphError, ValueError):
    """A jobs file is malformed (the message names the job and the key)."""


@dataclass
class FileJob:
    """One expanded job of a jobs file.

    Attributes:
        job: the run (its ``label`` is the job's name).
        out: ``{"node.port": path}`` of the files to write (each output is requested).
        error: the job cannot run (its graph file failed to load): the error to report.
    """

    job: Job
    out: dict[str, Path] = field(default_factory=dict)
    error: RenderGraphError | None = None


def load_jobs(path: str | Path) -> list[FileJob]:
    """Read and expand a jobs file (see the module docstring).

    Raises:
        JobFileError: the file is not a valid jobs file.
        FileNotFoundError: (as :class:`JobFileError`) no such file.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise _FileMissing(f"no such jobs file: {p}", file=str(p),
                           hint="give the path of a JOBS.json (its format: docs/scale-out.md)") from None
    except IsADirectoryError:
        raise JobFileError("is a folder, not a jobs file", file=str(p)) from None
    return parse_jobs(decode_text(data, "jobs", str(p), JobFileError, suffix="json"), source=str(p),
                      base=p.resolve().parent)


class _FileMissing(JobFileError, FileNotFoundError):
    pass


def parse_jobs(text: str, *, source: str | None = None, base: str | Path | None = None) -> list[FileJob]:
    """Parse a jobs file's text; relative paths are taken from ``base`` (default: the current folder)."""
    root = Path(base) if base is not None else Path.cwd()
    data = parse_json(text, source=source, error=JobFileError)
    if not isinstance(data, dict):
        raise JobFileError(f"a jobs file holds a JSON object, got {_kind(data)}", file=source,
                           hint='write {"version": 1, "jobs": [...]}')
    _known(data, _TOP_KEYS, "the jobs file", source)
    if data.get("format", FORMAT) != FORMAT:
        raise JobFileError(f"'format' is {data['format']!r}, not {FORMAT!r}", file=source,
                           hint='is this a graph or scene file? jobs files say "format": "rendergraph.batch"')
    if "version" not in data:
        raise JobFileError("missing 'version'", file=source, hint=f'add "version": {VERSION}')
    if type(data["version"]) is not int or data["version"] != VERSION:
        raise JobFileError(f"jobs file version {data['version']!r} is not supported (this rendergraph reads "
                           f"version {VERSION})", file=source)
    defaults = data.get("defaults", {})
    if not isinstance(defaults, dict):
        raise JobFileError(f"'defaults' must be an object, got {_kind(defaults)}", file=source)
    _known(defaults, _DEFAULT_KEYS, "'defaults'", source)
    entries = data.get("jobs")
    if not isinstance(entries, list) or not entries:
        raise JobFileError("'jobs' must be a non-empty list of job objects" if "jobs" in data else "missing 'jobs'",
                           file=source, hint='e.g. "jobs": [{"graph": "builtin:deferred", "out": "teapot.png"}]')
    graphs: dict[str, Graph | RenderGraphError] = {}
    out: list[FileJob] = []
    for i, entry in enumerate(entries):
        where = f"jobs[{i}]"
        if not isinstance(entry, dict):
            raise JobFileError(f"{where} must be an object, got {_kind(entry)}", file=source)
        _known(entry, _JOB_KEYS, where, source)
        out.extend(_expand(entry, defaults, where, source, root, graphs, len(out)))
    _check_unique(out, source)
    return out


def _expand(entry: dict[str, Any], defaults: dict[str, Any], where: str, source: str | None, root: Path,
            graphs: dict[str, Graph | RenderGraphError], start: int) -> list[FileJob]:
    graph_name = entry.get("graph", defaults.get("graph"))
    if graph_name is None:
        raise JobFileError(f"{where} names no graph", file=source,
                           hint='add "graph": "builtin:deferred" (or a graph file) to the job or to "defaults"')
    _string(graph_name, f"{where}: 'graph'", source)
    scenes = entry.get("scene", defaults.get("scene"))
    scene_list: list[str | None]
    if scenes is None:
        scene_list = [None]
    elif isinstance(scenes, list):
        if not scenes:
            raise JobFileError(f"{where}: 'scene' is an empty list", file=source, hint="list at least one scene")
        scene_list = [_string(s, f"{where}: 'scene'", source) for s in scenes]
    else:
        scene_list = [_string(scenes, f"{where}: 'scene'", source)]
    sets = {**_settings(defaults.get("set", {}), "'defaults': 'set'", source),
            **_settings(entry.get("set", {}), f"{where}: 'set'", source)}
    vary = _vary(entry.get("vary", {}), where, source)
    outputs = entry.get("outputs", defaults.get("outputs"))
    if outputs is not None:
        if not isinstance(outputs, list) or not outputs or not all(isinstance(o, str) for o in outputs):
            raise JobFileError(f"{where}: 'outputs' must be a non-empty list of \"node.port\" strings", file=source)
        for o in outputs:
            PortRef.parse(o, file=source, what=f"{where} output")
    out_spec = entry.get("out")
    if out_spec is not None and not isinstance(out_spec, (str, dict)):
        raise JobFileError(f"{where}: 'out' must be a path, or an object of \"node.port\": path, got "
                           f"{_kind(out_spec)}", file=source)
    name_template = entry.get("name")
    if name_template is not None:
        _string(name_template, f"{where}: 'name'", source)

    graph = _graph(graph_name, root, graphs)
    jobs = []
    combos = list(itertools.product(*vary.values())) if vary else [()]
    for scene in scene_list:
        for combo in combos:
            index = start + len(jobs)
            values = {**sets, **dict(zip(vary, combo))}
            scene_label = _scene_label(scene)
            fields = {"index": str(index), "scene": scene_label, **{k: _text(v) for k, v in values.items()}}
            if name_template is not None:
                name = _fill(name_template, fields, f"{where}: 'name'", source)
            else:
                stem = graph_name.removeprefix("builtin:")
                stem = Path(stem).stem if not graph_name.startswith("builtin:") else stem
                parts = [stem] + ([scene_label] if scene is not None else []) + \
                        [f"{k}={_text(v)}" for k, v in zip(vary, combo)]
                name = " ".join(parts)
            fields["name"] = name
            overrides = tuple(f"{k}={json.dumps(v)}" for k, v in values.items())
            scene_arg = None if scene is None else (scene if scene.startswith("builtin:") else str(root / scene))
            fj = FileJob(Job(graph if isinstance(graph, Graph) else Graph(graph_name), scene=scene_arg,
                             overrides=overrides, outputs=tuple(outputs) if outputs is not None else None,
                             label=name))
            if isinstance(graph, RenderGraphError):
                fj.error = graph
            else:
                _outputs(fj, graph, out_spec, fields, where, source, root)
            jobs.append(fj)
    return jobs


def _outputs(fj: FileJob, graph: Graph, out_spec: str | dict[str, Any] | None, fields: dict[str, str],
             where: str, source: str | None, root: Path) -> None:
    """Fill ``fj.out`` (and request what it writes) from the job's ``out``."""
    requested = list(fj.job.outputs) if fj.job.outputs is not None else [str(r) for r in graph.outputs]
    if out_spec is None:
        return
    if isinstance(out_spec, str):
        if not requested:
            raise JobFileError(f"{where}: 'out' names one file, and the graph requests no output", file=source,
                               hint='add "outputs": ["node.port"]')
        items = {requested[0]: out_spec}
    else:
        items = out_spec
    extra: list[str] = []
    for ref, template in items.items():
        PortRef.parse(ref, file=source, what=f"{where} 'out' key")
        path = Path(_fill(_string(template, f"{where}: 'out' of '{ref}'", source), fields,
                          f"{where}: 'out'", source))
        if path.suffix.lower() not in _OUT_SUFFIXES:
            raise JobFileError(f"{where}: cannot write '{ref}' as {path.suffix or 'a file without a suffix'} "
                               f"({path})", file=source, hint="name it .png or .exr")
        if ref not in requested:
            extra.append(ref)
        fj.out[ref] = path if path.is_absolute() else root / path
    if extra:
        fj.job = dataclasses.replace(fj.job, outputs=tuple([*requested, *dict.fromkeys(extra)]))


def _graph(name: str, root: Path, graphs: dict[str, Graph | RenderGraphError]) -> Graph | RenderGraphError:
    """The graph ``name`` (loaded once however many jobs use it), or why it cannot be loaded."""
    key = name if name.startswith("builtin:") else str((root / name).resolve())
    if key not in graphs:
        try:
            graphs[key] = Graph.load(key)
        except RenderGraphError as exc:
            graphs[key] = exc
    return graphs[key]


def _settings(value: Any, where: str, source: str | None) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise JobFileError(f"{where} must be an object of \"node.param\": value, got {_kind(value)}", file=source,
                           hint='e.g. "set": {"ao.samples": 16}')
    for key in value:
        _param_name(key, where, source)
    return dict(value)


def _vary(value: Any, where: str, source: str | None) -> dict[str, list[Any]]:
    if not isinstance(value, dict):
        raise JobFileError(f"{where}: 'vary' must be an object of \"node.param\": [values], got {_kind(value)}",
                           file=source, hint='e.g. "vary": {"ao.samples": [4, 16, 64]}')
    for key, values in value.items():
        _param_name(key, f"{where}: 'vary'", source)
        if not isinstance(values, list) or not values:
            raise JobFileError(f"{where}: 'vary' of '{key}' must be a non-empty list of values, got "
                               f"{_kind(values)}", file=source, hint=f'e.g. "{key}": [1, 2, 4]')
    return dict(value)


def _param_name(key: str, where: str, source: str | None) -> None:
    node, dot, param = key.partition(".")
    if not dot or not node or not param:
        raise JobFileError(f"{where}: '{key}' is not \"node.param\"", file=source, hint='e.g. "ao.samples"')


def _fill(template: str, fields: Mapping[str, str], where: str, source: str | None) -> str:
    def sub(m: re.Match[str]) -> str:
        key = m.group(1)
        if key not in fields:
            close = difflib.get_close_matches(key, list(fields), n=1)
            raise JobFileError(f"{where}: no placeholder {{{key}}} for this job", file=source,
                               hint=f"did you mean {{{close[0]}}}?" if close else
                               f"it has {', '.join('{' + f + '}' for f in fields)}")
        return fields[key]

    return _PLACEHOLDER.sub(sub, template)


def _scene_label(scene: str | None) -> str:
    if scene is None:
        return ""
    return scene.removeprefix("builtin:") if scene.startswith("builtin:") else Path(scene).stem


def _text(value: Any) -> str:
    """A setting as it reads in a name or a path: strings bare, the rest as JSON."""
    return value if isinstance(value, str) else json.dumps(value, separators=(",", ":"))


def _string(value: Any, where: str, source: str | None) -> str:
    if not isinstance(value, str) or not value:
        raise JobFileError(f"{where} must be a non-empty string, got {_kind(value)}", file=source)
    return value


def _known(data: Mapping[str, Any], allowed: tuple[str, ...], where: str, source: str | None) -> None:
    for key in data:
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1)
            raise JobFileError(f"unknown key '{key}' in {where}", file=source,
                               hint=f"did you mean '{close[0]}'?" if close else f"allowed keys: {', '.join(allowed)}")


def _check_unique(jobs: list[FileJob], source: str | None) -> None:
    names: dict[str, int] = {}
    files: dict[Path, str] = {}
    for i, fj in enumerate(jobs):
        name = fj.job.label
        if name in names:
            raise JobFileError(f"two jobs are named '{name}' (jobs {names[name]} and {i} once expanded)", file=source,
                               hint='give them distinct "name"s, e.g. "name": "{scene} {ao.samples}"')
        names[name] = i
        for path in fj.out.values():
            if path in files:
                raise JobFileError(f"jobs '{files[path]}' and '{name}' both write {path}", file=source,
                                   hint="put a placeholder in 'out', e.g. \"out/{name}.png\"")
            files[path] = name


def _kind(value: Any) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean", type(None): "null",
            int: "a number", float: "a number"}.get(type(value), type(value).__name__)
