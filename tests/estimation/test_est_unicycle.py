"""UnicycleUKF on circular tracks: heading accuracy, angle wrapping, smoother, missing data."""

import numpy as np
import pytest

from estimation import UnicycleUKF, unicycle_step
from estimation.synthetic import DT, SPEED, angle_error, circle_track


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_heading_error_small_after_convergence(seed, direction):
    rng = np.random.default_rng(seed)
    sigma, n = 0.01, 500  # the heading crosses +-pi several times on the way
    pos, heading, omega = circle_track(n, direction=direction)
    z = pos + rng.normal(0.0, sigma, pos.shape)
    states, covs = UnicycleUKF(DT, sigma, q_v=1e-3, q_omega=1e-3).filter(z)
    assert states.shape == (n, 5) and covs.shape == (n, 5, 5)
    assert np.isnan(states[:2]).all() and np.isfinite(states[2:]).all()
    err = np.degrees(angle_error(states[100:, 2], heading[100:]))
    assert err.max() < 3.0, err.max()
    assert np.all((states[2:, 2] > -np.pi) & (states[2:, 2] <= np.pi))
    assert abs(states[-1, 3] - SPEED) < 0.03 and abs(states[-1, 4] - omega) < 0.03


def test_smoother_beats_filter():
    rng = np.random.default_rng(21)
    sigma, n = 0.02, 400
    pos, heading, _ = circle_track(n)
    z = pos + rng.normal(0.0, sigma, pos.shape)
    ukf = UnicycleUKF(DT, sigma, q_v=1e-2, q_omega=1e-2)
    filtered, _ = ukf.filter(z)
    smoothed, scov = ukf.smooth(z)
    assert np.isfinite(smoothed[2:]).all() and np.isfinite(scov[2:]).all()
    rmse_f = np.sqrt(np.mean(np.sum((filtered[50:, :2] - pos[50:]) ** 2, axis=1)))
    rmse_s = np.sqrt(np.mean(np.sum((smoothed[50:, :2] - pos[50:]) ** 2, axis=1)))
    assert rmse_s < 0.8 * rmse_f, (rmse_s, rmse_f)
    head_f = np.sqrt(np.mean(angle_error(filtered[50:, 2], heading[50:]) ** 2))
    head_s = np.sqrt(np.mean(angle_error(smoothed[50:, 2], heading[50:]) ** 2))
    assert head_s < head_f
    assert np.all(np.abs(smoothed[2:, 2]) <= np.pi)


def test_dropped_samples_still_filter():
    rng = np.random.default_rng(8)
    sigma, n = 0.01, 400
    pos, heading, _ = circle_track(n)
    z = pos + rng.normal(0.0, sigma, pos.shape)
    dropped = np.zeros(n, dtype=bool)
    dropped[3 + rng.choice(n - 3, n // 5, replace=False)] = True  # exactly 20%, not the first 3
    z[dropped] = np.nan
    states, covs = UnicycleUKF(DT, sigma, q_v=1e-3, q_omega=1e-3).filter(z)
    assert np.isfinite(states[2:]).all() and np.isfinite(covs[2:]).all()
    assert np.sqrt(np.mean(np.sum((states[2:, :2] - pos[2:]) ** 2, axis=1))) < 2.0 * sigma
    assert np.degrees(angle_error(states[100:, 2], heading[100:])).max() < 5.0


def test_unicycle_step_is_exact_on_an_arc_and_a_line():
    x = np.array([1.0, 2.0, 0.4, 0.6, 0.3])
    y = unicycle_step(x, 1.0)
    centre = x[:2] + (x[3] / x[4]) * np.array([-np.sin(x[2]), np.cos(x[2])])
    np.testing.assert_allclose(np.linalg.norm(y[:2] - centre), x[3] / x[4], rtol=1e-12)
    np.testing.assert_allclose(y[2], 0.7)
    straight = unicycle_step(np.array([0.0, 0.0, np.pi, 2.0, 0.0]), 0.5)
    np.testing.assert_allclose(straight[:3], [-1.0, 0.0, np.pi], atol=1e-12)


def test_backwards_state_is_mapped_to_forward():
    ukf = UnicycleUKF(DT, 0.01, 1e-3, 1e-3)
    ukf.set_state([0.0, 0.0, 0.5, -0.6, 0.1], np.diag([1e-4, 1e-4, 1e-2, 1e-2, 1e-2]))
    np.testing.assert_allclose(ukf.x[2:4], [0.5 - np.pi, 0.6])


def test_far_from_the_origin():
    # UTM-like coordinates: the same record shifted by ~5e6 m filters the same, up to the
    # rounding of the shifted coordinates. Each step rounds them to ulp(|shift|) (9.3e-10 m
    # at 5.5e6 m); heading, speed and turn rate come from differences of sigma points about
    # sigma apart, so each step's rounding reaches them as at most ulp / sigma, and n steps
    # add up to at most n ulp / sigma (1.9e-5 here; a BLAS kernel's summation order decides
    # where in that range a machine lands: 1.1e-6 was seen).
    rng = np.random.default_rng(2)
    n, sigma = 200, 0.01
    pos, heading, _ = circle_track(n)
    z = pos + rng.normal(0.0, sigma, pos.shape)
    shift = np.array([4.0e5, 5.5e6])
    tol = n * np.spacing(np.abs(shift).max()) / sigma
    near, _ = UnicycleUKF(DT, sigma, 1e-3, 1e-3).filter(z)
    far, _ = UnicycleUKF(DT, sigma, 1e-3, 1e-3).filter(z + shift)
    np.testing.assert_allclose(far[2:, :2] - shift, near[2:, :2], rtol=0, atol=tol)
    np.testing.assert_allclose(far[2:, 2:], near[2:, 2:], rtol=0, atol=tol)
