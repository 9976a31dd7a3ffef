"""The innovation gate (NIS, chi-square threshold, rejection and re-initialisation) and the
trackers' prediction through gaps, against numbers computed by hand."""

import math

import numpy as np
import pytest
from filterpy.common import Q_discrete_white_noise

from estimation import ConstantVelocityKF, UnicycleUKF, gate_threshold, nis, unicycle_step
from estimation.synthetic import DT, SIGMA


def test_nis_by_hand():
    S = np.array([[4.0, 1.0], [1.0, 2.0]])  # S^-1 = [[2, -1], [-1, 4]] / 7
    assert nis([1.0, -1.0], S) == pytest.approx((2 + 2 + 4) / 7, rel=1e-14)
    assert nis([2.0, 0.0], np.eye(2) * 4.0) == pytest.approx(1.0, rel=1e-14)
    with pytest.raises(ValueError, match="^S:"):
        nis([1.0, 2.0], np.eye(3))


def test_gate_threshold_is_the_chi2_quantile():
    # 2 dof: F(x) = 1 - exp(-x / 2), so the p-quantile is -2 ln(1 - p)
    for p in (0.9, 0.99, 0.999):
        assert gate_threshold(p) == pytest.approx(-2.0 * math.log(1.0 - p), rel=1e-12)
    assert gate_threshold(0.999, dof=1) == pytest.approx(10.827566, rel=1e-6)
    for bad in (0.0, 1.0, 1.5, float("nan")):
        with pytest.raises(ValueError, match="^probability:"):
            gate_threshold(bad)
    with pytest.raises(ValueError, match="^gate:"):
        ConstantVelocityKF(DT, SIGMA, q=0.05, gate=1.0)
    with pytest.raises(ValueError, match="^reinit_after:"):
        UnicycleUKF(DT, SIGMA, 0.1, 0.1, gate=0.999, reinit_after=2)


def _tracked(gate=0.999, p=1e-4, v=1e-2, q=0.05):
    """A CV tracker at the origin moving at (1, 0), then predicted one period; the position
    variance of the innovation S = p + dt^2 v + q dt^4 / 4 + sigma^2 per axis, by hand."""
    kf = ConstantVelocityKF(DT, SIGMA, q=q, gate=gate)
    kf.set_state([0.0, 0.0, 1.0, 0.0], np.diag([p, p, v, v]))
    kf.predict()
    s_pos = p + DT**2 * v + q * DT**4 / 4 + SIGMA**2
    return kf, s_pos


def test_gate_rejects_twenty_sigma_and_accepts_one_sigma():
    kf, s_pos = _tracked()
    y, S = kf.innovation([DT, 0.0])
    np.testing.assert_allclose(S, s_pos * np.eye(2), rtol=1e-12, atol=1e-18)
    assert y.tolist() == [0.0, 0.0]
    sd = math.sqrt(s_pos)
    outlier = [DT + 20.0 * sd, 0.0]
    assert kf.nis_of(outlier) == pytest.approx(400.0, rel=1e-9)
    assert not kf.accepts(outlier)
    before = kf.x
    kf.update(outlier)
    assert kf.accepted is False and kf.n_rejected == 1 and kf.nis == pytest.approx(400.0)
    np.testing.assert_array_equal(kf.x, before)  # not fused

    kf, _ = _tracked()
    good = [DT + sd, 0.0]
    assert kf.nis_of(good) == pytest.approx(1.0, rel=1e-9) and kf.accepts(good)
    kf.update(good)
    assert kf.accepted is True and kf.n_rejected == 0
    # the Kalman update moves x toward z by the gain P_pos / S = 1 - sigma^2 / S
    assert kf.x[0] == pytest.approx(DT + sd * (1.0 - SIGMA**2 / s_pos), rel=1e-9)


def test_without_gate_every_measurement_is_fused():
    kf, s_pos = _tracked(gate=None)
    kf.update([DT + 20.0 * math.sqrt(s_pos), 0.0])
    assert kf.accepted is True and kf.gate is None and math.isnan(kf.nis)


def test_a_run_of_rejections_reinitialises_on_the_new_track():
    """A real step of 1 m (50 sigma) sideways: the first two samples after it are rejected,
    the third re-initialises from the last two (exact finite differences), and the tracker
    then follows the new track; an isolated outlier never re-initialises it."""
    kf = ConstantVelocityKF(DT, SIGMA, q=0.05, gate=0.999, reinit_after=3)
    truth = lambda k: np.array([k * DT * 1.0, 0.0 if k < 30 else 1.0])  # noqa: E731
    for k in range(30):
        kf.predict()
        kf.update(truth(k))
    assert kf.n_rejected == 0
    outcome = []
    for k in range(30, 40):
        kf.predict()
        kf.update(truth(k))
        outcome.append(kf.accepted)
        if k == 32:  # re-initialised from the samples of steps 31 and 32
            np.testing.assert_allclose(kf.x, [32 * DT, 1.0, 1.0, 0.0], atol=1e-12)
    assert outcome[:3] == [False, False, False] and all(outcome[3:])
    assert kf.n_rejected == 3 and kf.n_reinit == 1

    kf = ConstantVelocityKF(DT, SIGMA, q=0.05, gate=0.999)
    for k in range(60):
        kf.predict()
        kf.update(truth(0) + [k * DT, 0.0] + ([0.0, 1.0] if k % 10 == 5 else [0.0, 0.0]))
    assert kf.n_rejected == 6 and kf.n_reinit == 0  # k = 5, 15, ..., 55


def test_batch_filter_marks_the_gated_rows():
    rng = np.random.default_rng(5)
    n = 2000
    truth = np.c_[0.4 * np.arange(n) * DT, 0.3 * np.arange(n) * DT]
    z = truth + rng.normal(0.0, SIGMA, (n, 2))
    outliers = np.zeros(n, dtype=bool)
    outliers[5 + rng.choice(n - 5, 40, replace=False)] = True
    angle = rng.uniform(0.0, 2 * np.pi, outliers.sum())
    z[outliers] += 20 * SIGMA * np.c_[np.cos(angle), np.sin(angle)]
    kf = ConstantVelocityKF(DT, SIGMA, q=0.05, gate=0.999)
    states, _ = kf.smooth(z)
    assert kf.rejected.shape == (n,)
    assert kf.rejected[outliers].all()  # each 20-sigma outlier is gated out
    # false rejections of consistent samples: about 1 - 0.999 of them (binomial, 4 sd)
    false = kf.rejected[~outliers].sum()
    m = (~outliers).sum()
    assert false <= 0.001 * m + 4 * math.sqrt(0.001 * m) + 1
    assert np.sqrt(np.mean(np.sum((states[1:, :2] - truth[1:]) ** 2, axis=1))) < SIGMA


@pytest.mark.parametrize("gap", [1, 5, 17])
def test_cv_prediction_through_a_gap_is_the_straight_line(gap):
    """k missing samples: x_k = x_0 + k dt v_0, v unchanged, P = F^k P F^kT + sum of Q."""
    x0 = np.array([1.0, -2.0, 0.4, 0.3])
    P0 = np.diag([1e-4, 2e-4, 1e-3, 3e-3])
    kf = ConstantVelocityKF(DT, SIGMA, q=0.05, gate=0.999)
    kf.set_state(x0, P0)
    for _ in range(gap):
        kf.predict()
        kf.update(None)
        assert kf.accepted is None
    t = gap * DT
    np.testing.assert_allclose(kf.x, [1.0 + 0.4 * t, -2.0 + 0.3 * t, 0.4, 0.3], rtol=0,
                               atol=1e-12)
    F = np.eye(4)
    F[0, 2] = F[1, 3] = DT
    Q = Q_discrete_white_noise(2, dt=DT, var=0.05, block_size=2, order_by_dim=False)
    P = P0
    for _ in range(gap):
        P = F @ P @ F.T + Q
    np.testing.assert_allclose(kf.P, P, rtol=1e-12)


def test_batch_filter_predicts_through_nan_rows():
    """Exact straight-line samples, then NaN rows: the filtered positions in the gap are
    the last estimate carried at its velocity (closed form)."""
    n, gap = 60, 12
    truth = np.c_[0.5 * np.arange(n) * DT, -0.2 * np.arange(n) * DT]
    z = truth.copy()
    z[n - gap:] = np.nan
    states, _ = ConstantVelocityKF(DT, SIGMA, q=0.05).filter(z)
    last = states[n - gap - 1]
    for j in range(1, gap + 1):
        np.testing.assert_allclose(states[n - gap - 1 + j, :2], last[:2] + j * DT * last[2:],
                                   rtol=0, atol=1e-12)
    np.testing.assert_allclose(states[-1, :2], truth[-1], atol=1e-9)  # the truth is a line


def test_ukf_prediction_through_a_gap_follows_the_arc():
    """A unicycle state with a tiny covariance: k predictions land on the exact arc."""
    x0 = np.array([0.0, 0.0, 0.3, 0.6, 0.5])
    ukf = UnicycleUKF(DT, SIGMA, 1e-12, 1e-12, gate=0.999)
    ukf.set_state(x0, np.eye(5) * 1e-14)
    x = x0
    for _ in range(10):
        ukf.predict()
        ukf.update(None)
        x = unicycle_step(x, DT)
    # the arc in closed form: the centre is (v / omega) to the left of the start
    r, th = 0.6 / 0.5, 0.3 + 0.5 * 10 * DT
    arc = [r * (math.sin(th) - math.sin(0.3)), r * (math.cos(0.3) - math.cos(th))]
    np.testing.assert_allclose(ukf.x[:2], arc, atol=1e-9)
    np.testing.assert_allclose(ukf.x, x, atol=1e-9)
