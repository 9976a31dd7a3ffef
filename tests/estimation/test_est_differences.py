"""finite_difference (eq. 10) against closed forms."""

import numpy as np
import pytest

from estimation import finite_difference


def test_straight_line_constant_speed():
    dt, n = 0.1, 30
    velocity = np.array([0.3, -0.4])
    p = np.array([1.0, 2.0]) + np.arange(n)[:, None] * dt * velocity
    fd = finite_difference(p, dt)
    assert np.isnan(fd.vx[0]) and np.isnan(fd.v[0]) and np.isnan(fd.theta[0])
    assert np.isnan(fd.a[:2]).all() and np.isnan(fd.omega[:2]).all()
    np.testing.assert_allclose(fd.vx[1:], 0.3, atol=1e-12)
    np.testing.assert_allclose(fd.vy[1:], -0.4, atol=1e-12)
    np.testing.assert_allclose(fd.v[1:], 0.5, atol=1e-12)
    np.testing.assert_allclose(fd.theta[1:], np.arctan2(-0.4, 0.3), atol=1e-12)
    np.testing.assert_allclose(fd.a[2:], 0.0, atol=1e-9)
    np.testing.assert_allclose(fd.omega[2:], 0.0, atol=1e-9)


@pytest.mark.parametrize("omega", [0.7, -0.7])
def test_circle_closed_form(omega):
    # p_k = c + R (cos(w t_k), sin(w t_k)): each chord has length 2 R sin(|w| dt / 2) and the
    # direction of the tangent at the chord's midpoint, so theta_k = w t_k - w dt / 2 +- pi/2.
    dt, n, radius = 0.1, 200, 1.5  # 200 samples: more than two full turns
    centre = np.array([-2.0, 3.0])
    t = np.arange(n) * dt
    p = centre + radius * np.c_[np.cos(omega * t), np.sin(omega * t)]
    fd = finite_difference(p, dt)
    speed = 2.0 * radius * np.sin(abs(omega) * dt / 2.0) / dt
    np.testing.assert_allclose(fd.v[1:], speed, rtol=1e-12)
    theta = omega * t - omega * dt / 2.0 + np.sign(omega) * np.pi / 2.0
    offset = fd.theta[1] - theta[1]
    assert abs(np.mod(offset + np.pi, 2 * np.pi) - np.pi) < 1e-12
    np.testing.assert_allclose(fd.theta[1:], theta[1:] + offset, atol=1e-9)  # unwrapped
    np.testing.assert_allclose(fd.omega[2:], omega, rtol=1e-9)
    np.testing.assert_allclose(fd.a[2:], 0.0, atol=1e-9)
    np.testing.assert_allclose(fd.vx[1:], speed * np.cos(theta[1:]), atol=1e-12)
    np.testing.assert_allclose(fd.vy[1:], speed * np.sin(theta[1:]), atol=1e-12)


def test_result_is_frozen_and_read_only():
    p = np.c_[np.arange(5.0), np.zeros(5)]
    fd = finite_difference(p, 1.0)
    with pytest.raises(AttributeError):
        fd.v = np.zeros(5)
    with pytest.raises(ValueError):
        fd.v[1] = 3.0
    assert all(getattr(fd, k).shape == (5,) for k in ("vx", "vy", "v", "theta", "a", "omega"))
