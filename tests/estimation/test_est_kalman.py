"""ConstantVelocityKF: accuracy against finite differences, consistency (NEES), steady-state
gain (control.dlqe), RTS smoother, missing samples."""

import numpy as np
import pytest

from estimation import ConstantVelocityKF, finite_difference, steady_state_gain
from estimation.synthetic import DT, SIGMA, averaged_nees, dwna_track, rmse


def test_velocity_rmse_beats_finite_differences():
    rng = np.random.default_rng(1)
    n = 200
    truth = np.zeros((n, 4))
    truth[:, 2:] = [0.6 * np.cos(0.8), 0.6 * np.sin(0.8)]
    truth[:, :2] = np.arange(n)[:, None] * DT * truth[0, 2:]
    z = truth[:, :2] + rng.normal(0.0, SIGMA, (n, 2))
    states, _ = ConstantVelocityKF(DT, SIGMA, q=1e-3).filter(z)
    fd = finite_difference(z, DT)
    fd_v = np.c_[fd.vx, fd.vy]
    rmse_kf = rmse(states[1:, 2:], truth[1:, 2:])
    rmse_fd = rmse(fd_v[1:], truth[1:, 2:])
    assert rmse_kf <= rmse_fd / 3.0, (rmse_kf, rmse_fd)


def test_average_nees_inside_95_band():
    anees, low, high = averaged_nees()
    inside = np.mean((anees >= low) & (anees <= high))
    assert inside >= 0.85, (inside, anees.min(), anees.max(), low, high)
    assert low <= anees.mean() <= high


@pytest.mark.parametrize("model", ["cv", "ca"])
def test_steady_state_gain_equals_dlqe(model):
    kf = ConstantVelocityKF(DT, SIGMA, q=0.1, model=model)
    kf.set_state(np.zeros(kf.dim_x), np.eye(kf.dim_x))
    for _ in range(3000):
        kf.predict()
        kf.update(np.zeros(2))
    gain = steady_state_gain(DT, SIGMA, 0.1, model=model)
    assert gain.shape == (kf.dim_x, 2)
    assert np.abs(kf.gain - gain).max() <= 1e-6
    np.testing.assert_allclose(kf.steady_state_gain(), gain)


def test_smoother_beats_filter():
    rng = np.random.default_rng(7)
    truth = dwna_track(rng, 300, q=0.05)
    z = truth[:, :2] + rng.normal(0.0, SIGMA, (300, 2))
    kf = ConstantVelocityKF(DT, SIGMA, q=0.05)
    filtered, fcov = kf.filter(z)
    smoothed, scov = kf.smooth(z)
    assert smoothed.shape == (300, 4) and scov.shape == (300, 4, 4)
    for sl in (slice(0, 2), slice(2, 4)):
        assert rmse(smoothed[1:, sl], truth[1:, sl]) < 0.8 * rmse(filtered[1:, sl], truth[1:, sl])
    # smoothed variances never exceed filtered ones
    s_var = np.diagonal(scov[1:], axis1=1, axis2=2)
    f_var = np.diagonal(fcov[1:], axis1=1, axis2=2)
    assert np.all(s_var <= f_var + 1e-15)


def test_twenty_percent_dropped_samples():
    rng = np.random.default_rng(3)
    n = 400
    truth = dwna_track(rng, n, q=0.05)
    z = truth[:, :2] + rng.normal(0.0, SIGMA, (n, 2))
    dropped = np.zeros(n, dtype=bool)
    dropped[2 + rng.choice(n - 2, n // 5, replace=False)] = True  # exactly 20%, not the first 2
    z[dropped] = np.nan
    for method in ("filter", "smooth"):
        states, covs = getattr(ConstantVelocityKF(DT, SIGMA, q=0.05), method)(z)
        assert np.isfinite(states[1:]).all() and np.isfinite(covs[1:]).all()
        assert rmse(states[1:, :2], truth[1:, :2]) < 2.0 * SIGMA
        assert rmse(states[1:, 2:], truth[1:, 2:]) < 0.2  # FD noise alone is ~0.28
    # missing rows only predict: the covariance grows across a gap
    k = int(np.flatnonzero(dropped[10:])[0]) + 10
    states, covs = ConstantVelocityKF(DT, SIGMA, q=0.05).filter(z)
    assert np.trace(covs[k]) > np.trace(covs[k - 1])


def test_online_equals_batch_and_two_point_init():
    rng = np.random.default_rng(11)
    z = dwna_track(rng, 50, q=0.05)[:, :2] + rng.normal(0.0, SIGMA, (50, 2))
    z[[5, 6, 20]] = np.nan
    batch, bcov = ConstantVelocityKF(DT, SIGMA, q=0.05).filter(z)
    kf = ConstantVelocityKF(DT, SIGMA, q=0.05)
    assert not kf.initialized and np.isnan(kf.x).all()
    for k, row in enumerate(z):
        if k:
            kf.predict()
        kf.update(None if np.isnan(row).any() else row)
        if k == 1:  # two-point initialisation: exact finite differences
            np.testing.assert_allclose(kf.x, np.r_[z[1], (z[1] - z[0]) / DT])
        np.testing.assert_allclose(kf.x, batch[k], equal_nan=True)
    np.testing.assert_allclose(kf.P, bcov[-1])
    assert np.isnan(batch[0]).all()


def test_constant_acceleration_model_tracks_a_parabola():
    rng = np.random.default_rng(5)
    n = 300
    t = np.arange(n) * DT
    acc = np.array([0.2, -0.1])
    pos = np.outer(t, [0.5, 0.5]) + 0.5 * np.outer(t**2, acc)
    z = pos + rng.normal(0.0, SIGMA, (n, 2))
    states, covs = ConstantVelocityKF(DT, SIGMA, q=1e-4, model="ca").filter(z)
    assert states.shape == (n, 6) and covs.shape == (n, 6, 6)
    assert np.isnan(states[:2]).all() and np.isfinite(states[2:]).all()
    np.testing.assert_allclose(states[-50:, 4:].mean(axis=0), acc, atol=0.03)
    cv, _ = ConstantVelocityKF(DT, SIGMA, q=1e-4).filter(z)
    assert rmse(states[100:, :2], pos[100:]) < rmse(cv[100:, :2], pos[100:])
