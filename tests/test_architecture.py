"""The layout's rules, checked from the import statements of every module in the package.

Layers, bottom to top: the framework (``rendergraph/*.py``), the render math
(``rendergraph/render/``), scenes (``rendergraph/scene/``), passes (``rendergraph/passes/``)
and the command-line tools (``rendergraph/cli/``).  A module may import its own layer and the
layers below it; a pass never imports another pass; the import graph has no cycles; and
nothing imports a rendergraph module from inside a function to dodge one.  See
docs/architecture.md.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

PKG = Path(__file__).resolve().parent.parent / "rendergraph"

LAYERS = {"framework": 0, "render": 1, "scene": 2, "passes": 3, "cli": 4}

# Function-level imports of rendergraph modules that are there on purpose (not to dodge a
# cycle), each with its reason.
ALLOWED_LOCAL = {
    # The CLI imports each command's machinery only when that command runs, so
    # `rendergraph --help` and `rendergraph passes` start fast.
    ("cli", "*"),
}


def _modules() -> dict[str, Path]:
    out = {}
    for path in PKG.rglob("*.py"):
        rel = path.relative_to(PKG.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def layer(module: str) -> str:
    if module == "rendergraph.__main__":
        return "cli"  # `python -m rendergraph` is the command line
    parts = module.split(".")
    if len(parts) >= 2 and parts[1] in LAYERS and parts[1] != "framework" and (
            f"rendergraph.{parts[1]}" in MODULES and MODULES[f"rendergraph.{parts[1]}"].name == "__init__.py"):
        return parts[1]
    return "framework"


def _type_checking_block(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)


def imports(module: str) -> list[tuple[str, bool, bool]]:
    """``(imported module, at function level, under TYPE_CHECKING)`` for each rendergraph import."""
    path = MODULES[module]
    tree = ast.parse(path.read_text())
    is_pkg = path.name == "__init__.py"
    found = []

    def visit(body, local, typing_only):
        for node in body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                visit(node.body, True, typing_only)
                continue
            if isinstance(node, ast.ClassDef):
                visit(node.body, local, typing_only)
                continue
            if _type_checking_block(node):
                visit(node.body, local, True)
                visit(node.orelse, local, typing_only)
                continue
            for field in ("body", "orelse", "finalbody", "handlers"):
                inner = getattr(node, field, None)
                if inner and not isinstance(node, (ast.FunctionDef, ast.ClassDef)):
                    visit(inner, local, typing_only)
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = module.split(".") if is_pkg else module.split(".")[:-1]
                    base = base[: len(base) - (node.level - 1)]
                    name = ".".join(base + ([node.module] if node.module else []))
                else:
                    name = node.module or ""
                subs = [f"{name}.{a.name}" for a in node.names]
                # ``from pkg import sub`` depends on ``sub``; on ``pkg`` itself only when it
                # imports a name defined there.
                names = subs if all(s in MODULES for s in subs) else [name] + subs
            for n in names:
                if n in MODULES and n != module:
                    found.append((n, local, typing_only))

    visit(tree.body, False, False)
    return found


def test_layers_import_only_downwards():
    bad = []
    for mod in MODULES:
        for target, _, typing_only in imports(mod):
            if typing_only:
                continue  # annotations only: no run-time dependency
            if LAYERS[layer(target)] > LAYERS[layer(mod)]:
                bad.append(f"{mod} ({layer(mod)}) imports {target} ({layer(target)})")
    assert not bad, "\n".join(bad)


def test_no_pass_imports_another_pass():
    bad = [f"{mod} imports {t}" for mod in MODULES if layer(mod) == "passes"
           for t, _, _ in imports(mod) if layer(t) == "passes" and t != "rendergraph.passes"]
    assert not bad, "\n".join(bad)


def test_no_import_cycles():
    g = nx.DiGraph()
    for mod in MODULES:
        for target, _, typing_only in imports(mod):
            if not typing_only and target != mod:
                g.add_edge(mod, target)
    cycles = list(nx.simple_cycles(g))
    assert not cycles, "\n".join(" -> ".join(c + [c[0]]) for c in cycles)


def test_no_function_level_imports_of_rendergraph():
    bad = []
    for mod in MODULES:
        if (layer(mod), "*") in ALLOWED_LOCAL:
            continue
        for target, local, typing_only in imports(mod):
            if local and not typing_only:
                bad.append(f"{mod} imports {target} inside a function")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("module", sorted(m for m in MODULES if layer(m) == "framework"))
def test_framework_knows_nothing_of_rendering(module):
    targets = {t for t, _, _ in imports(module)}
    assert not {t for t in targets if layer(t) != "framework"}, module


def test_no_assert_inside_numba_kernels():
    """pytest rewrites ``assert`` in every module of a distribution that registers a pytest
    plugin (ours does), so an ``assert`` inside an ``@njit`` kernel would stop it compiling
    under pytest on an installed package. Kernels report bad input through their callers."""
    bad = []
    for mod, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef) and any("njit" in ast.unparse(d) for d in node.decorator_list):
                if any(isinstance(n, ast.Assert) for n in ast.walk(node)):
                    bad.append(f"{mod}.{node.name}")
    assert not bad, bad
