"""Code versions that follow imports: what a pass's cache keys say about the code that made them.

A pass's outputs depend on its own module and on every helper that module uses.  Rather than
trust a hand-kept list of helpers, :func:`module_version` reads the import statements of the
pass's module (statically, without importing anything), follows every import that stays inside the same
top-level package family -- ``rendergraph`` itself plus the pass's own package, for plugins --
transitively, and hashes the source of every module it reaches.  Edit any helper a pass
imports, directly or through another module, and that pass's key changes; passes that never
import it keep theirs.

Every import statement counts wherever it stands (module level, inside a function, under
``if TYPE_CHECKING:``): a pass that names a type reads that type's attributes, so counting
too much is safe and counting too little is a stale cache.
"""

from __future__ import annotations

import hashlib
import importlib.util
import re
import sys
from functools import lru_cache
from pathlib import Path

__all__ = ["closure_files", "module_closure", "module_version"]

FRAMEWORK_PACKAGE = "rendergraph"


@lru_cache(maxsize=None)
def _package_root(top: str) -> Path | None:
    """The directory of top-level package ``top`` (importing only that package)."""
    try:
        spec = importlib.util.find_spec(top)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations)))


@lru_cache(maxsize=None)
def _source_path(module: str) -> Path | None:
    """The ``.py`` file of ``module``, found on disk without importing it (``None`` when it
    is no module: ``from pkg import name`` also names functions and classes)."""
    top, _, rest = module.partition(".")
    root = _package_root(top)
    if root is None:
        if rest:
            return None
        try:
            spec = importlib.util.find_spec(top)
        except ValueError:  # imported without a spec: ``__main__``, a notebook, exec'd code
            origin = getattr(sys.modules.get(top), "__file__", None)
        else:
            origin = spec.origin if spec is not None else None
        return Path(origin) if origin and origin.endswith(".py") else None
    base = root.joinpath(*rest.split(".")) if rest else root
    for candidate in (base / "__init__.py", base.with_suffix(".py")):
        if candidate.is_file():
            return candidate
    return None


def _is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def _resolve(module: str, is_package: bool, level: int, name: str | None) -> str:
    """The absolute name of ``from <level dots><name> import ...`` written in ``module``."""
    if level == 0:
        return name or ""
    parts = module.split(".") if is_package else module.split(".")[:-1]
    parts = parts[: len(parts) - (level - 1)]
    return ".".join(parts + ([name] if name else []))


# Import statements, found by pattern rather than by parsing (parsing every module a pass
# reaches costs ~3 ms each; this is ~50x faster).  A match inside a string only adds a module
# to the closure, which errs on the safe side.
_FROM = re.compile(r"^[ \t]*from[ \t]+(\.*[\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n;]*(?:\\\n[^\n;]*)*)", re.M)
_IMPORT = re.compile(r"^[ \t]*import[ \t]+([^\n;]*(?:\\\n[^\n;]*)*)", re.M)
_COMMENT = re.compile(r"#[^\n]*")


def _names(text: str) -> list[str]:
    """``a, b as c, (d,\n e)`` -> ``["a", "b", "d", "e"]``."""
    text = _COMMENT.sub("", text).replace("\\\n", " ").strip().strip("()")
    return [item.split()[0] for item in text.split(",") if item.strip()]


@lru_cache(maxsize=None)
def _imports(module: str) -> frozenset[str]:
    """Absolute names of every module ``module``'s source imports (possibly not existing)."""
    path = _source_path(module)
    assert path is not None
    source = path.read_text(encoding="utf-8", errors="replace")
    found: set[str] = set()
    pkg = _is_package(path)
    for m in _IMPORT.finditer(source):
        found.update(_names(m.group(1)))
    for m in _FROM.finditer(source):
        dots = len(m.group(1)) - len(m.group(1).lstrip("."))
        base = _resolve(module, pkg, dots, m.group(1)[dots:] or None)
        if not base:
            continue
        found.add(base)
        # ``from pkg import sub`` imports a submodule when ``sub`` is one.
        found.update(f"{base}.{name}" for name in _names(m.group(2)) if name != "*")
    return frozenset(found)


@lru_cache(maxsize=None)
def module_closure(module: str) -> tuple[str, ...]:
    """``module`` and every module of its package family it imports, transitively, sorted.

    The family is :data:`FRAMEWORK_PACKAGE` plus ``module``'s own top-level package.
    """
    family = {FRAMEWORK_PACKAGE, module.split(".")[0]}
    seen: set[str] = set()
    stack = [module]
    while stack:
        name = stack.pop()
        if name in seen or name.split(".")[0] not in family:
            continue
        path = _source_path(name)
        if path is None:
            continue
        seen.add(name)
        stack.extend(_imports(name) - seen)
    return tuple(sorted(seen))


def closure_files(module: str) -> list[Path]:
    """The source files :func:`module_version` hashes for ``module``."""
    return [p for p in (_source_path(name) for name in module_closure(module)) if p is not None]


def module_version(module: str) -> str | None:
    """A 16-hex-digit hash of the source of :func:`module_closure` (``None`` if ``module``
    has no source file, e.g. a class defined in a REPL or a notebook cell)."""
    closure = module_closure(module)
    if not closure:
        return None
    h = hashlib.sha256()
    for name in closure:
        path = _source_path(name)
        assert path is not None
        h.update(name.encode())
        h.update(b"\0")
        h.update(hashlib.sha256(path.read_bytes()).digest())
    return h.hexdigest()[:16]


def clear() -> None:
    """Forget what was read (for tests that edit sources in place)."""
    _package_root.cache_clear()
    _source_path.cache_clear()
    _imports.cache_clear()
    module_closure.cache_clear()
