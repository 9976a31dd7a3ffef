"""Detection-range inference from excitation records: reaction onset (Algorithm 1, lines 2-10)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import ndtr, stdtrit

from estimation import _checks
from estimation._angles import wrap

#: automatic ``lag``: the tested displacements span at least this many position-noise stds
AUTO_LAG_SPAN = 20.0
#: an onset is moved back over preceding samples deviating the same way by more than this (stds)
BACKTRACK_SIGMA = 1.5


@dataclass(frozen=True)
class HeadingTest:
    """Per-sample heading test of a victim record; arrays of shape (n,), NaN where untested.

    ``deviation[k]`` is the heading (rad) of the displacement ``p[k] - p[k - lag]`` minus the
    ``reference[k]`` heading, the total least-squares direction of all samples up to
    ``k - lag`` (the victim's straight pre-reaction path, if it has not reacted yet); ``std[k]``
    is the noise std of ``deviation[k]`` under "no reaction", and ``significant[k]`` says whether
    ``|deviation| > threshold[k] * std`` and the displacement itself is significant. ``sigma``
    is the position noise std (given, or estimated from the first ``n_ref`` samples), ``lag`` the
    displacement span (samples).
    """

    deviation: NDArray[np.float64]
    std: NDArray[np.float64]
    significant: NDArray[np.bool_]
    reference: NDArray[np.float64]
    threshold: NDArray[np.float64]
    sigma: float
    lag: int


@dataclass(frozen=True)
class ReactionOnset:
    """Where the victim started to react to the attacker.

    ``index`` k: the victim's motion from sample k to k+1 is the first that deviates;
    ``distance`` ||p_a[k] - p_v[k]|| (length units); ``bearing`` of the attacker seen from the
    victim relative to its pre-reaction ``heading`` (rad, (-pi, pi], counter-clockwise positive).
    """

    index: int
    distance: float
    bearing: float
    heading: float


def heading_test(
    positions: ArrayLike,
    sigma: float | None = None,
    *,
    n_ref: int = 10,
    lag: int | None = None,
    n_sigma: float = 3.0,
) -> HeadingTest:
    """Heading-change test of every sample of a victim record (see
    :func:`detect_reaction_onset` for the arguments and the statistics)."""
    p = _checks.as_points(positions, "positions")
    n_ref = _checks.integer(n_ref, "n_ref", minimum=3 if sigma is not None else 4)
    n_sigma = _checks.positive(n_sigma, "n_sigma")
    n = p.shape[0]
    if n < n_ref + 1:
        raise ValueError(
            f"positions: expected shape (n, 2) with n >= n_ref + 1 = {n_ref + 1}, got {p.shape}"
        )
    # total least-squares line of the first m samples, for every m (running sums, taken
    # relative to the first sample so that large coordinates do not cancel)
    m = np.arange(1, n + 1, dtype=float)
    travel = p - p[0]
    mean = np.cumsum(travel, axis=0) / m[:, None]
    sxx = np.cumsum(travel[:, 0] ** 2) - m * mean[:, 0] ** 2
    syy = np.cumsum(travel[:, 1] ** 2) - m * mean[:, 1] ** 2
    sxy = np.cumsum(travel[:, 0] * travel[:, 1]) - m * mean[:, 0] * mean[:, 1]
    half_trace = 0.5 * (sxx + syy)
    radius = np.hypot(0.5 * (sxx - syy), sxy)
    spread_along = half_trace + radius  # sum of squared along-track coordinates
    spread_across = np.clip(half_trace - radius, 0.0, None)  # sum of squared residuals
    axis = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    forward = np.cos(axis) * travel[:, 0] + np.sin(axis) * travel[:, 1] >= 0.0
    reference = wrap(np.where(forward, axis, axis + np.pi))
    if sigma is None:
        s = float(np.sqrt(spread_across[n_ref - 1] / (n_ref - 2)))
        if s <= 0.0:
            raise ValueError("positions: the reference samples are exactly collinear; pass sigma")
        # Student-t quantile at the same two-sided level as n_sigma under a known sigma
        k_of_m = stdtrit(np.maximum(m - 2.0, 1.0), ndtr(n_sigma))
        with np.errstate(invalid="ignore", divide="ignore"):
            s_of_m = np.sqrt(spread_across / np.maximum(m - 2.0, 1.0))
        s_of_m[: n_ref - 1] = s
    else:
        s = _checks.positive(sigma, "sigma")
        k_of_m = np.full(n, n_sigma)
        s_of_m = np.full(n, s)
    first_chord = float(np.hypot(*(p[n_ref - 1] - p[0])))
    if first_chord <= k_of_m[n_ref - 1] * np.sqrt(2.0) * s:
        raise ValueError(
            f"positions: the victim does not move significantly during the first n_ref={n_ref} "
            "samples, so its pre-reaction heading is unknown"
        )
    if lag is None:  # displacements of >= AUTO_LAG_SPAN noise stds: heading std <= 0.07 rad
        step = first_chord / (n_ref - 1)
        lag = int(min(max(np.ceil(AUTO_LAG_SPAN * s / step), 1), n_ref))
    else:
        lag = _checks.integer(lag, "lag", minimum=1)
    deviation = np.full(n, np.nan)
    std = np.full(n, np.nan)
    ref = np.full(n, np.nan)
    threshold = np.full(n, np.nan)
    significant = np.zeros(n, dtype=bool)
    start = n_ref + lag - 1  # test k uses the samples 0 .. k - lag as its reference
    if start < n:
        j = np.arange(start, n)
        r = j - lag  # index of the last reference sample
        d = p[j] - p[r]
        length = np.hypot(d[:, 0], d[:, 1])
        s_j = s_of_m[r]
        k_j = k_of_m[r]
        ref[j] = reference[r]
        deviation[j] = wrap(np.arctan2(d[:, 1], d[:, 0]) - reference[r])
        with np.errstate(divide="ignore"):
            std[j] = np.sqrt(2.0 * s_j**2 / length**2 + s_j**2 / spread_along[r])
        threshold[j] = k_j
        significant[j] = (length > k_j * np.sqrt(2.0) * s_j) & (np.abs(deviation[j]) > k_j * std[j])
    return HeadingTest(
        deviation=deviation,
        std=std,
        significant=significant,
        reference=ref,
        threshold=threshold,
        sigma=s,
        lag=lag,
    )


def detect_reaction_onset(
    positions: ArrayLike,
    sigma: float | None = None,
    *,
    n_ref: int = 10,
    lag: int | None = None,
    n_sigma: float = 3.0,
    persistence: int = 3,
) -> int | None:
    """Index k at which the victim starts to turn (its move k -> k+1 deviates), or ``None``.

    ``positions`` (n, 2): the victim's noisy positions, one row per sample; at least the first
    ``n_ref`` samples must be before any reaction (the victim drives straight there). Each
    displacement ``p[k] - p[k - lag]`` is compared with the total least-squares direction of all
    samples before it (0 .. k - lag): the heading deviation is significant when it exceeds
    ``n_sigma`` times its noise std ``sqrt(2 sigma^2 / |displacement|^2 + var(reference))``
    (the paper's 3-sigma principle), and a displacement shorter than ``n_sigma sqrt(2) sigma``
    is never significant. An onset needs ``persistence`` consecutive significant samples of the
    same sign (noise alone practically never does this); it is then moved back over the
    preceding samples that deviate the same way by more than one std, so that a gradual turn is
    dated to its start. ``sigma`` (length units) is the position noise std per axis; ``None``
    estimates it from the residuals of the reference line (Student-t thresholds). A larger
    ``lag`` averages noise out for slow victims (heading std ~ sqrt(2) sigma / (lag * step))
    at the price of a blurred onset; ``None`` picks the smallest lag (at most ``n_ref``) whose
    displacement spans ``AUTO_LAG_SPAN = 20`` noise stds (heading std <= ~0.07 rad).
    """
    persistence = _checks.integer(persistence, "persistence", minimum=1)
    test = heading_test(positions, sigma, n_ref=n_ref, lag=lag, n_sigma=n_sigma)
    return _onset(test, persistence)


def _onset(test: HeadingTest, persistence: int) -> int | None:
    """First run of ``persistence`` same-sign significant samples, backtracked (see above)."""
    sig = test.significant
    sign = np.sign(np.nan_to_num(test.deviation))
    n = sig.shape[0]
    for j in np.flatnonzero(sig):
        if j + persistence > n:
            break
        if all(sig[j + i] and sign[j + i] == sign[j] for i in range(1, persistence)):
            first = int(j)
            while (
                first - 1 >= 0
                and np.isfinite(test.deviation[first - 1])
                and sign[first - 1] == sign[j]
                and abs(test.deviation[first - 1]) > BACKTRACK_SIGMA * test.std[first - 1]
            ):
                first -= 1
            return first - 1
    return None


def reaction_onset(
    victim_positions: ArrayLike,
    attacker_positions: ArrayLike,
    sigma: float | None = None,
    **options: int | float,
) -> ReactionOnset | None:
    """Reaction onset of a victim record with the attacker's simultaneous positions.

    Both arrays have shape (n, 2) and the same n; ``sigma`` and ``options`` (``n_ref``, ``lag``,
    ``n_sigma``, ``persistence``) as in :func:`detect_reaction_onset`. ``None`` if the victim
    never reacts.
    """
    pv = _checks.as_points(victim_positions, "victim_positions")
    pa = _checks.as_points(attacker_positions, "attacker_positions")
    if pa.shape != pv.shape:
        raise ValueError(
            f"attacker_positions: expected shape {pv.shape} like victim_positions, got {pa.shape}"
        )
    unknown = set(options) - {"n_ref", "lag", "n_sigma", "persistence"}
    if unknown:
        raise TypeError(f"unexpected options: {sorted(unknown)}")
    persistence = _checks.integer(options.pop("persistence", 3), "persistence", minimum=1)
    test = heading_test(pv, sigma, **options)  # type: ignore[arg-type]
    index = _onset(test, persistence)
    if index is None:
        return None
    heading = float(test.reference[index + 1])
    rel = pa[index] - pv[index]
    return ReactionOnset(
        index=index,
        distance=float(np.hypot(rel[0], rel[1])),
        bearing=float(wrap(np.arctan2(rel[1], rel[0]) - heading)),
        heading=heading,
    )


def infer_detection_radius(
    victim_positions: ArrayLike,
    attacker_positions: ArrayLike,
    sigma: float | None = None,
    **options: int | float,
) -> float | None:
    """D^ from a head-on approach record (Algorithm 1, lines 2-5).

    The attacker drives towards the victim from straight ahead; D^ is the victim-attacker
    distance at the reaction onset (:func:`reaction_onset`), ``None`` if the victim never reacts.
    """
    onset = reaction_onset(victim_positions, attacker_positions, sigma, **options)
    return None if onset is None else onset.distance


def infer_detection_angles(
    sweep_low: tuple[ArrayLike, ArrayLike],
    sweep_high: tuple[ArrayLike, ArrayLike],
    sigma: float | None = None,
    **options: int | float,
) -> tuple[float | None, float | None]:
    """(alpha^_low, alpha^_high) from two bearing sweeps (Algorithm 1, lines 6-9).

    Each sweep is a ``(victim_positions, attacker_positions)`` record in which the attacker,
    at a distance below D, moves from bearing -90 deg (``sweep_low``) or +90 deg
    (``sweep_high``) towards the victim's heading; each angle is the attacker's bearing at the
    reaction onset (rad), ``None`` for a sweep without reaction.
    """
    angles: list[float | None] = []
    for name, sweep in (("sweep_low", sweep_low), ("sweep_high", sweep_high)):
        if not isinstance(sweep, tuple | list) or len(sweep) != 2:
            raise ValueError(f"{name}: expected a (victim_positions, attacker_positions) pair")
        onset = reaction_onset(sweep[0], sweep[1], sigma, **options)
        angles.append(None if onset is None else onset.bearing)
    return angles[0], angles[1]
