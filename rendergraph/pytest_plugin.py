"""pytest plugin: the ``golden`` fixture and ``--rendergraph-update-golden``.

Installed with rendergraph (entry point ``pytest11``: ``rendergraph = "rendergraph.pytest_plugin"``),
so any project's pytest has it without a conftest::

    def test_my_pass(golden):
        out = run_node("my_pass", inputs={...})
        golden.check("my_pass", out, tolerance=Tolerance(atol=1e-4))

* ``golden.check(name, values, spec=None, *, tolerance=..., atol=..., rtol=..., max_fraction=...,
  mask=..., precision="half")`` compares ``values`` with the references stored as
  ``<golden dir>/<name>...`` (see :func:`rendergraph.testing.check_golden`).
* The golden directory is ``golden/`` next to the test file, or the ini option
  ``rendergraph_golden_dir`` (relative to the ini file) for one directory for the whole suite.
* ``pytest --rendergraph-update-golden`` writes the references instead of comparing; the
  terminal summary lists them.  Commit them with a message that says why they changed.
* A failing comparison (through the fixture or :func:`~rendergraph.testing.assert_buffers_close`)
  writes its got / expected / difference images into the test's temporary directory, unless
  ``$RENDERGRAPH_TEST_OUTPUT`` names another.
"""

from __future__ import annotations

import re
import tempfile
from pathlib import Path
from typing import Any

import pytest

from . import testing
from .testing import Tolerance

UPDATE_FLAG = "--rendergraph-update-golden"
INI_DIR = "rendergraph_golden_dir"

_written_key = pytest.StashKey[list[Path]]()
_claimed_key = pytest.StashKey[dict[Path, str]]()


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("rendergraph", "rendergraph golden images")
    group.addoption(UPDATE_FLAG, action="store_true", default=False,
                    help="write the golden references of the `golden` fixture instead of comparing with them")
    parser.addini(INI_DIR, default="",
                  help="directory of golden references, relative to the ini file (default: golden/ next to "
                       "each test file)")


def pytest_configure(config: pytest.Config) -> None:
    config.stash[_written_key] = []
    config.stash[_claimed_key] = {}


def pytest_runtest_setup(item: pytest.Item) -> None:
    def provider() -> Path:
        factory = getattr(item.config, "_tmp_path_factory", None)  # the one tmp_path uses
        name = re.sub(r"[\W]", "_", item.name)[:30]
        if factory is None:
            return Path(tempfile.mkdtemp(prefix=f"rendergraph-{name}-"))
        return factory.mktemp(f"rendergraph-{name}", numbered=True)

    testing._use_test_output(_once(provider))


def pytest_runtest_teardown(item: pytest.Item) -> None:
    testing._use_test_output(None)


def _once(make: Any) -> Any:
    made: list[Path] = []

    def get() -> Path:
        if not made:
            made.append(make())
        return made[0]

    return get


class Golden:
    """The ``golden`` fixture: compares a test's buffers with stored references.

    Attributes:
        directory: where this test's references live.
        update: whether this run writes references instead of comparing.
    """

    def __init__(self, directory: Path, update: bool, config: pytest.Config, nodeid: str) -> None:
        self.directory = directory
        self.update = update
        self._config = config
        self._nodeid = nodeid

    def check(self, name: str, values: Any, spec: Any = None, *, tolerance: Any = None, atol: float | None = None,
              rtol: float | None = None, max_fraction: float | None = None, mask: Any = None,
              precision: str = "half") -> list[Path]:
        """Compare ``values`` with the references named ``name`` (or write them with the flag).

        Args:
            name: the references' file stem inside :attr:`directory` (``"deferred"`` gives
                ``deferred.png`` or ``deferred.<port>.exr``); unique within the directory.
            values, spec, mask, precision: as :func:`rendergraph.testing.check_golden`.
            tolerance: a :class:`~rendergraph.testing.Tolerance`, a list of them, or a mapping
                from port to either; or give ``atol`` / ``rtol`` / ``max_fraction`` for one rule.

        Returns:
            The reference files compared or written.
        """
        if any(v is not None for v in (atol, rtol, max_fraction)):
            if tolerance is not None:
                raise TypeError("golden.check: give either tolerance= or atol=/rtol=/max_fraction=, not both")
            tolerance = Tolerance(atol=atol or 0.0, rtol=rtol or 0.0, max_fraction=max_fraction or 0.0)
        reference = self.directory / name
        claimed = self._config.stash[_claimed_key]
        for path in testing.golden_paths(reference, values, spec).values():
            owner = claimed.setdefault(path, self._nodeid)
            if owner != self._nodeid:
                raise ValueError(f"golden reference {path} is already used by {owner}; give each check its own name")
        paths = testing.check_golden(reference, values, spec, tolerance=tolerance, mask=mask, update=self.update,
                                     precision=precision)
        if self.update:
            self._config.stash[_written_key].extend(paths)
        return paths


@pytest.fixture
def golden(request: pytest.FixtureRequest) -> Golden:
    """Compare buffers with golden references (``pytest --rendergraph-update-golden`` rewrites them)."""
    config = request.config
    configured = config.getini(INI_DIR)
    if configured:
        base = config.inipath.parent if config.inipath is not None else config.rootpath
        directory = (base / configured).resolve()
    else:
        directory = Path(request.path).parent / "golden"
    return Golden(directory, bool(config.getoption(UPDATE_FLAG)), config, request.node.nodeid)


def pytest_terminal_summary(terminalreporter: Any, exitstatus: int, config: pytest.Config) -> None:
    written = config.stash.get(_written_key, [])
    if not config.getoption(UPDATE_FLAG):
        return
    terminalreporter.section("rendergraph golden references")
    if not written:
        terminalreporter.write_line("no golden reference was written (no test used the golden fixture)")
        return
    for path in written:
        terminalreporter.write_line(f"wrote {path}")
    terminalreporter.write_line(f"{len(written)} reference file(s) written; `git status` shows which changed. "
                                "Commit them with a message that says why.")
