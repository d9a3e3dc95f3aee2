"""Registry of resource types (non-image values passed between passes), by name."""

from __future__ import annotations

from .buffers import ResourceSpec

_resources: dict[str, ResourceSpec] = {}


def register_resource(spec: ResourceSpec) -> ResourceSpec:
    """Make a resource kind known, so dumps and caches can restore it by name."""
    _resources[spec.name] = spec
    return spec


def known_resources() -> dict[str, ResourceSpec]:
    return dict(_resources)
