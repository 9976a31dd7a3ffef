"""The attacker's body: a holonomic robot whose move is clipped to its speed, its safety distance
to the victim and the static obstacles."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


def _first_entry(q: NDArray, d: NDArray, radius: float) -> float:
    """Largest s in [0, 1] such that ||q + t d|| >= radius for all t in [0, s] (q: start offset)."""
    a, b, c = d @ d, 2.0 * (q @ d), q @ q - radius**2
    if c < 0:  # already inside: only moves that leave (or keep the distance) are allowed
        return 1.0 if (q + d) @ (q + d) >= q @ q else 0.0
    if a == 0.0:
        return 1.0
    disc = b * b - 4 * a * c
    if disc <= 0:
        return 1.0
    s = (-b - np.sqrt(disc)) / (2 * a)
    return 1.0 if s >= 1.0 or s < 0 else max(0.0, s * (1.0 - 1e-9))


@dataclass
class MoveResult:
    position: NDArray[np.float64]  # new attacker position (2,)
    velocity: NDArray[np.float64]  # applied velocity (2,), length/s
    eta_clipped: bool  # the safety distance to the victim shortened the move
    obstacle_clipped: bool  # a static obstacle shortened the move


def apply_move(
    position: NDArray[np.float64], velocity: NDArray[np.float64], dt: float, max_speed: float,
    victim_position: NDArray[np.float64], eta: float, obstacles: NDArray[np.float64],
    body_radius: float,
) -> MoveResult:
    """Clip ``velocity`` to ``max_speed``, then shorten the step so that the attacker stays at
    least ``eta`` from the victim and out of every obstacle (m, 3: x, y, radius). A velocity
    holding NaN or inf raises ValueError: the world never moves the attacker by one."""
    u = np.asarray(velocity, dtype=float)
    if not np.all(np.isfinite(u)):
        raise ValueError(f"attacker move: the planner commanded the velocity {u.tolist()}; a "
                         "move must be two finite numbers (length/s)")
    speed = float(np.hypot(u[0], u[1]))
    if speed > max_speed:
        u = u * (max_speed / speed)
    step = u * dt
    s_eta = _first_entry(position - victim_position, step, eta)
    s_obs = min(
        (_first_entry(position - o[:2], step, o[2] + body_radius) for o in obstacles),
        default=1.0,
    )
    s = min(s_eta, s_obs)
    return MoveResult(position + s * step, s * u, s_eta < 1.0, s_obs < 1.0)
