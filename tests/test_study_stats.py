"""mpcattack.study.stats against closed forms and hand counts."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy import stats as scipy_stats

from mpcattack.study.stats import ecdf, median_interval, paired_comparison, wilson_interval

Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile


def wilson_closed_form(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return centre - half, centre + half


@pytest.mark.parametrize("k, n", [(8, 10), (1, 3), (37, 50), (500, 1000)])
def test_wilson_matches_closed_form(k, n):
    low, high = wilson_interval(k, n)
    expected = wilson_closed_form(k, n)
    assert low == pytest.approx(expected[0], abs=1e-12)
    assert high == pytest.approx(expected[1], abs=1e-12)


def test_wilson_8_of_10_numbers():
    # (0.8 + 0.19207) / 1.38415 -/+ 1.41599 * sqrt(0.016 + 0.00960), by hand to 4 digits
    low, high = wilson_interval(8, 10)
    assert low == pytest.approx(0.4902, abs=1e-4)
    assert high == pytest.approx(0.9433, abs=1e-4)


def test_wilson_other_confidence():
    z = scipy_stats.norm.ppf(0.995)
    low, high = wilson_interval(3, 20, confidence=0.99)
    assert (low, high) == pytest.approx(wilson_closed_form(3, 20, z), abs=1e-12)


def test_wilson_edges():
    n = 10
    upper = (Z95**2 / n) / (1 + Z95**2 / n)  # the closed form's high end at 0 of n
    low, high = wilson_interval(0, n)
    assert low == 0.0
    assert high == pytest.approx(upper, abs=1e-12)
    low, high = wilson_interval(n, n)
    assert high == 1.0
    assert low == pytest.approx(1 - upper, abs=1e-12)
    assert wilson_interval(0, 0) == (0.0, 1.0)


@pytest.mark.parametrize("args, name", [((11, 10), "successes"), ((-1, 10), "successes"),
                                        ((0, -1), "n"), ((5, 10, 1.0), "confidence"),
                                        ((5, 10, 0.0), "confidence")])
def test_wilson_bad_input(args, name):
    with pytest.raises(ValueError, match=f"^{name}:"):
        wilson_interval(*args)


def test_median_interval_reproducible_and_contains_median():
    values = np.random.default_rng(3).exponential(2.0, size=41)
    first = median_interval(values, seed=7)
    assert median_interval(values, seed=7) == first
    # the ends are order statistics, so seeds differ only now and then
    assert len({median_interval(values, n_resamples=100, seed=s) for s in range(6)}) > 1
    median, low, high = first
    assert median == float(np.sort(values)[20])
    assert low < median < high
    # a percentile bootstrap of the median returns sample values as its ends
    assert low in values and high in values


def test_median_interval_drops_nan_and_degenerate_cases():
    values = [4.0, 1.0, float("nan"), 3.0, None, 2.0, 5.0]
    median, low, high = median_interval(values)
    assert median == 3.0 and 1.0 <= low <= 3.0 <= high <= 5.0
    assert median_interval(values) == median_interval([4.0, 1.0, 3.0, 2.0, 5.0])
    assert all(math.isnan(v) for v in median_interval([]))
    assert all(math.isnan(v) for v in median_interval([float("nan"), None]))
    assert median_interval([2.5]) == (2.5, 2.5, 2.5)
    assert median_interval([1.5, 1.5, float("nan"), 1.5]) == (1.5, 1.5, 1.5)


def sign_p_by_hand(k: int, m: int) -> float:
    """Two-sided exact sign test: twice the smaller binomial tail, at most 1."""
    tail = sum(math.comb(m, i) for i in range(min(k, m - k) + 1)) / 2**m
    return min(1.0, 2 * tail)


def test_paired_comparison_sign_test_and_counts():
    # a is a time (lower is better); cells 3 and 9 tie, cell 6 is missing in b, cell 10 in a
    a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, None, 11.0, 12.0]
    b = [2.0, 3.0, 3.0, 5.0, 6.0, None, 8.0, 9.0, 9.0, 1.0, 10.0, 15.0]
    result = paired_comparison(a, b)
    # differences a - b: -1 -1 0 -1 -1 . -1 -1 0 . +1 -3
    assert (result.n, result.a_better, result.b_better, result.ties) == (10, 7, 1, 2)
    assert result.median_difference == -1.0
    assert result.sign_p == pytest.approx(sign_p_by_hand(7, 8), abs=1e-15)
    assert result.sign_p == pytest.approx(2 * (1 + 8) / 256, abs=1e-15)
    flipped = paired_comparison(a, b, lower_is_better=False)
    assert (flipped.a_better, flipped.b_better) == (1, 7)
    assert flipped.sign_p == result.sign_p and flipped.wilcoxon_p == result.wilcoxon_p


def signed_rank_by_hand(d: list[float]) -> tuple[float, float, float]:
    """W+, W- and the exact two-sided p of the signed-rank test of d (no zeros, no ties in
    |d|), the p by enumerating all 2^n sign patterns."""
    ranks = {abs(x): r for r, x in enumerate(sorted(d, key=abs), start=1)}
    w_plus = sum(ranks[abs(x)] for x in d if x > 0)
    w_minus = sum(ranks[abs(x)] for x in d if x < 0)
    n = len(d)
    sums = [sum(r for r, s in zip(range(1, n + 1), signs, strict=True) if s)
            for signs in itertools.product((0, 1), repeat=n)]
    low = sum(s <= w_plus for s in sums) / len(sums)
    high = sum(s >= w_plus for s in sums) / len(sums)
    return w_plus, w_minus, min(1.0, 2 * min(low, high))


def test_paired_comparison_wilcoxon_by_hand():
    a = [3.1, 5.0, 4.7, 7.5, 4.0, 6.8, 1.0]
    b = [2.0, 5.3, 2.2, 3.5, 4.0, 6.0, 2.5]
    d = [x - y for x, y in zip(a, b, strict=True) if x != y]
    assert d == pytest.approx([1.1, -0.3, 2.5, 4.0, 0.8, -1.5])
    w_plus, w_minus, p = signed_rank_by_hand(d)
    # ranks of |d| 0.3 0.8 1.1 1.5 2.5 4.0 -> 1..6; W+ = 3 + 5 + 6 + 2, W- = 1 + 4;
    # W+ >= 16 iff the negative ranks sum to <= 5: {}, {1}..{5}, {1,2}, {1,3}, {1,4}, {2,3},
    # 10 of the 64 sign patterns, so p = 2 * 10 / 64
    assert (w_plus, w_minus) == (16, 5)
    assert p == 20 / 64
    result = paired_comparison(a, b)
    assert (result.n, result.a_better, result.b_better, result.ties) == (7, 2, 4, 1)
    assert result.wilcoxon_p == pytest.approx(p, abs=1e-12)
    assert scipy_stats.wilcoxon(d).statistic == min(w_plus, w_minus)
    assert result.sign_p == pytest.approx(sign_p_by_hand(2, 6), abs=1e-15)


def test_paired_comparison_no_untied_pair():
    result = paired_comparison([1.0, 2.0, float("nan")], [1.0, 2.0, 3.0])
    assert (result.n, result.ties, result.a_better, result.b_better) == (2, 2, 0, 0)
    assert result.sign_p == 1.0 and math.isnan(result.wilcoxon_p)
    empty = paired_comparison([None], [1.0])
    assert empty.n == 0 and math.isnan(empty.median_difference)
    with pytest.raises(ValueError, match="same length"):
        paired_comparison([1.0, 2.0], [1.0])


def test_ecdf():
    x, f = ecdf([3.0, None, 1.0, float("inf"), 2.0, 2.0, float("nan")])
    np.testing.assert_array_equal(x, [1.0, 2.0, 2.0, 3.0])
    np.testing.assert_array_equal(f, [0.25, 0.5, 0.75, 1.0])
    x, f = ecdf([])
    assert x.shape == (0,) and f.shape == (0,)
