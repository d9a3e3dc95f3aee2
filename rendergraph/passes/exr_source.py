"""``exr``: feed a recorded EXR dump into a graph, so any node can run on recorded inputs."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any, ClassVar

from ..context import RunContext
from ..dump import read_dump
from ..errors import ExrError
from ..exr import exr_frame
from ..fileerrors import cause
from ..passdef import Output, Pass, param
from ..registry import register_pass
from ..resources import known_resources


def _resources() -> dict[str, Any]:
    return known_resources()


@register_pass("exr")
class ExrSourcePass(Pass):
    """Load a dumped node and output its buffers: ``--dump DIR`` writes ``DIR/<node>.exr``;
    ``--dump-file run.exr`` writes every node into one multi-layer file, of which ``node``
    picks one.

    The outputs are the ports recorded in the file, with their exact types (ids and sRGB
    bytes exactly, float32 bit for bit, half-stored buffers within half's rounding), so a
    graph wires ``"depth": "rec.depth"`` just as it would wire the original node.  Files
    from other tools are read generically: top-level ``R, G, B`` is the port ``color``
    (see :func:`rendergraph.dump.read_dump`).
    """

    dynamic_outputs: ClassVar[bool] = True
    is_source: ClassVar[bool] = True

    @dataclass(frozen=True)
    class Params:
        path: str = param("", doc="the EXR file; relative paths are relative to the graph file")
        node: str = param("", doc="the node to read from a multi-layer --dump-file (empty: its only node)")

    @classmethod
    def _path(cls, params: Any, context: RunContext | None) -> Any:
        if not params.path:
            raise ExrError("parameter 'path' is empty", param="path", hint='set "params": {"path": "dump/gb.exr"}')
        return (context or RunContext()).resolve_path(params.path)

    @classmethod
    def resolve_outputs(cls, params: Any, context: Any) -> dict[str, Output]:
        specs, _, _ = read_dump(cls._path(params, context), _resources(), node=params.node or None)
        outs = {}
        for port, spec in specs.items():
            o = Output(spec, doc="recorded")
            o.name = port
            outs[port] = o
        return outs

    def output_frames(self, frames: Any) -> dict[str, Any]:
        # The file's largest part (read when the outputs were resolved: its header only here).
        shape = exr_frame(self._path(self.params, self.context))
        return {port: shape for port in self.demanded}

    def cache_token(self) -> str:
        path = self._path(self.params, self.context)
        try:
            return hashlib.sha256(path.read_bytes()).hexdigest()
        except OSError as exc:  # it was read a moment ago to resolve the outputs: changed since
            raise ExrError(f"cannot read the file: {cause(exc, path)}", file=str(path), param="path") from None

    def files_read(self) -> list[str]:
        return [str(self._path(self.params, self.context))]

    def run(self) -> dict[str, Any]:
        _, values, _ = read_dump(self._path(self.params, self.context), _resources(), node=self.params.node or None)
        return {port: v for port, v in values.items() if port in self.demanded}
