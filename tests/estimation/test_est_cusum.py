"""The CUSUM test for a mean shift in whitened residuals (statistics by hand, the false-alarm
bound on seeded null draws, the delay on a known shift), whitening, the goal from one
straight track, and the trackers' prediction covariance, against independent numbers."""

import math

import numpy as np
import pytest
from filterpy.common import Q_discrete_white_noise

from estimation import ConstantVelocityKF, Cusum, cusum_alarms, goal_on_track, whiten


# ---- whitening ---------------------------------------------------------------------------
def test_whiten_by_hand():
    np.testing.assert_allclose(whiten([2.0, 3.0], np.diag([4.0, 9.0])), [1.0, 1.0], rtol=1e-14)
    lower = np.array([[2.0, 0.0], [1.0, 3.0]])  # S = L L^T, r = L [1, 2] -> [1, 2]
    np.testing.assert_allclose(whiten(lower @ [1.0, 2.0], lower @ lower.T), [1.0, 2.0],
                               rtol=1e-13)
    with pytest.raises(ValueError, match="^covariance: not positive definite"):
        whiten([1.0, 1.0], [[1.0, 2.0], [2.0, 1.0]])
    with pytest.raises(ValueError, match="^covariance: expected shape"):
        whiten([1.0, 1.0], np.eye(3))


# ---- the statistic by hand -----------------------------------------------------------------
def test_statistics_by_hand():
    """shift 1: g+ <- max(0, g+ + x - 1/2), g- <- max(0, g- - x - 1/2); threshold ln(2 m / rate).
    x = 0.2, 1.5, 2.0: g+ = 0, 1.0, 2.5 (g- stays 0); with rate 0.2 the threshold is ln 10 =
    2.3026, so the third sample alarms, its run having left 0 at the second (onset 1); the
    statistics restart: x = -0.3 gives g+ = 0, g- = max(0, 0.3 - 0.5) = 0; x = 1.0 gives 0.5."""
    test = Cusum(1.0, 0.2)
    assert test.threshold == pytest.approx(math.log(10.0), rel=1e-14)
    expected = [(0.0, False), (1.0, False), (0.0, True), (0.0, False), (0.5, False)]
    for x, (g_plus, alarm) in zip([0.2, 1.5, 2.0, -0.3, 1.0], expected, strict=True):
        assert test.update([x]) is alarm
        assert test.statistic[0, 0] == pytest.approx(g_plus, abs=1e-14)
        assert test.statistic[0, 1] == 0.0
    assert test.onset == 1 and test.alarms == 1 and test.n == 5
    assert cusum_alarms([0.2, 1.5, 2.0, -0.3, 1.0], 1.0, 0.2) == [(2, 1)]


def test_negative_shift_and_a_known_step_by_hand():
    """Component 2 of x = [0, 0, -3, -3, -3] with shift 2 (threshold ln(4 / 0.01) = 5.99):
    g- = 0, 0, 6 - 2 = 4, 8 -> alarm at sample 3 (index from 0), onset 2; NaN rows skipped."""
    x = np.zeros((5, 2))
    x[2:, 1] = -3.0
    test = Cusum(2.0, 0.01, dim=2)
    g = []
    for row in x:
        alarm = test.update(row)
        g.append(float(test.statistic[1, 1]))
        if alarm:
            break
    assert g == [0.0, 0.0, 4.0, 0.0]  # restarted after the alarm at sample 3
    assert test.onset == 2 and test.threshold == pytest.approx(math.log(400.0))
    with_gap = np.insert(x, 2, np.nan, axis=0)
    assert cusum_alarms(with_gap, 2.0, 0.01) == [(4, 3)]
    assert test.update(None) is False and test.update([np.nan, 0.0]) is False


# ---- the false-alarm bound and the delay -------------------------------------------------
@pytest.mark.parametrize("shift, rate", [(2.0, 1e-2), (1.0, 1e-3), (0.5, 1e-2)])
def test_null_alarm_rate_is_below_its_bound(shift, rate):
    """200 000 seeded N(0, I) samples (2-d): expected alarms per sample <= rate (Ville's
    inequality per start and sign, a union over the four statistics)."""
    x = np.random.default_rng(7).standard_normal((200_000, 2))
    assert len(cusum_alarms(x, shift, rate)) <= rate * len(x)


def test_alarm_within_a_bounded_delay_of_a_known_shift():
    """A shift of 3 std in one component from sample 100 on, tuned for 2 at rate 0.01: the
    increments then have mean 2 * 3 - 2 = 4 and std 2 against a threshold of 5.99, so the
    alarm comes after ~1.5 shifted samples; over 200 seeded runs within 5 of the change."""
    delays = []
    for seed in range(200):
        x = np.random.default_rng(seed).standard_normal((130, 2))
        x[100:, 1] += 3.0
        after = [row for row, _ in cusum_alarms(x, 2.0, 0.01) if row >= 100]
        delays.append(after[0] - 100)
    assert max(delays) <= 5
    assert np.median(delays) <= 2


def test_bad_arguments_name_themselves():
    for kwargs, name in (({"shift": 0.0, "false_alarm_rate": 0.1}, "shift"),
                         ({"shift": 1.0, "false_alarm_rate": 1.0}, "false_alarm_rate"),
                         ({"shift": 1.0, "false_alarm_rate": 0.1, "dim": 0}, "dim")):
        with pytest.raises(ValueError, match=f"^{name}:"):
            Cusum(**kwargs)
    with pytest.raises(ValueError, match="^x:"):
        Cusum(1.0, 0.1, dim=2).update([1.0])


# ---- the goal from one straight track ----------------------------------------------------------
def _foot(point, origin, direction):
    u = np.asarray(direction, dtype=float) / np.hypot(*direction)
    return origin + float((np.asarray(point) - origin) @ u) * u


def test_goal_on_track_is_the_foot_of_the_prior():
    start, goal, prior = np.array([1.0, 1.0]), np.array([14.0, 8.0]), np.array([12.0, 12.0])
    u = (goal - start) / np.hypot(*(goal - start))
    exact = start + np.outer(np.arange(20) * 0.06, u)  # 20 samples, 1.14 m of track
    expected = _foot(prior, start, u)  # by hand: the prior's projection on the track's line
    np.testing.assert_allclose(goal_on_track(exact, prior), expected, atol=1e-9)
    # sigma 0.02: the line's direction has std sigma sqrt(12 / n) / L = 0.0136 rad, ~0.16 m at
    # the ~12 m to the estimate; 50 seeded tracks stay within 0.6 m (about 4 std)
    errors = [np.hypot(*(goal_on_track(exact + np.random.default_rng(s).normal(0, 0.02, (20, 2)),
                                       prior) - expected)) for s in range(50)]
    assert max(errors) < 0.6 and np.sqrt(np.mean(np.square(errors))) < 0.3


def test_goal_on_track_checks_its_input():
    track = np.column_stack([np.arange(5.0), np.zeros(5)])
    track[2] = np.nan  # skipped
    np.testing.assert_allclose(goal_on_track(track, [7.0, 3.0]), [7.0, 0.0], atol=1e-12)
    with pytest.raises(ValueError, match="^positions: need at least three"):
        goal_on_track(track[:3], [7.0, 3.0])
    with pytest.raises(ValueError, match="^prior:"):
        goal_on_track(track, [7.0, np.inf])
    with pytest.raises(ValueError, match="^positions: points do not spread"):
        goal_on_track(np.ones((5, 2)), [7.0, 3.0])


# ---- the prediction covariance -------------------------------------------------------------------
def test_prediction_covariance_by_hand():
    """Constant velocity, dt 0.1: P_n = F^n P F^nT (+ sum_k F^k Q F^kT with process noise), the
    tracker left as it was."""
    dt, q = 0.1, 0.5
    kf = ConstantVelocityKF(dt, 0.02, q)
    kf.set_state([0.0, 0.0, 1.0, 0.5], np.diag([0.01, 0.02, 0.03, 0.04]))
    before_x, before_p = kf.x.copy(), kf.P.copy()
    F = np.eye(4)
    F[0, 2] = F[1, 3] = dt
    Q = Q_discrete_white_noise(2, dt=dt, var=q, block_size=2, order_by_dim=False)
    carried, noise = before_p, np.zeros((4, 4))
    for _ in range(5):
        carried, noise = F @ carried @ F.T, F @ noise @ F.T + Q
    np.testing.assert_allclose(kf.prediction_covariance(5, process_noise=False), carried,
                               rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(kf.prediction_covariance(5), carried + noise, rtol=1e-12,
                               atol=1e-15)
    np.testing.assert_array_equal(kf.x, before_x)
    np.testing.assert_array_equal(kf.P, before_p)
    with pytest.raises(ValueError, match="^steps:"):
        ConstantVelocityKF(dt, 0.02, q).prediction_covariance(1)
