"""Unscented Kalman tracker for non-holonomic (unicycle) victims (filterpy)."""

from __future__ import annotations

import math

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter
from numpy.typing import NDArray
from scipy.linalg import LinAlgError, cholesky

from estimation import _checks
from estimation._angles import circular_mean, wrap
from estimation._tracker import Tracker

_THETA = 2  # index of the heading in the state [x, y, theta, v, omega]
_V = 3  # index of the speed
_OMEGA = 4  # index of the turn rate
_TWO_PI = 2.0 * math.pi


def _wrap1(angle: float) -> float:
    """Wrap one angle (rad) to (-pi, pi] (Python's float modulo is floor-based)."""
    return math.pi - (math.pi - angle) % _TWO_PI


def unicycle_step(state: NDArray[np.float64], dt: float) -> NDArray[np.float64]:
    """Exact unicycle motion of ``[x, y, theta, v, omega]`` over ``dt`` at constant v, omega
    (an arc; a straight line if omega = 0); the heading is wrapped to (-pi, pi]."""
    x, y, theta, v, omega = np.asarray(state, dtype=float).tolist()
    half = 0.5 * omega * dt
    chord = v * dt * (math.sin(half) / half if abs(half) > 1e-9 else 1.0 - half * half / 6.0)
    return np.array(
        [
            x + chord * math.cos(theta + half),
            y + chord * math.sin(theta + half),
            _wrap1(theta + omega * dt),
            v,
            omega,
        ]
    )


def _residual_x(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    d = np.subtract(a, b)
    d[_THETA] = _wrap1(float(d[_THETA]))
    return d


def _state_add(x: NDArray[np.float64], dx: NDArray[np.float64]) -> NDArray[np.float64]:
    s = np.add(x, dx)
    s[_THETA] = _wrap1(float(s[_THETA]))
    return s


def _mean_x(sigmas: NDArray[np.float64], weights: NDArray[np.float64]) -> NDArray[np.float64]:
    m = weights @ sigmas
    m[_THETA] = circular_mean(sigmas[:, _THETA], weights)
    return m


def _sqrt_psd(P: NDArray[np.float64]) -> NDArray[np.float64]:
    """Upper factor U with U^T U = P (Cholesky; eigen-decomposition with clipped eigenvalues if
    rounding made P indefinite)."""
    try:
        return cholesky(P)
    except LinAlgError:
        lam, vec = np.linalg.eigh(0.5 * (P + P.T))
        return np.sqrt(np.clip(lam, 0.0, None))[:, None] * vec.T


def _hx(state: NDArray[np.float64]) -> NDArray[np.float64]:
    return state[:2]


def _three_point_state(
    zs: NDArray[np.float64], gaps: tuple[int, int], dt: float
) -> NDArray[np.float64]:
    """Unicycle state at ``zs[2]`` from three positions (two chords spanning ``gaps`` periods)."""
    d1 = zs[1] - zs[0]
    d2 = zs[2] - zs[1]
    th1 = np.arctan2(d1[1], d1[0])
    th2 = np.arctan2(d2[1], d2[0])
    t2 = gaps[1] * dt
    omega = _wrap1(th2 - th1) / (0.5 * (gaps[0] + gaps[1]) * dt)
    half = 0.5 * omega * t2
    # chord = v t sin(half) / half on an arc; the factor is >= 2/pi for |half| <= pi/2
    factor = max(float(np.sinc(half / np.pi)), 2.0 / np.pi)
    v = float(np.hypot(d2[0], d2[1])) / (t2 * factor)
    return np.array([zs[2, 0], zs[2, 1], _wrap1(th2 + half), v, omega])


class UnicycleUKF(Tracker):
    """Unscented Kalman tracker of a unicycle victim from noisy positions.

    State ``[x, y, theta, v, omega]`` (length, length, rad, length/s, rad/s), exact arc motion
    over each period, measurements ``[x, y]`` with noise ``sigma^2`` per axis. Process noise: white
    tangential acceleration of variance ``q_v`` (length^2/s^4) and white angular acceleration of
    variance ``q_omega`` (rad^2/s^4) per period (``Q_discrete_white_noise`` on (v) and
    (theta, omega); positions get the isotropic part ``q_v dt^4 / 4``). Residuals and means of
    the heading are angle-aware (wrapped differences, circular mean of the sigma points); the
    reported heading lies in (-pi, pi]. Initialises itself from the first three measurements
    (heading and speed from the last chord, turn rate from the two chords; covariance from the
    linearised map plus the process noise over the window), the turn rate fused with the prior
    ``omega ~ N(0, omega_std^2)`` (default ``omega_std = 0.1 / dt``, i.e. 0.1 rad of heading
    change per period) because three noisy points say little about it. The heading is only
    observable while the victim moves, so a victim that starts at rest should be initialised
    with :meth:`set_state`. The victim is taken to drive forward: a state with ``v < 0`` is
    replaced by the equivalent ``(theta + pi, -v)``. ``gate`` and ``reinit_after`` (>= 3): the
    innovation gate of :class:`~estimation._tracker.Tracker` (off by default).
    """

    state_names = ("x", "y", "theta", "v", "omega")
    n_init = 3

    def __init__(
        self,
        dt: float,
        sigma: float,
        q_v: float,
        q_omega: float,
        *,
        alpha: float = 0.1,
        beta: float = 2.0,
        kappa: float = 0.0,
        omega_std: float | None = None,
        gate: float | None = None,
        reinit_after: int = 3,
    ) -> None:
        super().__init__(dt, sigma, gate=gate, reinit_after=reinit_after)
        self._omega_std = (
            0.1 / self._dt if omega_std is None else _checks.positive(omega_std, "omega_std")
        )
        self._q_v = _checks.nonnegative(q_v, "q_v")
        self._q_omega = _checks.nonnegative(q_omega, "q_omega")
        points = MerweScaledSigmaPoints(
            5,
            alpha=_checks.positive(alpha, "alpha"),
            beta=_checks.nonnegative(beta, "beta"),
            kappa=float(kappa),
            sqrt_method=_sqrt_psd,
            subtract=_residual_x,
        )
        ukf = UnscentedKalmanFilter(
            dim_x=5,
            dim_z=2,
            dt=self._dt,
            hx=_hx,
            fx=unicycle_step,
            points=points,
            x_mean_fn=_mean_x,
            residual_x=_residual_x,
            state_add=_state_add,
        )
        ukf.Q = self.process_noise()
        ukf.R = self._sigma**2 * np.eye(2)
        self._engine = ukf

    @property
    def ukf(self) -> UnscentedKalmanFilter:
        """The underlying ``filterpy`` filter."""
        return self._engine

    def process_noise(self) -> NDArray[np.float64]:
        """The constant process-noise covariance Q (5, 5) described in the class docstring."""
        dt = self._dt
        Q = np.zeros((5, 5))
        Q[0, 0] = Q[1, 1] = self._q_v * dt**4 / 4.0
        Q[3, 3] = self._q_v * dt**2
        Q[np.ix_([2, 4], [2, 4])] = Q_discrete_white_noise(2, dt=dt, var=self._q_omega)
        return Q

    def _normalize(self) -> None:
        ukf = self._engine
        P = 0.5 * (ukf.P + ukf.P.T)
        if ukf.x[_V] < 0.0:  # (theta, v) and (theta + pi, -v) describe the same motion
            ukf.x[_THETA] += np.pi
            ukf.x[_V] = -ukf.x[_V]
            P[_V, :] *= -1.0
            P[:, _V] *= -1.0
        ukf.x[_THETA] = wrap(ukf.x[_THETA])
        ukf.P = P

    def _initial_state(
        self, lags: NDArray[np.int64], zs: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        gaps = (int(lags[0] - lags[1]), int(lags[1]))
        x = _three_point_state(zs, gaps, self._dt)
        # central-difference Jacobian of the map (6 measurement numbers -> 5 states), in
        # coordinates relative to the newest point and with a step relative to the chords
        flat = (zs - zs[2]).reshape(-1)
        step = 1e-6 * max(float(np.abs(flat).max()), 1e-300)
        J = np.empty((5, 6))
        for i in range(6):
            e = np.zeros(6)
            e[i] = step
            hi = _three_point_state((flat + e).reshape(3, 2), gaps, self._dt)
            lo = _three_point_state((flat - e).reshape(3, 2), gaps, self._dt)
            J[:, i] = _residual_x(hi, lo) / (2.0 * step)
        P = self._sigma**2 * (J @ J.T) + int(lags[0]) * self._engine.Q
        # The three-point turn rate is far too noisy at realistic noise levels: fuse it with the
        # prior omega ~ N(0, omega_std^2) (a scalar Kalman update of a pseudo-measurement).
        k = P[:, _OMEGA] / (P[_OMEGA, _OMEGA] + self._omega_std**2)
        x = _state_add(x, -k * x[_OMEGA])
        P = P - np.outer(k, P[_OMEGA, :])
        return x, 0.5 * (P + P.T)

    def _rts(
        self, xs: NDArray[np.float64], ps: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        x, P, _ = self._engine.rts_smoother(xs, ps)
        x[:, _THETA] = wrap(x[:, _THETA])
        return x, 0.5 * (P + np.swapaxes(P, 1, 2))
