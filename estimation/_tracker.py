"""Shared tracker machinery: lazy initialisation, missing samples, batch filter, smoother."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimation import _checks


class Tracker(ABC):
    """Base class of :class:`~estimation.ConstantVelocityKF` and :class:`~estimation.UnicycleUKF`.

    One call of :meth:`predict` advances the clock by one sample period ``dt``; :meth:`update`
    folds in the position measured at the current sample (``None`` or a NaN row: no measurement,
    predict only). Until ``n_init`` measurements have arrived the tracker buffers them; then it
    initialises itself at the latest of them (see :meth:`_initial_state`). :meth:`set_state`
    initialises it by hand instead.
    """

    #: names of the state components, in order
    state_names: tuple[str, ...] = ()
    #: number of measurements the automatic initialisation needs
    n_init: int = 2

    def __init__(self, dt: float, sigma: float) -> None:
        self._dt = _checks.positive(dt, "dt")
        self._sigma = _checks.positive(sigma, "sigma")
        self._engine: Any = None
        self._initialized = False
        self._step = 0
        self._pending: list[tuple[int, NDArray[np.float64]]] = []

    # ----------------------------------------------------------------- subclass hooks
    @abstractmethod
    def _initial_state(
        self, lags: NDArray[np.int64], zs: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """State and covariance at the newest of ``zs`` (shape (n_init, 2)); ``lags[i]`` is the
        number of sample periods from measurement i to the newest one (last lag is 0)."""

    def _normalize(self) -> None:  # noqa: B027 - optional hook, a no-op by default
        """Post-process the engine's state after each step (wrap angles, symmetrise P)."""

    @abstractmethod
    def _rts(
        self, xs: NDArray[np.float64], ps: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """RTS smoother over consecutive filtered states and covariances."""

    # ----------------------------------------------------------------- properties
    @property
    def dt(self) -> float:
        """Sample period (s)."""
        return self._dt

    @property
    def sigma(self) -> float:
        """Measurement noise std per axis (length units)."""
        return self._sigma

    @property
    def dim_x(self) -> int:
        """State dimension."""
        return len(self.state_names)

    @property
    def initialized(self) -> bool:
        """True once the state has been initialised (automatically or by :meth:`set_state`)."""
        return self._initialized

    @property
    def x(self) -> NDArray[np.float64]:
        """Current state estimate, shape (dim_x,); all NaN before initialisation."""
        if not self._initialized:
            return np.full(self.dim_x, np.nan)
        return np.array(self._engine.x, dtype=float).reshape(-1)

    @property
    def P(self) -> NDArray[np.float64]:  # noqa: N802 - filterpy's name
        """Current state covariance, shape (dim_x, dim_x); all NaN before initialisation."""
        if not self._initialized:
            return np.full((self.dim_x, self.dim_x), np.nan)
        return np.array(self._engine.P, dtype=float)

    @property
    def gain(self) -> NDArray[np.float64]:
        """Kalman gain of the last update, shape (dim_x, 2)."""
        return np.array(self._engine.K, dtype=float)

    # ----------------------------------------------------------------- online use
    def reset(self) -> None:
        """Forget the state; the next measurements re-initialise the tracker."""
        self._initialized = False
        self._step = 0
        self._pending = []

    def set_state(self, x: ArrayLike, P: ArrayLike) -> None:  # noqa: N803 - filterpy's name
        """Initialise by hand with state ``x`` (dim_x,) and covariance ``P`` (dim_x, dim_x)."""
        self._engine.x = _checks.state(x, "x", self.dim_x)
        self._engine.P = _checks.covariance(P, "P", self.dim_x)
        self._normalize()
        self._initialized = True
        self._pending = []

    def predict(self) -> None:
        """Advance the estimate by one sample period ``dt``."""
        if self._initialized:
            self._engine.predict()
            self._normalize()
        else:
            self._step += 1

    def update(self, z: ArrayLike | None) -> None:
        """Fold in the position ``z`` (2,) measured now; ``None`` or NaN means no measurement."""
        meas = _checks.as_measurement(z, "z")
        if not self._initialized:
            if meas is not None:
                self._buffer(meas)
            return
        if meas is not None:
            self._engine.update(meas)
            self._normalize()

    def _buffer(self, meas: NDArray[np.float64]) -> None:
        self._pending.append((self._step, meas))
        if len(self._pending) < self.n_init:
            return
        steps = np.array([s for s, _ in self._pending], dtype=np.int64)
        zs = np.array([m for _, m in self._pending])
        x, P = self._initial_state(steps[-1] - steps, zs)
        self._engine.x = x
        self._engine.P = P
        self._normalize()
        self._initialized = True
        self._pending = []

    # ----------------------------------------------------------------- batch use
    def filter(self, Z: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:  # noqa: N803
        """Filter a record ``Z`` of positions, shape (n, 2), one row per sample period.

        Rows holding NaN are missing measurements (predict only). The tracker is reset first and
        left in the state after the last sample. Returns ``(states, covs)`` of shapes (n, dim_x)
        and (n, dim_x, dim_x); rows before the automatic initialisation (the first ``n_init - 1``
        valid measurements, and any samples before them) are NaN.
        """
        zs = _checks.as_points(Z, "Z", allow_missing=True)
        valid = ~np.isnan(zs[:, 0])
        if valid.sum() < self.n_init:
            raise ValueError(
                f"Z: need at least {self.n_init} non-missing measurements to initialise, "
                f"got {int(valid.sum())}"
            )
        self.reset()
        n = zs.shape[0]
        states = np.full((n, self.dim_x), np.nan)
        covs = np.full((n, self.dim_x, self.dim_x), np.nan)
        engine = self._engine
        for k in range(n):
            if self._initialized:
                engine.predict()
                self._normalize()
                if valid[k]:
                    engine.update(zs[k])
                    self._normalize()
                states[k] = engine.x
                covs[k] = engine.P
            else:
                if k:
                    self._step += 1
                if valid[k]:
                    self._buffer(zs[k].copy())
                if self._initialized:
                    states[k] = engine.x
                    covs[k] = engine.P
        return states, covs

    def smooth(self, Z: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:  # noqa: N803
        """Rauch-Tung-Striebel smoother over an offline record ``Z`` (n, 2).

        Same conventions and shapes as :meth:`filter` (NaN rows before initialisation).
        """
        states, covs = self.filter(Z)
        k0 = int(np.flatnonzero(np.isfinite(states[:, 0]))[0])
        xs, ps = self._rts(states[k0:], covs[k0:])
        states[k0:] = xs
        covs[k0:] = ps
        return states, covs
