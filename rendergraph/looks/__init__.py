"""The shipped graphs ("looks"), installed with the package: ``builtin:NAME`` from anywhere.

Each ``*.json`` file in this folder is a graph (``docs/graph-format.md``) whose name is its file
stem: ``builtin:deferred`` is ``deferred.json``.  :meth:`rendergraph.Graph.load` resolves the
``builtin:`` prefix through :func:`look_path`, so ``rendergraph run builtin:deferred``,
``rendergraph render model.glb --look toon`` and ``Graph.load("builtin:phong")`` work outside
the checkout as well as in it.  A look whose scene is a file (``textured``) keeps it in
``scenes/`` here, so it is installed too.

In the checkout, ``graphs/`` is a symbolic link to this folder: the files live once, where a
wheel picks them up as package data, and the README, the tests and the docs keep their
``graphs/phong.json`` paths.

Only the standard library and the framework's errors are imported: the framework's graph
loader uses this module.
"""

from __future__ import annotations

import difflib
import json
import re
from dataclasses import dataclass
from pathlib import Path

from rendergraph.errors import GraphError

__all__ = ["BUILTIN_PREFIX", "LOOKS_DIR", "Look", "LookNotFound", "is_builtin", "look_path", "looks"]

#: The prefix that names a shipped graph (as ``builtin:teapot`` names a built-in scene).
BUILTIN_PREFIX = "builtin:"

#: Where the shipped graphs are (inside the installed package).
LOOKS_DIR = Path(__file__).resolve().parent


class LookNotFound(GraphError, FileNotFoundError):
    """``builtin:NAME`` names no shipped graph."""


@dataclass(frozen=True)
class Look:
    """One shipped graph.

    Attributes:
        name: the file stem (``builtin:<name>``).
        path: the installed file.
        description: the graph's ``description`` (free text).
        outputs: the outputs it requests, ``"node.port"``.
    """

    name: str
    path: Path
    description: str
    outputs: tuple[str, ...]

    @property
    def summary(self) -> str:
        """The description's first sentence, on one line (a full stop followed by a capital
        ends it, so ``Fig. 4.2`` does not)."""
        text = " ".join(self.description.split())
        m = re.search(r"\.\s+(?=[A-Z])", text)
        return text if m is None else text[:m.start() + 1]


def is_builtin(name: str | Path) -> bool:
    """Whether ``name`` is written ``builtin:NAME``."""
    return isinstance(name, str) and name.startswith(BUILTIN_PREFIX)


def _names() -> list[str]:
    return sorted(p.stem for p in LOOKS_DIR.glob("*.json"))


def look_path(name: str) -> Path:
    """The file of shipped graph ``name`` (with or without the ``builtin:`` prefix).

    Raises:
        LookNotFound: no such graph; the message names the nearest one and lists them all.
    """
    key = name[len(BUILTIN_PREFIX):] if name.startswith(BUILTIN_PREFIX) else name
    path = LOOKS_DIR / f"{key}.json"
    if key and "/" not in key and "\\" not in key and path.is_file():
        return path
    names = _names()
    close = difflib.get_close_matches(key, names, n=1, cutoff=0.5)
    raise LookNotFound(f"no shipped graph named '{key}'", file=f"{BUILTIN_PREFIX}{key}",
                       hint=(f"did you mean '{BUILTIN_PREFIX}{close[0]}'? " if close else "")
                       + f"the shipped graphs are {', '.join(names)} (`rendergraph looks` describes them)")


def looks() -> list[Look]:
    """Every shipped graph, by name."""
    out = []
    for name in _names():
        path = LOOKS_DIR / f"{name}.json"
        data = json.loads(path.read_text(encoding="utf-8"))
        out.append(Look(name, path, str(data.get("description", "")), tuple(data.get("outputs", ()))))
    return out
