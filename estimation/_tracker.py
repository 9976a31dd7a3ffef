"""Shared tracker machinery: lazy initialisation, missing samples, the innovation gate, batch
filter, smoother."""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimation import _checks
from estimation.gating import gate_threshold, nis


class Tracker(ABC):
    """Base class of :class:`~estimation.ConstantVelocityKF` and :class:`~estimation.UnicycleUKF`.

    One call of :meth:`predict` advances the clock by one sample period ``dt``; :meth:`update`
    folds in the position measured at the current sample (``None`` or a NaN row: no measurement,
    predict only). Until ``n_init`` measurements have arrived the tracker buffers them; then it
    initialises itself at the latest of them (see :meth:`_initial_state`). :meth:`set_state`
    initialises it by hand instead.

    ``gate`` (a probability in (0, 1), e.g. 0.999; None: no gate) turns on the innovation gate:
    a measurement whose NIS against the prediction (:meth:`nis_of`, 2 dof) exceeds the
    chi-square quantile at ``gate`` is not fused (``accepted`` is False, ``n_rejected`` counts
    it). After ``reinit_after`` consecutive rejected measurements (missing samples between them
    do not end the run) the tracker re-initialises from the last ``n_init`` of them, as at its
    start: a real manoeuvre the prediction cannot follow is locked out for at most
    ``reinit_after`` samples, while independent outliers of rate ``r`` start such a run only
    with probability ``r ** reinit_after``.
    """

    #: names of the state components, in order
    state_names: tuple[str, ...] = ()
    #: number of measurements the automatic initialisation needs
    n_init: int = 2

    def __init__(self, dt: float, sigma: float, *, gate: float | None = None,
                 reinit_after: int = 3) -> None:
        self._dt = _checks.positive(dt, "dt")
        self._sigma = _checks.positive(sigma, "sigma")
        self._gate = None if gate is None else gate_threshold(_checks.probability(gate, "gate"))
        self._reinit_after = _checks.integer(reinit_after, "reinit_after", minimum=self.n_init)
        self._engine: Any = None
        self._initialized = False
        self._step = 0
        self._pending: list[tuple[int, NDArray[np.float64]]] = []
        self._rejected_run: list[tuple[int, NDArray[np.float64]]] = []
        #: the last update: True fused (or buffered to initialise), False gated out, None no z
        self.accepted: bool | None = None
        #: NIS of the last gated measurement (NaN when it was not tested)
        self.nis = float("nan")
        #: measurements the gate rejected since the last reset
        self.n_rejected = 0
        #: re-initialisations after a run of rejections since the last reset
        self.n_reinit = 0
        #: rows the gate rejected in the last :meth:`filter` / :meth:`smooth`, shape (n,)
        self.rejected = np.zeros(0, dtype=bool)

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
    def gate(self) -> float | None:
        """NIS threshold of the gate (chi-square quantile, 2 dof); None without a gate."""
        return self._gate

    @property
    def gain(self) -> NDArray[np.float64]:
        """Kalman gain of the last update, shape (dim_x, 2)."""
        return np.array(self._engine.K, dtype=float)

    # ----------------------------------------------------------------- online use
    def reset(self) -> None:
        """Forget the state and the counters; the next measurements re-initialise the tracker."""
        self._initialized = False
        self._step = 0
        self._pending = []
        self._rejected_run = []
        self.accepted, self.nis = None, float("nan")
        self.n_rejected = self.n_reinit = 0

    def set_state(self, x: ArrayLike, P: ArrayLike) -> None:  # noqa: N803 - filterpy's name
        """Initialise by hand with state ``x`` (dim_x,) and covariance ``P`` (dim_x, dim_x)."""
        self._engine.x = _checks.state(x, "x", self.dim_x)
        self._engine.P = _checks.covariance(P, "P", self.dim_x)
        self._normalize()
        self._initialized = True
        self._pending = []
        self._rejected_run = []

    def predict(self) -> None:
        """Advance the estimate by one sample period ``dt``."""
        self._step += 1
        if self._initialized:
            self._engine.predict()
            self._normalize()

    def prediction_covariance(self, steps: int, process_noise: bool = True
                              ) -> NDArray[np.float64]:
        """Covariance (dim_x, dim_x) of the state predicted ``steps`` sample periods ahead of
        the current estimate, the tracker left as it is; ``process_noise=False``: the current
        uncertainty carried forward by the motion model alone (Q taken as 0)."""
        steps = _checks.integer(steps, "steps", minimum=0)
        if not self._initialized:
            raise ValueError("steps: the prediction needs an initialised tracker")
        engine = copy.deepcopy(self._engine)
        if not process_noise:
            engine.Q = np.zeros_like(engine.Q)
        for _ in range(steps):
            engine.predict()
        return np.array(engine.P, dtype=float)

    def innovation(self, z: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Innovation ``y = z - x[:2]`` (2,) of the position ``z`` against the current
        (predicted) state and its covariance ``S = P[:2, :2] + sigma^2 I`` (2, 2)."""
        meas = _checks.as_measurement(z, "z")
        if meas is None or not self._initialized:
            raise ValueError("z: the innovation needs a measurement and an initialised tracker")
        x, P = self.x, self.P
        return meas - x[:2], P[:2, :2] + self._sigma**2 * np.eye(2)

    def nis_of(self, z: ArrayLike) -> float:
        """NIS of the position ``z`` (2,) against the current prediction (:func:`nis`)."""
        return nis(*self.innovation(z))

    def accepts(self, z: ArrayLike) -> bool:
        """Whether :meth:`update` would fuse ``z`` now (always, without a gate or before the
        tracker is initialised)."""
        return self._gate is None or not self._initialized or self.nis_of(z) <= self._gate

    def update(self, z: ArrayLike | None) -> None:
        """Fold in the position ``z`` (2,) measured now; ``None`` or NaN means no measurement.
        With a gate, a measurement outside it is not fused (see the class docstring);
        ``accepted`` tells what happened."""
        meas = _checks.as_measurement(z, "z")
        self.nis = float("nan")
        if meas is None:
            self.accepted = None
            return
        self.accepted = True
        if not self._initialized:
            self._buffer(meas)
            return
        if self._gate is not None:
            self.nis = self.nis_of(meas)
            if self.nis > self._gate:
                self._reject(meas)
                return
            self._rejected_run = []
        self._engine.update(meas)
        self._normalize()

    def _reject(self, meas: NDArray[np.float64]) -> None:
        self.accepted = False
        self.n_rejected += 1
        self._rejected_run.append((self._step, meas))
        if len(self._rejected_run) < self._reinit_after:
            return
        run = self._rejected_run[-self.n_init:]
        steps = np.array([s for s, _ in run], dtype=np.int64)
        x, P = self._initial_state(steps[-1] - steps, np.array([m for _, m in run]))
        self._engine.x, self._engine.P = x, P
        self._normalize()
        self._rejected_run = []
        self.n_reinit += 1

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
        valid measurements, and any samples before them) are NaN. ``rejected`` (n,) then marks
        the rows the gate did not fuse.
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
        rejected = np.zeros(n, dtype=bool)
        engine = self._engine
        for k in range(n):
            if k:
                self.predict()
            if valid[k]:
                self.update(zs[k])
                rejected[k] = self.accepted is False
            if self._initialized:
                states[k] = engine.x
                covs[k] = engine.P
        self.rejected = rejected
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
