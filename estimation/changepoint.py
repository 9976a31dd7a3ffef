"""Date a reaction by a change-point fit: straight constant-velocity motion, then acceleration.

A threshold test (:func:`estimation.detect_reaction_onset`) tells *that* the victim reacts, but
a reaction that starts gently (a potential field is zero at its border) crosses any threshold
late. Here the record is modelled as ``p(t) = p0 + v0 t + 1/2 a max(t - t0, 0)^2`` per axis and
the onset ``t0`` is the one whose least-squares fit leaves the smallest residual.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from estimation import _checks


def onset_changepoint(positions: ArrayLike, n_ref: int = 10, resolution: int = 4) -> float:
    """Onset of a reaction in ``positions`` (n, 2), one row per sample, in samples (fractional).

    The first ``n_ref`` samples must be before the reaction and the record must end after it
    (e.g. a few samples past a threshold detection). The returned ``t0`` lies in
    ``[n_ref - 1, n - 2]``; the victim's motion departs from the straight line from ``t0`` on.
    ``resolution`` is the number of grid points per sample of the search. Rows holding NaN are
    missing samples: the fit uses the others at their own times (at least 4 are needed).
    """
    p = _checks.as_points(positions, "positions", min_samples=4, allow_missing=True)
    n_ref = _checks.integer(n_ref, "n_ref", minimum=2)
    resolution = _checks.integer(resolution, "resolution", minimum=1)
    n = p.shape[0]
    if n < n_ref + 2:
        raise ValueError(
            f"positions: expected shape (n, 2) with n >= n_ref + 2 = {n_ref + 2}, got {p.shape}"
        )
    t = np.arange(n, dtype=float)
    present = ~np.isnan(p[:, 0])
    if present.sum() < 4:
        raise ValueError(f"positions: expected at least 4 non-missing rows, got {present.sum()}")
    if not present.all():
        t, p = t[present], p[present]
    candidates = np.arange((n_ref - 1) * resolution, (n - 2) * resolution + 1) / resolution
    best_t0, best_sse = float(candidates[0]), np.inf
    for t0 in candidates:
        design = np.column_stack([np.ones(len(t)), t, 0.5 * np.maximum(t - t0, 0.0) ** 2])
        coef, *_ = np.linalg.lstsq(design, p, rcond=None)
        sse = float(np.sum((design @ coef - p) ** 2))
        if sse < best_sse:
            best_t0, best_sse = float(t0), sse
    return best_t0
