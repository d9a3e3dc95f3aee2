"""Warnings: one RenderGraphWarning base; the CLI prints each once, on one line, and -q silences them."""

from __future__ import annotations

import importlib
import inspect
import io
import pkgutil
import warnings
from pathlib import Path

import pytest

import rendergraph
from rendergraph.warn import RenderGraphWarning, WarningPrinter, is_ours

from .conftest import run_cli
from .corpus import TRI_OBJ

#: Warning classes that cannot derive from RenderGraphWarning yet, and why (still shown as ours).
NOT_YET: dict[str, str] = {}


def _warning_classes() -> list[type[Warning]]:
    found = {}
    for info in pkgutil.walk_packages(rendergraph.__path__, "rendergraph."):
        if info.name.endswith("__main__"):
            continue
        module = importlib.import_module(info.name)
        for _, obj in inspect.getmembers(module, inspect.isclass):
            if issubclass(obj, Warning) and obj.__module__.startswith("rendergraph"):
                found[f"{obj.__module__}.{obj.__qualname__}"] = obj
    return [found[k] for k in sorted(found)]


@pytest.mark.parametrize("cls", _warning_classes(), ids=lambda c: c.__qualname__)
def test_every_warning_class_is_a_rendergraph_warning(cls: type[Warning]) -> None:
    name = f"{cls.__module__}.{cls.__qualname__}"
    assert is_ours(cls)
    if name in NOT_YET:
        assert not issubclass(cls, RenderGraphWarning), f"{name} is one now: drop it from NOT_YET"
    else:
        assert issubclass(cls, RenderGraphWarning), f"{name} must derive from rendergraph.warn.RenderGraphWarning"


def _repaired_scene(folder: Path) -> Path:
    path = folder / "deg.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nf 1 2 3\nf 1 2 4\n")
    return path


def test_a_repair_is_one_line_without_a_source_line(tmp_path: Path, tiny_graph: Path) -> None:
    out = run_cli("run", tiny_graph, "--scene", _repaired_scene(tmp_path), "-o", tmp_path / "o.png")
    assert out.rc == 0, out.stderr
    assert out.warning_lines == [f"rendergraph: warning: {tmp_path / 'deg.obj'}: mesh 'deg': dropped 1 zero-area "
                                 "triangles"]
    assert ".py:" not in out.stderr and "warnings.warn" not in out.stderr  # no internal source line


def test_each_command_in_one_process_shows_its_warnings() -> None:
    # Python's default filter shows a message once per code location per process; the CLI's
    # printer shows it once per command, so a second command in one process sees it again.
    shown = []
    for _ in range(2):
        stream = io.StringIO()
        with WarningPrinter(stream):
            warnings.warn("a.obj: mesh 'a': dropped 1 zero-area triangles", RenderGraphWarning)
        shown.append(stream.getvalue())
    assert shown == ["rendergraph: warning: a.obj: mesh 'a': dropped 1 zero-area triangles\n"] * 2


def test_quiet_silences_warnings(tmp_path: Path, tiny_graph: Path) -> None:
    out = run_cli("run", tiny_graph, "--scene", _repaired_scene(tmp_path), "-o", tmp_path / "o.png", "-q")
    assert out.rc == 0 and out.stderr == "", out.stderr


def test_a_file_with_many_repaired_parts_warns_once(tmp_path: Path, tiny_graph: Path) -> None:
    obj = tmp_path / "parts.obj"
    body = "".join(f"g p{k}\nv {k} 0 0\nv {k + 1} 0 0\nv {k} 1 0\nv {k + 2} 0 0\nf -4 -3 -2\nf -4 -3 -1\n"
                   for k in range(5))
    obj.write_text(body)
    out = run_cli("run", tiny_graph, "--scene", obj, "-o", tmp_path / "o.png")
    assert out.rc == 0, out.stderr
    assert len(out.warning_lines) == 1, out.stderr


def test_the_same_message_is_printed_once() -> None:
    stream = io.StringIO()
    with WarningPrinter(stream) as printer:
        for _ in range(3):
            warnings.warn("a.obj: mesh 'a': dropped 1 zero-area triangles", RenderGraphWarning)
        printer.note("a.obj: mesh 'a': dropped 1 zero-area triangles")  # e.g. also in a run's event list
        warnings.warn("b.obj: mesh 'b': dropped 2 zero-area triangles", RenderGraphWarning)
    assert stream.getvalue().splitlines() == [
        "rendergraph: warning: a.obj: mesh 'a': dropped 1 zero-area triangles",
        "rendergraph: warning: b.obj: mesh 'b': dropped 2 zero-area triangles"]


def test_multi_line_messages_are_folded_onto_one_line() -> None:
    stream = io.StringIO()
    with WarningPrinter(stream):
        warnings.warn("first\n   second", RenderGraphWarning)
    assert stream.getvalue() == "rendergraph: warning: first second\n"


def test_other_libraries_warnings_keep_pythons_format(recwarn: pytest.WarningsRecorder) -> None:
    stream = io.StringIO()
    with WarningPrinter(stream, quiet=True):
        warnings.warn("not ours", FutureWarning)
    assert stream.getvalue() == ""
    assert [str(w.message) for w in recwarn] == ["not ours"]  # went on to the previous handler


def test_printer_restores_pythons_handler() -> None:
    before = warnings.showwarning
    with WarningPrinter(io.StringIO()):
        assert warnings.showwarning is not before
    assert warnings.showwarning is before


def test_usemtl_warning_names_file_line_and_material(tmp_path: Path, tiny_graph: Path) -> None:
    obj = tmp_path / "grey.obj"
    obj.write_text("usemtl shiny_red\n" + TRI_OBJ + "usemtl shiny_red\nf 1 3 2\n")
    out = run_cli("run", tiny_graph, "--scene", obj, "-o", tmp_path / "o.png")
    assert out.rc == 0, out.stderr
    assert len(out.warning_lines) == 1, out.stderr
    assert f"{obj}: usemtl 'shiny_red' (line 1) names no material" in out.warning_lines[0]
