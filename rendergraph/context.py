"""What a pass may know about the run it is part of."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class RunContext:
    """Run-wide settings visible to every pass as ``self.context``.

    Attributes:
        graph_file: the graph's file, or ``None`` for graphs built in Python.
        graph_scene: the graph's own ``scene`` entry, or ``None``.
        scene_override: ``--scene`` (or ``Executor.run(scene=...)``): a path or
            ``builtin:NAME``, or a scene already loaded (a :data:`~rendergraph.buffers.SCENE`
            value, ``rendergraph.scene.Scene``); or ``None``.
        disk_cache: the run's :class:`~rendergraph.cache.DiskCache` (``--cache DIR``), or
            ``None``.  A pass that keeps derived data of its own on disk keeps it there (the
            scene pass: the binary copies of the mesh files it loads), verified and reported
            as the run's entries are.
    """

    graph_file: str | None = None
    graph_scene: str | None = None
    scene_override: str | Any | None = None
    disk_cache: Any = None

    def scene_for(self, node_path: str = "") -> str | Any | None:
        """The scene a ``scene`` node loads: the override, else its own ``path``, else the
        graph's ``scene``.  Paths from the graph are resolved against its folder; the
        override is taken as given (relative to the working directory), and a loaded scene
        is returned as it is."""
        if self.scene_override:
            return self.scene_override
        chosen = node_path or self.graph_scene
        if chosen and not chosen.startswith("builtin:"):
            return str(self.resolve_path(chosen))
        return chosen

    @property
    def base_dir(self) -> Path:
        """Directory that relative paths in graph parameters are resolved against."""
        return Path(self.graph_file).resolve().parent if self.graph_file else Path.cwd()

    def resolve_path(self, path: str) -> Path:
        """``path`` made absolute: relative paths are relative to the graph file's folder."""
        p = Path(path).expanduser()
        return p if p.is_absolute() else self.base_dir / p
