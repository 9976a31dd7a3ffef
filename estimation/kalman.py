"""Linear Kalman tracker for holonomic victims (filterpy) and its steady-state gain (control)."""

from __future__ import annotations

from typing import Literal

import numpy as np
from filterpy.common import Q_continuous_white_noise, Q_discrete_white_noise
from filterpy.kalman import KalmanFilter
from numpy.typing import NDArray

from estimation import _checks
from estimation._tracker import Tracker

Model = Literal["cv", "ca"]
Noise = Literal["discrete", "continuous"]

_ORDER = {"cv": 2, "ca": 3}  # number of kinematic derivatives per axis (incl. position)


def model_matrices(
    dt: float, sigma: float, q: float, model: Model = "cv", noise: Noise = "discrete"
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``(F, Q, H, R)`` of the constant-velocity (``"cv"``) or constant-acceleration (``"ca"``)
    model with state ``[x, y, vx, vy(, ax, ay)]``.

    ``noise="discrete"``: piecewise-constant white acceleration (cv) / jerk (ca) per period with
    variance ``q`` (length^2/s^4 for cv, length^2/s^6 for ca), ``Q_discrete_white_noise``.
    ``noise="continuous"``: continuous white noise of spectral density ``q``
    (length^2/s^3 for cv, length^2/s^5 for ca), ``Q_continuous_white_noise``.
    ``R = sigma^2 I`` (sigma in length units per axis).
    """
    dt = _checks.positive(dt, "dt")
    sigma = _checks.positive(sigma, "sigma")
    q = _checks.nonnegative(q, "q")
    order = _ORDER[_checks.choice(model, "model", _ORDER)]
    noise = _checks.choice(noise, "noise", ("discrete", "continuous"))  # type: ignore[assignment]
    block = np.eye(order)
    for i in range(order):
        for j in range(i + 1, order):
            block[i, j] = dt ** (j - i) / np.prod(np.arange(1, j - i + 1))
    F = np.kron(block, np.eye(2))
    if noise == "discrete":
        Q = Q_discrete_white_noise(order, dt=dt, var=q, block_size=2, order_by_dim=False)
    else:
        Q = Q_continuous_white_noise(
            order, dt=dt, spectral_density=q, block_size=2, order_by_dim=False
        )
    H = np.zeros((2, 2 * order))
    H[0, 0] = H[1, 1] = 1.0
    R = sigma**2 * np.eye(2)
    return F, np.asarray(Q, dtype=float), H, R


class ConstantVelocityKF(Tracker):
    """Kalman tracker of a holonomic victim from noisy positions (``filterpy.kalman.KalmanFilter``).

    State ``[x, y, vx, vy]`` (``model="cv"``) or ``[x, y, vx, vy, ax, ay]`` (``model="ca"``);
    process noise as in :func:`model_matrices` (``q`` is the white-noise acceleration variance
    per period for ``"cv"`` with the default ``noise="discrete"``); measurement noise
    ``sigma^2`` per axis. Initialises itself from the first 2 (cv) / 3 (ca) measurements by
    exact finite differences with their exact covariance (measurement and process noise).
    ``gate`` and ``reinit_after``: the innovation gate of :class:`~estimation._tracker.Tracker`
    (off by default; ``reinit_after`` >= 2 for cv, >= 3 for ca).

    >>> kf = ConstantVelocityKF(dt=0.1, sigma=0.02, q=0.05)
    >>> states, covs = kf.filter(positions)            # doctest: +SKIP
    """

    def __init__(
        self,
        dt: float,
        sigma: float,
        q: float,
        model: Model = "cv",
        noise: Noise = "discrete",
        *,
        gate: float | None = None,
        reinit_after: int = 3,
    ) -> None:
        self._model = _checks.choice(model, "model", _ORDER)
        order = _ORDER[self._model]
        self.state_names = ("x", "y", "vx", "vy", "ax", "ay")[: 2 * order]
        self.n_init = order
        super().__init__(dt, sigma, gate=gate, reinit_after=reinit_after)
        self._noise = _checks.choice(noise, "noise", ("discrete", "continuous"))
        self._q = _checks.nonnegative(q, "q")
        F, Q, H, R = model_matrices(self._dt, self._sigma, self._q, self._model, self._noise)
        kf = KalmanFilter(dim_x=2 * order, dim_z=2)
        kf.F, kf.Q, kf.H, kf.R = F, Q, H, R
        kf.x = np.zeros(2 * order)
        self._engine = kf
        self._Finv = np.linalg.inv(F)

    @property
    def model(self) -> str:
        """``"cv"`` or ``"ca"``."""
        return self._model

    @property
    def q(self) -> float:
        """Process-noise parameter (see :func:`model_matrices`)."""
        return self._q

    @property
    def kf(self) -> KalmanFilter:
        """The underlying ``filterpy`` filter (F, Q, H, R, K, ...)."""
        return self._engine

    def steady_state_gain(self) -> NDArray[np.float64]:
        """:func:`steady_state_gain` for this filter's parameters."""
        return steady_state_gain(self._dt, self._sigma, self._q, self._model, self._noise)

    def _initial_state(
        self, lags: NDArray[np.int64], zs: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        # z_j = H F^{-L_j} x_k + noise terms: invert the square stack for x_k (exact finite
        # differences), then propagate measurement noise and the process noise between samples.
        H, Q, Finv = self._engine.H, self._engine.Q, self._Finv
        powers = [np.linalg.matrix_power(Finv, int(lag)) for lag in range(int(lags.max()) + 2)]
        A = np.vstack([H @ powers[int(lag)] for lag in lags])
        J = np.linalg.inv(A)
        x = J @ zs.reshape(-1)
        P = self._sigma**2 * (J @ J.T)
        blocks = [J[:, 2 * j : 2 * j + 2] for j in range(len(lags))]
        for i in range(1, int(lags.max()) + 1):
            G = np.zeros_like(Q)
            for Jj, lag in zip(blocks, lags, strict=True):
                if lag >= i:
                    G -= Jj @ H @ powers[int(lag) - i + 1]
            P += G @ Q @ G.T
        return x, 0.5 * (P + P.T)

    def _rts(
        self, xs: NDArray[np.float64], ps: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        x, P, _, _ = self._engine.rts_smoother(xs, ps)
        return x, P


def steady_state_gain(
    dt: float,
    sigma: float,
    q: float,
    model: Model = "cv",
    noise: Noise = "discrete",
) -> NDArray[np.float64]:
    """Converged Kalman gain ``K`` (dim_x, 2) of :class:`ConstantVelocityKF`, via ``control.dlqe``.

    ``dlqe`` solves the prediction Riccati equation for the prior covariance ``P``; the returned
    update gain is ``K = P H^T (H P H^T + R)^-1``, the value filterpy's ``kf.K`` converges to
    (dlqe's own predictor gain is ``F K``). Requires ``q > 0``.
    """
    import control  # imported here: it pulls in matplotlib, which `import estimation` avoids

    q = _checks.positive(q, "q")
    F, Q, H, R = model_matrices(dt, sigma, q, model, noise)
    _, P, _ = control.dlqe(F, np.eye(F.shape[0]), H, Q, R)
    P = np.asarray(P, dtype=float)
    return P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
