"""Innovation gating: the normalised innovation squared (NIS) and its chi-square threshold.

A measurement ``z`` with predicted mean ``z^`` and innovation covariance ``S`` has the
innovation ``y = z - z^``; under the filter's model its NIS ``y^T S^-1 y`` is chi-square with
``dim(z)`` degrees of freedom, so a gate at probability ``p`` rejects a consistent measurement
with probability ``1 - p`` (``p = 0.999``, 2 dof: threshold 13.82).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.stats import chi2

from estimation import _checks


def nis(innovation: ArrayLike, S: ArrayLike) -> float:  # noqa: N803 - filterpy's name
    """Normalised innovation squared ``y^T S^-1 y`` (dimensionless) of the innovation ``y``
    (m,) with covariance ``S`` (m, m), symmetric positive definite, in the same units."""
    y = np.asarray(innovation, dtype=float).reshape(-1)
    cov = np.asarray(S, dtype=float)
    if cov.shape != (len(y), len(y)):
        raise ValueError(f"S: expected shape ({len(y)}, {len(y)}), got {cov.shape}")
    if not (np.isfinite(y).all() and np.isfinite(cov).all()):
        raise ValueError("innovation: non-finite value in the innovation or S")
    return float(y @ np.linalg.solve(cov, y))


def gate_threshold(probability: float, dof: int = 2) -> float:
    """The NIS below which a consistent measurement falls with ``probability`` (0 < p < 1):
    the chi-square quantile with ``dof`` degrees of freedom."""
    p = _checks.probability(probability, "probability")
    return float(chi2.ppf(p, _checks.integer(dof, "dof", minimum=1)))
