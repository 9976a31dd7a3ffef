"""Finite-difference motion estimates from sampled positions (paper eq. 10, the baseline)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimation import _checks


@dataclass(frozen=True)
class MotionDifferences:
    """Per-sample motion variables of eq. (10); every array has shape (n,) and is read-only.

    Sample ``k`` uses the positions ``k-1, k`` (velocities, heading) or ``k-2, k-1, k``
    (acceleration, turn rate), so ``vx, vy, v, theta`` are NaN at index 0 and ``a, omega`` at
    indices 0 and 1. Units: length/s, rad, length/s^2, rad/s.
    """

    vx: NDArray[np.float64]
    vy: NDArray[np.float64]
    v: NDArray[np.float64]
    theta: NDArray[np.float64]
    a: NDArray[np.float64]
    omega: NDArray[np.float64]


def finite_difference(positions: ArrayLike, dt: float) -> MotionDifferences:
    """Eq. (10): backward differences of positions sampled every ``dt`` seconds.

    ``positions`` has shape (n, 2), n >= 3, all finite. ``theta`` is ``atan2(vy, vx)`` unwrapped
    along the record (continuous, not limited to (-pi, pi]); a step of exactly zero length gives
    heading 0. ``omega`` is the difference of the unwrapped heading, so it has no 2*pi jumps.
    """
    p = _checks.as_points(positions, "positions")
    dt = _checks.positive(dt, "dt")
    n = p.shape[0]
    vx = np.full(n, np.nan)
    vy = np.full(n, np.nan)
    step = np.diff(p, axis=0) / dt
    vx[1:] = step[:, 0]
    vy[1:] = step[:, 1]
    v = np.hypot(vx, vy)
    theta = np.full(n, np.nan)
    theta[1:] = np.unwrap(np.arctan2(step[:, 1], step[:, 0]))
    a = np.full(n, np.nan)
    omega = np.full(n, np.nan)
    a[2:] = np.diff(v[1:]) / dt
    omega[2:] = np.diff(theta[1:]) / dt
    for arr in (vx, vy, v, theta, a, omega):
        arr.setflags(write=False)
    return MotionDifferences(vx=vx, vy=vy, v=v, theta=theta, a=a, omega=omega)
