"""The pass registry: built-ins by name (imported lazily) and plugins from entry points.

* Built-in passes are listed once, in :data:`BUILTIN_PASSES`, as ``name -> module``; a module
  is imported only when one of its passes is asked for (or when every pass is listed).
* A pass class registers itself with ``@register_pass("name")``.
* Third-party packages expose passes in the entry-point group ``rendergraph.passes``::

      [project.entry-points."rendergraph.passes"]
      sepia = "rendergraph_sepia:SepiaPass"

  The entry-point name is the pass name.  Plugins are loaded on first use of the registry.

A graph file can only *name* registered passes; nothing in a graph is ever imported or run
as code.
"""

from __future__ import annotations

import difflib
import importlib
import warnings
from collections.abc import Callable
from importlib import metadata
from typing import TypeVar

from .errors import RegistryError, UnknownPassError
from .passdef import Pass
from .warn import RenderGraphWarning

ENTRY_POINT_GROUP = "rendergraph.passes"

#: name -> module that defines it.  Keep sorted; one line per built-in pass.
BUILTIN_PASSES: dict[str, str] = {
    "blur": "rendergraph.passes.blur",
    "composite": "rendergraph.passes.composite",
    "constant": "rendergraph.passes.constant",
    "cryptomatte": "rendergraph.passes.cryptomatte",
    "depth_to_normal": "rendergraph.passes.depth_to_normal",
    "exr": "rendergraph.passes.exr_source",
    "gbuffer": "rendergraph.passes.gbuffer",
    "gtao": "rendergraph.passes.gtao",
    "halftone": "rendergraph.passes.halftone",
    "line_art": "rendergraph.passes.line_art",
    "outline": "rendergraph.passes.outline",
    "phong": "rendergraph.passes.phong",
    "raytraced_ao": "rendergraph.passes.raytraced_ao",
    "raytraced_shadow": "rendergraph.passes.raytraced_shadow",
    "resolve": "rendergraph.passes.resolve",
    "scene": "rendergraph.passes.scene",
    "shadow": "rendergraph.passes.shadow",
    "shadow_map": "rendergraph.passes.shadow_map",
    "ssao": "rendergraph.passes.ssao",
    "stack_visibility": "rendergraph.passes.stack",
    "tonemap": "rendergraph.passes.tonemap",
    "toon": "rendergraph.passes.toon",
    "wireframe": "rendergraph.passes.wireframe",
}

_registry: dict[str, type[Pass]] = {}
_plugins_loaded = False

P = TypeVar("P", bound=type[Pass])


def register_pass(name: str) -> Callable[[P], P]:
    """Class decorator: register ``cls`` under ``name``.

    Raises:
        RegistryError: another class already has that name (both are named).
    """
    if not name or not name.replace("_", "").isalnum() or not name[0].isalpha():
        raise RegistryError(f"pass name {name!r} must be an identifier-like word (letters, digits, _)")

    def decorate(cls: P) -> P:
        if not (isinstance(cls, type) and issubclass(cls, Pass)):
            raise RegistryError(f"@register_pass({name!r}) must decorate a Pass subclass, got {cls!r}")
        existing = _registry.get(name)
        if existing is not None and _qualname(existing) != _qualname(cls):
            raise RegistryError(
                f"pass name '{name}' is taken by {_qualname(existing)}; {_qualname(cls)} cannot register it too. "
                "Rename one of them (third-party passes are best prefixed with their package name)"
            )
        cls.name = name
        _registry[name] = cls
        return cls

    return decorate


def unregister_pass(name: str) -> None:
    """Remove a pass (for tests and interactive redefinition)."""
    _registry.pop(name, None)


def _qualname(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def _load_builtin(name: str) -> None:
    module = BUILTIN_PASSES.get(name)
    if module is not None and name not in _registry:
        importlib.import_module(module)
        if name not in _registry:
            raise RegistryError(f"built-in module {module} does not register pass '{name}'")


class PluginWarning(RenderGraphWarning):
    """A plugin from the entry-point group could not be loaded; it is skipped, the rest work."""


def load_plugins(*, force: bool = False) -> None:
    """Load passes from the ``rendergraph.passes`` entry-point group (once)."""
    global _plugins_loaded
    if _plugins_loaded and not force:
        return
    _plugins_loaded = True
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in _registry and not force:
            continue
        try:
            obj = ep.load()
        except Exception as exc:  # noqa: BLE001 - a broken plugin must not break the rest
            warnings.warn(
                f"rendergraph plugin '{ep.name}' ({ep.value}) failed to import: {exc}; it is skipped",
                PluginWarning, stacklevel=2,
            )
            continue
        if not (isinstance(obj, type) and issubclass(obj, Pass)):
            warnings.warn(f"rendergraph plugin '{ep.name}' ({ep.value}) is not a Pass subclass; it is skipped",
                          PluginWarning, stacklevel=2)
            continue
        if obj.name and obj.name != ep.name:
            raise RegistryError(
                f"entry point '{ep.name}' ({ep.value}) points at a class registered as '{obj.name}'; "
                "make the entry-point name and the @register_pass name agree"
            )
        register_pass(ep.name)(obj)


def get_pass(name: str) -> type[Pass]:
    """The pass class registered as ``name``.

    Raises:
        UnknownPassError: with the closest registered names as a did-you-mean.
    """
    if name in _registry:
        return _registry[name]
    if name in BUILTIN_PASSES:
        _load_builtin(name)
        return _registry[name]
    load_plugins()
    if name in _registry:
        return _registry[name]
    known = available_names()
    close = difflib.get_close_matches(name, known, n=3, cutoff=0.5)
    hint = f"did you mean {' or '.join(repr(c) for c in close)}?" if close else "run `rendergraph passes` to list them"
    raise UnknownPassError(f"unknown pass '{name}'", hint=hint, pass_name=None, unknown=name)


def registered_pass(name: str) -> type[Pass] | None:
    """The class registered as ``name`` right now, or ``None`` (no loading, no did-you-mean)."""
    return _registry.get(name)


def available_names() -> list[str]:
    """Every pass name: built-ins, plugins and anything registered at run time, sorted."""
    load_plugins()
    return sorted(set(BUILTIN_PASSES) | set(_registry))


def all_passes() -> dict[str, type[Pass]]:
    """Import and return every registered pass, sorted by name."""
    for name in BUILTIN_PASSES:
        _load_builtin(name)
    load_plugins()
    return dict(sorted(_registry.items()))
