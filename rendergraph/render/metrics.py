"""Error metrics between a buffer under test and a reference (SSAO vs ray-traced AO, shadow maps
vs ray-traced visibility), as pure functions over numpy arrays.

Every function takes ``test`` and ``reference`` of the same shape -- ``(H, W, C)`` buffers as
everywhere in rendergraph, though any shape works -- and an optional ``mask`` (``(H, W)`` or
``(H, W, 1)``, bool or numeric, nonzero = compare; broadcast over channels).  Elements are
compared only where the mask is set **and the reference is finite** (so a reference's
``+inf`` depth background, or its NaN "unknown" pixels, drop out).  A non-finite ``test``
value at a compared element is an error of the test, never skipped: it makes ``rmse`` and
``max_error`` ``inf`` (and ``mean_bias`` ``+-inf``, or ``inf`` for NaN).  With nothing to
compare, every metric is 0.0 and ``n`` is 0.

Results are plain floats and dicts of floats and ints, ready for ``json.dumps``.
"""

from __future__ import annotations

from typing import Any, TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = ["KINDS", "compare_buffers", "max_error", "mean_bias", "rmse", "valid_mask", "visibility_confusion"]

#: Buffer kinds :func:`compare_buffers` knows; they decide which extra figures it reports.
KINDS = ("ao", "visibility", "depth", "color", "scalar")


def _pair(test: ArrayLike, reference: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    a = np.asarray(test, dtype=np.float64)
    b = np.asarray(reference, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"test and reference must have the same shape, got {a.shape} and {b.shape}")
    return a, b


def valid_mask(reference: ArrayLike, mask: ArrayLike | None = None) -> NDArray[np.bool_]:
    """Elements that are compared: ``mask`` set (broadcast over channels) and reference finite.

    Args:
        reference: ``(H, W, C)`` (any shape).
        mask: ``None`` (everything), or ``(H, W)`` / ``(H, W, 1)`` / the reference's shape.

    Returns:
        bool array of the reference's shape.
    """
    b = np.asarray(reference, dtype=np.float64)
    ok = np.isfinite(b)
    if mask is not None:
        m = np.asarray(mask)
        if m.dtype != bool:
            m = m != 0
        if m.ndim == b.ndim - 1 and b.ndim >= 1:
            m = m[..., None]
        try:
            ok = ok & np.broadcast_to(m, b.shape)
        except ValueError:
            raise ValueError(f"mask of shape {np.shape(mask)} does not fit buffers of shape {b.shape}") from None
    return ok


def _errors(test: ArrayLike, reference: ArrayLike, mask: ArrayLike | None) -> NDArray[np.float64]:
    a, b = _pair(test, reference)
    ok = valid_mask(b, mask)
    da, db = a[ok], b[ok]
    bad = ~np.isfinite(da)
    # A non-finite test value is an infinitely wrong one (NaN has no sign: +inf).
    err = np.where(bad, 0.0, da) - np.where(bad, 0.0, db)
    err[bad] = np.where(np.isneginf(da[bad]), -np.inf, np.inf)
    return err


def rmse(test: ArrayLike, reference: ArrayLike, mask: ArrayLike | None = None) -> float:
    """Root-mean-square of ``test - reference`` over the compared elements."""
    e = _errors(test, reference, mask)
    if e.size == 0:
        return 0.0
    if not np.isfinite(e).all():
        return float("inf")
    return float(np.sqrt(np.mean(e * e)))


def mean_bias(test: ArrayLike, reference: ArrayLike, mask: ArrayLike | None = None) -> float:
    """Mean of ``test - reference`` (positive: the test is too bright / too large)."""
    e = _errors(test, reference, mask)
    if e.size == 0:
        return 0.0
    if not np.isfinite(e).all():
        pos, neg = bool((e == np.inf).any()), bool((e == -np.inf).any())
        return float("inf") if pos or not neg else float("-inf")
    return float(np.mean(e))


def max_error(test: ArrayLike, reference: ArrayLike, mask: ArrayLike | None = None) -> float:
    """Largest ``|test - reference|``."""
    e = _errors(test, reference, mask)
    if e.size == 0:
        return 0.0
    return float(np.max(np.abs(e)))


def visibility_confusion(test: ArrayLike, reference: ArrayLike, threshold: float = 0.5,
                         mask: ArrayLike | None = None) -> dict[str, Any]:
    """Lit/shadowed classification errors of a visibility buffer against a reference.

    A value ``>= threshold`` is lit, below is shadowed.  A non-finite test value counts as
    misclassified (as dark where the reference is lit, as lit where it is dark).

    Returns:
        ``{"misclassified", "false_shadow", "false_lit"}`` as fractions of the ``"n"``
        compared elements (``misclassified = false_shadow + false_lit``), plus the counts
        ``"n_false_shadow"`` and ``"n_false_lit"``.  False shadow is acne (test dark where
        the reference is lit); false lit is a leak (test lit where the reference is dark).
    """
    a, b = _pair(test, reference)
    ok = valid_mask(b, mask)
    da, db = a[ok], b[ok]
    ref_lit = db >= threshold
    test_lit = np.isfinite(da) & (da >= threshold)
    test_dark = np.isfinite(da) & (da < threshold)
    n_shadow = int(np.count_nonzero(ref_lit & ~test_lit))
    n_lit = int(np.count_nonzero(~ref_lit & ~test_dark))
    n = int(da.size)
    frac = (lambda k: k / n) if n else (lambda k: 0.0)
    return {"n": n, "misclassified": frac(n_shadow + n_lit), "false_shadow": frac(n_shadow),
            "false_lit": frac(n_lit), "n_false_shadow": n_shadow, "n_false_lit": n_lit}


def compare_buffers(test: ArrayLike, reference: ArrayLike, *, kind: str, mask: ArrayLike | None = None,
                    threshold: float = 0.5) -> dict[str, Any]:
    """Every metric that applies to buffers of this ``kind``, as one JSON-ready dict.

    Args:
        test, reference: same-shape buffers.
        kind: one of :data:`KINDS`.  All kinds get ``n``, ``rmse``, ``mean_bias``,
            ``max_error``; ``"visibility"`` adds :func:`visibility_confusion` (keys prefixed
            by nothing: ``misclassified``, ``false_shadow``, ``false_lit``, ...);
            ``"depth"`` adds ``coverage_mismatch``, the number of elements finite in exactly
            one of the two (a surface one has and the other lacks), which the finite-reference
            rule would otherwise hide.
        mask: as for :func:`rmse`.
        threshold: lit / shadowed boundary for ``"visibility"``.
    """
    if kind not in KINDS:
        raise ValueError(f"unknown buffer kind {kind!r}; use one of {', '.join(KINDS)}")
    a, b = _pair(test, reference)
    ok = valid_mask(b, mask)
    out: dict[str, Any] = {"kind": kind, "n": int(np.count_nonzero(ok)), "rmse": rmse(a, b, mask),
                           "mean_bias": mean_bias(a, b, mask), "max_error": max_error(a, b, mask)}
    if kind == "visibility":
        conf = visibility_confusion(a, b, threshold, mask)
        conf.pop("n")
        out.update(conf)
    if kind == "depth":
        sel = valid_mask(np.zeros_like(b), mask)
        out["coverage_mismatch"] = int(np.count_nonzero(sel & (np.isfinite(a) != np.isfinite(b))))
    return out
