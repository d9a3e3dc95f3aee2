"""Registry of resource types (non-image values passed between passes), by name.

Built-in resource kinds are listed in :data:`BUILTIN_RESOURCES` and imported on first look-up,
so reading a dump (or a cache entry) that holds, say, a shadow map works in a fresh process
before any pass module has been imported.
"""

from __future__ import annotations

import importlib

from .buffers import ResourceSpec

#: resource name -> module that registers it.
BUILTIN_RESOURCES: dict[str, str] = {
    "scene": "rendergraph.passes.scene",
    "shadow_map": "rendergraph.render.shadow_map",
}

_resources: dict[str, ResourceSpec] = {}


def register_resource(spec: ResourceSpec) -> ResourceSpec:
    """Make a resource kind known, so dumps and caches can restore it by name."""
    _resources[spec.name] = spec
    return spec


def known_resources() -> dict[str, ResourceSpec]:
    """Every resource kind: the built-ins (imported now if need be) and any registered by plugins."""
    for name, module in BUILTIN_RESOURCES.items():
        if name not in _resources:
            importlib.import_module(module)
    return dict(_resources)
