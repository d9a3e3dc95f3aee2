from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

TESTS = Path(__file__).parent
ROOT = TESTS.parent
sys.path.insert(0, str(TESTS))

import toypasses  # noqa: E402,F401 - registers the toy_* passes

# pytester: the tests of rendergraph's own pytest plugin (rendergraph.pytest_plugin) run pytest in pytest.
pytest_plugins = ["pytester"]


@pytest.fixture(autouse=True)
def _reset_calls():
    toypasses.CALLS.clear()
    yield


@pytest.fixture
def errstate():
    with np.errstate(all="raise"):
        yield
