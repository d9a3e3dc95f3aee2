"""Registry of resource types (non-image values passed between passes), by name.

Dumps and cache entries name the resource they hold; this table turns the name back into its
:class:`~rendergraph.buffers.ResourceSpec`.  The built-in kinds are declared in
:mod:`rendergraph.buffers` (their classes are imported only when a value is checked or
restored); plugins add theirs with :func:`register_resource`.
"""

from __future__ import annotations

from .buffers import CRYPTOMATTE, SCENE, SHADOW_MAP, ResourceSpec

_resources: dict[str, ResourceSpec] = {SCENE.name: SCENE, SHADOW_MAP.name: SHADOW_MAP,
                                       CRYPTOMATTE.name: CRYPTOMATTE}


def register_resource(spec: ResourceSpec) -> ResourceSpec:
    """Make a resource kind known, so dumps and caches can restore it by name."""
    _resources[spec.name] = spec
    return spec


def known_resources() -> dict[str, ResourceSpec]:
    """Every resource kind: the built-ins and any registered by plugins."""
    return dict(_resources)
