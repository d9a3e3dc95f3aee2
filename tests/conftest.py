from __future__ import annotations

import atexit
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

# The per-user mesh cache (rendergraph.scene.meshcache) of this test session and of every
# subprocess it starts: a directory of its own, not the user's ~/.cache/rendergraph.
if "RENDERGRAPH_CACHE_DIR" not in os.environ:
    _SESSION_CACHE = tempfile.mkdtemp(prefix="rendergraph-test-cache-")
    os.environ["RENDERGRAPH_CACHE_DIR"] = _SESSION_CACHE
    atexit.register(shutil.rmtree, _SESSION_CACHE, ignore_errors=True)

TESTS = Path(__file__).parent
ROOT = TESTS.parent
sys.path.insert(0, str(TESTS))

import toypasses  # noqa: E402,F401 - registers the toy_* passes

from rendergraph.memo import DEFAULT_MAX_BYTES, MEMO  # noqa: E402

# pytester: the tests of rendergraph's own pytest plugin (rendergraph.pytest_plugin) run pytest in pytest.
pytest_plugins = ["pytester"]


@pytest.fixture(autouse=True)
def _reset_calls():
    toypasses.CALLS.clear()
    yield


@pytest.fixture(autouse=True)
def _memo_on_its_own_budget():
    # A run leaves the process memo on its executor's budget; the next test should not
    # inherit, say, the zero budget of a test that disables caching.
    yield
    MEMO.set_budget(DEFAULT_MAX_BYTES)


@pytest.fixture
def errstate():
    with np.errstate(all="raise"):
        yield
