"""rendergraph's pytest plugin: installed with the package, seen by any project's pytest.

The projects here are built by pytester in temporary directories with no conftest, so the
``golden`` fixture and ``--rendergraph-update-golden`` can only come from the ``pytest11``
entry point of the installed rendergraph.
"""

from __future__ import annotations

import importlib.metadata
import re
from pathlib import Path

import pytest

USER_TEST = """
import numpy as np
from rendergraph.buffers import AO
from rendergraph.testing import run_node

VALUE = {value}

def test_ao_node(golden):
    out = run_node("constant", params={{"width": 6, "height": 4, "fill": VALUE}})
    golden.check("constant", out, atol=1e-3)

def test_one_array(golden):
    golden.check("array", np.full((3, 3, 1), VALUE, np.float32), AO, atol=1e-3)
"""


def test_the_plugin_is_an_installed_pytest11_entry_point():
    found = [ep for ep in importlib.metadata.entry_points(group="pytest11") if ep.name == "rendergraph"]
    assert [ep.value for ep in found] == ["rendergraph.pytest_plugin"], (
        "rendergraph is not installed with its pytest plugin: pip install -e '.[test]'")
    assert found[0].load().__name__ == "rendergraph.pytest_plugin"


def test_a_fresh_pytest_process_has_the_fixture_and_the_flag(pytester):
    """No conftest: a plain project's pytest finds the plugin through the installed package."""
    pytester.makepyfile(test_user=USER_TEST.format(value=0.25))
    assert not list(pytester.path.glob("conftest.py"))
    first = pytester.runpytest_subprocess("--rendergraph-update-golden")
    first.assert_outcomes(passed=2)
    first.stdout.fnmatch_lines(["*rendergraph golden references*", "wrote *golden*constant.value.exr",
                                "*2 reference file(s) written*says why*"])
    golden = pytester.path / "golden"
    assert sorted(p.name for p in golden.iterdir()) == ["array.exr", "constant.value.exr"]
    pytester.runpytest_subprocess().assert_outcomes(passed=2)


def test_a_changed_output_fails_with_images(pytester):
    pytester.makepyfile(test_user=USER_TEST.format(value=0.25))
    pytester.runpytest("--rendergraph-update-golden").assert_outcomes(passed=2)
    pytester.makepyfile(test_user=USER_TEST.format(value=0.5))
    result = pytester.runpytest()
    result.assert_outcomes(failed=2)
    text = result.stdout.str()
    assert "golden comparison failed" in text and "24 of 24 pixels differ" in text
    assert "pytest --rendergraph-update-golden" in text and "say why in the commit" in text
    images = re.findall(r"(\S+constant\.value\.diff\.png)", text)
    assert images and Path(images[0]).exists()
    # into the failing test's own directory under pytest's --basetemp (pytester sets one)
    folder = Path(images[0]).parent
    assert folder.parent == pytester.path.parent / "basetemp" and folder.name.startswith("rendergraph-test_ao_node")


def test_a_missing_reference_fails_and_names_the_command(pytester):
    pytester.makepyfile(test_user=USER_TEST.format(value=0.25))
    result = pytester.runpytest()
    result.assert_outcomes(failed=2)
    result.stdout.fnmatch_lines(["*no golden reference; create it with pytest --rendergraph-update-golden*"])


def test_the_golden_directory_is_configurable(pytester):
    pytester.makeini("[pytest]\nrendergraph_golden_dir = refs/images\n")
    sub = pytester.mkpydir("pkg")
    (sub / "test_user.py").write_text(USER_TEST.format(value=0.25))
    pytester.runpytest("--rendergraph-update-golden").assert_outcomes(passed=2)
    assert (pytester.path / "refs" / "images" / "array.exr").exists()
    assert not (sub / "golden").exists()
    pytester.runpytest().assert_outcomes(passed=2)


def test_two_tests_cannot_share_a_reference(pytester):
    pytester.makepyfile(test_user="""
import numpy as np
from rendergraph.buffers import AO

def test_a(golden):
    golden.check("same", np.zeros((1, 1, 1), np.float32), AO)

def test_b(golden):
    golden.check("same", np.zeros((1, 1, 1), np.float32), AO)
""")
    result = pytester.runpytest("--rendergraph-update-golden")
    result.assert_outcomes(passed=1, failed=1)
    result.stdout.fnmatch_lines(["*golden reference *same.exr is already used by test_user.py::test_a*"])


@pytest.mark.parametrize("kw", ["atol=1, tolerance=Tolerance()"])
def test_tolerance_is_given_one_way(pytester, kw):
    pytester.makepyfile(test_user=f"""
import numpy as np
from rendergraph.buffers import AO
from rendergraph.testing import Tolerance

def test_a(golden):
    golden.check("x", np.zeros((1, 1, 1), np.float32), AO, {kw})
""")
    result = pytester.runpytest()
    result.assert_outcomes(failed=1)
    result.stdout.fnmatch_lines(["*give either tolerance= or atol=/rtol=/max_fraction=, not both*"])
