from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

TESTS = Path(__file__).parent
ROOT = TESTS.parent
sys.path.insert(0, str(TESTS))

import toypasses  # noqa: E402,F401 - registers the toy_* passes

from rendergraph.memo import DEFAULT_MAX_BYTES, MEMO  # noqa: E402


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


def assert_buffer_close(actual: np.ndarray, expected: np.ndarray, *, atol: float = 0.0, rtol: float = 0.0,
                        max_bad_fraction: float = 0.0) -> None:
    """Compare buffers; on failure report the largest difference, where, and how many differ."""
    actual = np.asarray(actual)
    expected = np.asarray(expected)
    assert actual.shape == expected.shape, f"shape {actual.shape} != {expected.shape}"
    a = actual.astype(np.float64)
    e = expected.astype(np.float64)
    both_inf = np.isinf(a) & np.isinf(e) & (np.sign(a) == np.sign(e))
    diff = np.where(both_inf, 0.0, np.abs(a - e))
    diff = np.where(np.isnan(diff), np.inf, diff)
    bad = diff > atol + rtol * np.abs(np.where(np.isfinite(e), e, 0.0))
    frac = bad.mean() if bad.size else 0.0
    if frac > max_bad_fraction:
        idx = np.unravel_index(int(np.argmax(diff)), diff.shape)
        raise AssertionError(
            f"{int(bad.sum())} of {bad.size} values differ ({frac:.2%} > {max_bad_fraction:.2%}); largest "
            f"difference {diff[idx]:.6g} at {tuple(int(i) for i in idx)}: actual {a[idx]!r}, expected {e[idx]!r}"
        )
