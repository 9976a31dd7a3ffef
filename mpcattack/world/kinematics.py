"""Discrete robot kinematics at control period T (paper eqs. 2 and 8)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def unicycle_step(pose: ArrayLike, control: ArrayLike, dt: float) -> NDArray[np.float64]:
    """Euler step of the unicycle (eq. 2).

    ``pose`` is ``[x, y, theta]`` (shape (..., 3)), ``control`` is ``[v, omega]`` (shape (..., 2),
    length/s and rad/s); returns the next pose with the same shape.
    """
    p = np.asarray(pose, dtype=float)
    u = np.asarray(control, dtype=float)
    x, y, th = p[..., 0], p[..., 1], p[..., 2]
    v, w = u[..., 0], u[..., 1]
    return np.stack([x + v * np.cos(th) * dt, y + v * np.sin(th) * dt, th + w * dt], axis=-1)


def holonomic_step(position: ArrayLike, velocity: ArrayLike, dt: float) -> NDArray[np.float64]:
    """Step of the holonomic robot (eq. 8): ``p + [v_x, v_y] dt``; shapes (..., 2)."""
    return np.asarray(position, dtype=float) + np.asarray(velocity, dtype=float) * dt
