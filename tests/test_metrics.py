"""Error metrics: closed-form values, masks, non-finite pixels, the visibility confusion split."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rendergraph.render.metrics import (
    compare_buffers,
    max_error,
    mean_bias,
    rmse,
    valid_mask,
    visibility_confusion,
)


def test_closed_forms(errstate):
    ref = np.zeros((2, 2, 1))
    test = np.array([[1.0, -1.0], [3.0, -3.0]])[..., None]
    assert rmse(test, ref) == pytest.approx(np.sqrt(5.0))
    assert mean_bias(test, ref) == 0.0
    assert max_error(test, ref) == 3.0
    assert rmse(ref, ref) == 0.0


def test_mask_and_non_finite_reference_are_ignored(errstate):
    ref = np.array([[0.0, np.inf], [np.nan, 0.0]])[..., None]
    test = np.array([[0.5, 9.0], [9.0, 2.0]])[..., None]
    assert max_error(test, ref) == 2.0
    mask = np.array([[1, 1], [1, 0]])
    assert rmse(test, ref, mask) == 0.5 and mean_bias(test, ref, mask[..., None]) == 0.5
    assert valid_mask(ref, mask).tolist() == [[[True], [False]], [[False], [False]]]
    # Broadcast over channels.
    ref3 = np.zeros((2, 2, 3))
    assert rmse(np.ones((2, 2, 3)), ref3, mask=np.array([[True, False], [False, False]])) == 1.0
    with pytest.raises(ValueError, match="mask"):
        rmse(test, ref, np.ones((3, 3)))
    with pytest.raises(ValueError, match="shape"):
        rmse(np.zeros((2, 2, 1)), np.zeros((2, 3, 1)))


def test_non_finite_test_values_are_infinite_errors(errstate):
    ref = np.zeros((1, 3, 1))
    test = np.array([[[0.0], [np.nan], [0.0]]])
    assert rmse(test, ref) == np.inf and max_error(test, ref) == np.inf and mean_bias(test, ref) == np.inf
    test = np.array([[[0.0], [-np.inf], [0.0]]])
    assert mean_bias(test, ref) == -np.inf


def test_nothing_to_compare(errstate):
    ref = np.full((2, 2, 1), np.inf)
    assert rmse(ref, ref) == mean_bias(ref, ref) == max_error(ref, ref) == 0.0
    assert visibility_confusion(ref, ref)["n"] == 0 and visibility_confusion(ref, ref)["misclassified"] == 0.0


def test_visibility_confusion_split(errstate):
    # Rule: false shadow = test dark where the reference is lit (acne); false lit = test lit
    # where the reference is dark (leaks); both as fractions of the compared pixels.
    ref = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.5]).reshape(2, 4, 1)
    test = np.array([1.0, 0.2, 0.4, 0.0, 0.9, 0.49, np.nan, 0.5]).reshape(2, 4, 1)
    c = visibility_confusion(test, ref)
    assert c["n"] == 8 and c["n_false_shadow"] == 3 and c["n_false_lit"] == 1  # NaN counts as wrong
    assert c["false_shadow"] == 3 / 8 and c["false_lit"] == 1 / 8 and c["misclassified"] == 4 / 8
    mask = np.ones((2, 4), bool)
    mask[1, 2] = False
    assert visibility_confusion(test, ref, mask=mask)["n_false_shadow"] == 2
    assert visibility_confusion(test, ref, threshold=0.95)["n_false_shadow"] == 3


def test_compare_buffers_is_json_ready(errstate):
    ref = np.array([[1.0, np.inf], [2.0, 3.0]], np.float32)[..., None]
    test = np.array([[1.5, 4.0], [np.inf, 3.0]], np.float32)[..., None]
    d = compare_buffers(test, ref, kind="depth")
    assert d["kind"] == "depth" and d["n"] == 3 and d["coverage_mismatch"] == 2
    json.dumps(compare_buffers(ref, ref, kind="depth"))
    v = compare_buffers(np.zeros((2, 2, 1)), np.ones((2, 2, 1)), kind="visibility")
    assert v["false_shadow"] == 1.0 and v["rmse"] == 1.0 and "n_false_lit" in v
    json.dumps(v)
    assert set(compare_buffers(ref, ref, kind="ao")) == {"kind", "n", "rmse", "mean_bias", "max_error"}
    with pytest.raises(ValueError, match="kind"):
        compare_buffers(ref, ref, kind="normals")
