"""What a pass may know about the run it is part of."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class RunContext:
    """Run-wide settings visible to every pass as ``self.context``.

    Attributes:
        graph_file: the graph's file, or ``None`` for graphs built in Python.
        scene: the scene to render (``--scene`` or the graph's ``scene``), or ``None``.
    """

    graph_file: str | None = None
    scene: str | None = None

    @property
    def base_dir(self) -> Path:
        """Directory that relative paths in graph parameters are resolved against."""
        return Path(self.graph_file).resolve().parent if self.graph_file else Path.cwd()

    def resolve_path(self, path: str) -> Path:
        """``path`` made absolute: relative paths are relative to the graph file's folder."""
        p = Path(path).expanduser()
        return p if p.is_absolute() else self.base_dir / p
