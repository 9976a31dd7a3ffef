"""A study's numbers with their uncertainty: success rates (Wilson), medians (bootstrap),
two planners on the same cells (sign and signed-rank tests), empirical distributions.

Missing values (None, NaN) are dropped; the functions never fill them in.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats


def _floats(values) -> np.ndarray:
    """``values`` as a 1-D float array (None -> NaN)."""
    return np.asarray(values if isinstance(values, np.ndarray) else list(values),
                      dtype=float).ravel()


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval ``(low, high)`` of the success rate ``successes / n``, both in
    [0, 1]; ``(0.0, 1.0)`` for ``n == 0``."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence: must be in (0, 1) (got {confidence})")
    if n < 0:
        raise ValueError(f"n: must be >= 0 (got {n})")
    if not 0 <= successes <= n:
        raise ValueError(f"successes: must be in [0, n] = [0, {n}] (got {successes})")
    if n == 0:
        return 0.0, 1.0
    ci = stats.binomtest(int(successes), int(n)).proportion_ci(confidence, method="wilson")
    return float(ci.low), float(ci.high)


def median_interval(values, confidence: float = 0.95, n_resamples: int = 2000,
                    seed: int = 0) -> tuple[float, float, float]:
    """``(median, low, high)``: the sample median and its percentile-bootstrap interval
    (``n_resamples`` resamples drawn with ``seed``); NaN values dropped, ``(nan, nan, nan)``
    when none is left, ``(v, v, v)`` when all are ``v``."""
    x = _floats(values)
    x = x[~np.isnan(x)]
    if x.size == 0:
        return math.nan, math.nan, math.nan
    median = float(np.median(x))
    if np.all(x == x[0]):
        return median, median, median
    result = stats.bootstrap((x,), np.median, n_resamples=n_resamples,
                             confidence_level=confidence, method="percentile",
                             rng=np.random.default_rng(seed))
    ci = result.confidence_interval
    return median, float(ci.low), float(ci.high)


@dataclass(frozen=True)
class PairedComparison:
    """Two methods ``a`` and ``b`` on the same cells (see :func:`paired_comparison`)."""

    n: int                     # pairs with both values finite
    a_better: int
    b_better: int
    ties: int
    median_difference: float   # median of (a - b), in the values' unit; nan with n == 0
    sign_p: float              # two-sided exact sign test; 1.0 with no untied pair
    wilcoxon_p: float          # two-sided Wilcoxon signed-rank test; nan with no untied pair


def paired_comparison(a: Sequence, b: Sequence, lower_is_better: bool = True
                      ) -> PairedComparison:
    """Compare ``a[i]`` with ``b[i]`` cell by cell; a pair with a missing value (None, NaN,
    inf) is dropped. Ties (``a == b``) count in ``ties`` and enter neither test (the sign
    test's binomial is over the untied pairs, the signed-rank test drops zero differences)."""
    x, y = _floats(a), _floats(b)
    if x.shape != y.shape:
        raise ValueError(f"a and b: must have the same length (got {x.size} and {y.size})")
    keep = np.isfinite(x) & np.isfinite(y)
    d = x[keep] - y[keep]
    a_wins = int(np.sum(d < 0 if lower_is_better else d > 0))
    b_wins = int(np.sum(d > 0 if lower_is_better else d < 0))
    untied = a_wins + b_wins
    sign_p = stats.binomtest(a_wins, untied, 0.5).pvalue if untied else 1.0
    wilcoxon_p = stats.wilcoxon(d, zero_method="wilcox").pvalue if untied else math.nan
    return PairedComparison(n=int(d.size), a_better=a_wins, b_better=b_wins,
                            ties=int(d.size) - untied,
                            median_difference=float(np.median(d)) if d.size else math.nan,
                            sign_p=float(sign_p), wilcoxon_p=float(wilcoxon_p))


def ecdf(values) -> tuple[np.ndarray, np.ndarray]:
    """The empirical distribution: the finite values sorted, shape (n,), and F = (1..n)/n."""
    x = _floats(values)
    x = np.sort(x[np.isfinite(x)])
    return x, np.arange(1, x.size + 1) / x.size
