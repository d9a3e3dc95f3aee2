"""Scenes that ship with rendergraph and need no files: ``builtin:NAME``."""

from __future__ import annotations

import difflib
from collections.abc import Callable
from typing import Any

from rendergraph.errors import SceneError
from rendergraph.scene.model import Scene

__all__ = ["BUILTIN_PREFIX", "BUILTIN_SCENES", "builtin_scene"]

BUILTIN_PREFIX = "builtin:"


def _teapot(**options: Any) -> Scene:
    from rendergraph.scene.teapot import teapot_scene

    return teapot_scene(**options)


#: name -> factory(**options) -> Scene.
BUILTIN_SCENES: dict[str, Callable[..., Scene]] = {
    "teapot": _teapot,
}


def builtin_scene(name: str, **options: Any) -> Scene:
    """A built-in scene by name (with or without the ``builtin:`` prefix).

    Args:
        name: ``"teapot"``.
        options: passed to the factory, e.g. ``resolution=8`` (teapot patch subdivisions),
            ``width``/``height``.

    Raises:
        SceneError: no such built-in (the message suggests the nearest name).
    """
    key = name[len(BUILTIN_PREFIX):] if name.startswith(BUILTIN_PREFIX) else name
    if key not in BUILTIN_SCENES:
        close = difflib.get_close_matches(key, list(BUILTIN_SCENES), n=1, cutoff=0.5)
        raise SceneError(f"unknown built-in scene '{key}'",
                         hint=f"did you mean 'builtin:{close[0]}'?" if close else
                         f"built-in scenes: {', '.join(BUILTIN_PREFIX + k for k in BUILTIN_SCENES)}")
    return BUILTIN_SCENES[key](**options)
