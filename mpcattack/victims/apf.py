"""Holonomic victim driven by an artificial potential field (Khatib), with a vortex term."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mpcattack.protocols import VictimState
from mpcattack.scenarios.model import VictimConfig


def _saturate(u: NDArray[np.float64], limit: float) -> NDArray[np.float64]:
    n = float(np.hypot(u[0], u[1]))
    return u * (limit / n) if n > limit else u


class APFVictim:
    """Velocity command = attraction ``k_att (p_g - p)`` + Khatib repulsion
    ``k_rep (1/rho - 1/D) / rho^2`` away from each perceived obstacle (zero beyond D), plus a
    tangential (vortex) share that steers past the obstacle on the side away from it (judged
    against the line to the goal) so that an obstacle dead ahead is not a local minimum;
    saturated to ``max_speed`` and rate-limited by ``max_accel``. ``obstacle_rule`` picks the
    composite sum or the nearest obstacle only."""

    name = "apf"
    kinematics = "holonomic"

    def reset(self, config: VictimConfig, dt: float) -> None:
        self.config, self.params, self.dt = config, config.apf, dt
        self.goal = np.asarray(config.goal, dtype=float)
        D = config.detection_radius
        self.k_rep = self.params.repulsion_gain * config.max_speed * D**3

    def change(self, config: VictimConfig) -> None:
        """Drive to the goal, at the limits, of ``config`` from now on (``victim.change_time``);
        the victim keeps no other state between steps."""
        self.reset(config, self.dt)

    def repulsion(self, state: VictimState, obstacles: NDArray[np.float64]) -> NDArray[np.float64]:
        """Repulsive + vortex velocity (2,) from perceived obstacles, shape (m, 3)."""
        c, p = self.config, self.params
        obs = np.asarray(obstacles, dtype=float)
        diff = state.position - obs[:, :2]  # obstacle -> victim
        centre = np.maximum(np.hypot(diff[:, 0], diff[:, 1]), 1e-9)
        rho = np.maximum(centre - obs[:, 2] - c.radius, 1e-3 * c.detection_radius)
        D = c.detection_radius
        mag = np.where(rho < D, self.k_rep * (1.0 / rho - 1.0 / D) / rho**2, 0.0)
        if p.obstacle_rule == "nearest":
            mag = np.where(np.arange(len(rho)) == np.argmin(rho), mag, 0.0)
        radial = diff / centre[:, None]
        # The side to pass on is judged against the line to the goal, not the motion direction:
        # the goal direction barely moves, so the choice does not chatter as the victim turns.
        to_goal = self.goal - state.position
        ahead = to_goal / max(float(np.hypot(*to_goal)), 1e-12)
        left = np.array([-ahead[1], ahead[0]])
        # obstacle left of the goal line (or on it) -> pass it on the right, and vice versa
        side = np.where((-diff) @ left < 0, 1.0, -1.0)
        tangent = np.stack([-radial[:, 1], radial[:, 0]], axis=1)
        toward = (tangent @ left) * side
        toward = np.where(np.abs(toward) < 1e-12, tangent @ ahead, toward)
        tangent *= np.where(toward < 0, -1.0, 1.0)[:, None]
        return ((radial + p.vortex_gain * tangent) * mag[:, None]).sum(axis=0)

    def step(self, state: VictimState, obstacles: NDArray[np.float64]) -> NDArray[np.float64]:
        c, p = self.config, self.params
        u = _saturate(p.attraction_gain * (self.goal - state.position), c.max_speed)
        if len(obstacles):
            u = _saturate(u + self.repulsion(state, obstacles), c.max_speed)
        du = _saturate(u - state.control, p.max_accel * self.dt)
        return state.control + du
