"""Page's CUSUM test for a mean shift in a stream of whitened residuals, at a bounded
false-alarm rate.

Under the null hypothesis each sample ``x`` (m,) is N(0, I): residuals whitened by their
covariance (:func:`whiten`). The alternative is a mean shift of ``shift`` (in standard
deviations) in one component, of either sign. For each of the 2 m (component, sign) pairs the
test keeps Page's statistic ``g <- max(0, g + s shift x_i - shift^2 / 2)``, the log-likelihood
ratio of the shift against none accumulated since ``g`` was last 0, and alarms when one exceeds
``h = ln(2 m / false_alarm_rate)``. An alarm at sample n marks a start j (the sample after the
last zero of its statistic) whose log-likelihood ratio summed over j..n reaches h; under the null
``exp`` of that sum is a nonnegative martingale of mean 1, so by Ville's inequality a given
start does so with probability at most ``exp(-h)``, and the alarms of one statistic (restarted
after each alarm) have distinct starts. Expected alarms per sample are therefore at most
``2 m exp(-h) = false_alarm_rate`` under the null, for any number of samples.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimation import _checks


def whiten(residual: ArrayLike, covariance: ArrayLike) -> NDArray[np.float64]:
    """``L^-1 r`` (m,) for the residual ``r`` (m,) with covariance ``S = L L^T`` (m, m),
    symmetric positive definite, in the same units: N(0, I) when ``r`` is N(0, S)."""
    r = np.asarray(residual, dtype=float).reshape(-1)
    cov = np.asarray(covariance, dtype=float)
    if cov.shape != (len(r), len(r)):
        raise ValueError(f"covariance: expected shape ({len(r)}, {len(r)}), got {cov.shape}")
    if not (np.isfinite(r).all() and np.isfinite(cov).all()):
        raise ValueError("residual: non-finite value in the residual or its covariance")
    try:
        lower = np.linalg.cholesky(0.5 * (cov + cov.T))
    except np.linalg.LinAlgError:
        raise ValueError("covariance: not positive definite") from None
    return np.linalg.solve(lower, r)


class Cusum:
    """Two-sided CUSUM per component of whitened residuals (m,), see the module docstring.

    ``shift`` (> 0, standard deviations) is the mean shift the test is tuned for; smaller
    shifts are found later, larger ones sooner. ``false_alarm_rate`` (0 < rate < 1) bounds the
    expected alarms per sample under the null. :meth:`update` takes one sample (None or NaN:
    skipped) and says whether it raised an alarm; after an alarm every statistic restarts at 0,
    ``onset`` is the sample index (from 0, over the samples taken) where the alarming
    statistic last left 0, the estimated start of the change.
    """

    def __init__(self, shift: float, false_alarm_rate: float, dim: int = 1) -> None:
        self.shift = _checks.positive(shift, "shift")
        rate = _checks.probability(false_alarm_rate, "false_alarm_rate")
        self.dim = _checks.integer(dim, "dim", minimum=1)
        self.threshold = math.log(2 * self.dim / rate)
        self.reset()

    def reset(self) -> None:
        """Forget every sample: the statistics at 0, no alarm."""
        #: the statistics g, shape (m, 2): component i, sign + (column 0) and - (column 1)
        self.statistic = np.zeros((self.dim, 2))
        self._left_zero = np.zeros((self.dim, 2), dtype=np.int64)
        self.n = 0  # samples taken
        self.alarms = 0
        self.onset: int | None = None

    def update(self, x: ArrayLike | None) -> bool:
        """Take the whitened sample ``x`` (m,); True when it raises an alarm."""
        if x is None:
            return False
        v = np.asarray(x, dtype=float).reshape(-1)
        if v.shape != (self.dim,):
            raise ValueError(f"x: expected shape ({self.dim},), got {v.shape}")
        if np.isnan(v).any():
            return False
        if np.isinf(v).any():
            raise ValueError(f"x: non-finite value {v.tolist()}")
        k = self.n
        self.n += 1
        was_zero = self.statistic == 0.0
        step = self.shift * np.column_stack([v, -v]) - 0.5 * self.shift**2
        self.statistic = np.maximum(0.0, self.statistic + step)
        self._left_zero[was_zero] = k  # a run starts at the sample that leaves 0
        over = self.statistic > self.threshold
        if not over.any():
            return False
        i, s = np.unravel_index(int(np.argmax(np.where(over, self.statistic, -np.inf))),
                                over.shape)
        self.onset = int(self._left_zero[i, s])
        self.alarms += 1
        self.statistic = np.zeros((self.dim, 2))
        return True


def cusum_alarms(samples: ArrayLike, shift: float, false_alarm_rate: float
                 ) -> list[tuple[int, int]]:
    """The alarms of :class:`Cusum` over ``samples`` (n, m) (or (n,) for m = 1; NaN rows
    skipped): ``(row of the alarm, row of its onset)`` pairs, in order."""
    x = np.asarray(samples, dtype=float)
    x = x[:, None] if x.ndim == 1 else x
    if x.ndim != 2:
        raise ValueError(f"samples: expected shape (n, m) or (n,), got {x.shape}")
    test = Cusum(shift, false_alarm_rate, x.shape[1])
    rows = np.flatnonzero(~np.isnan(x).any(axis=1))
    out = []
    for row in rows:
        if test.update(x[row]):
            out.append((int(row), int(rows[test.onset])))
    return out
