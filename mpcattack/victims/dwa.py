"""Unicycle victim driven by the dynamic window approach (Fox et al.), vectorised with numpy."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mpcattack.geometry import wrap_angle
from mpcattack.scenarios.model import VictimConfig
from mpcattack.victims.base import VictimState


class DWAVictim:
    """Each step: sample (v, omega) over the dynamic window, roll each pair out for
    ``predict_time`` with the unicycle model, score heading-to-goal + clearance + speed, and
    return the best admissible pair ``[v, omega]``."""

    name = "dwa"
    kinematics = "unicycle"

    def reset(self, config: VictimConfig, dt: float) -> None:
        self.config, self.params, self.dt = config, config.dwa, dt
        self.goal = np.asarray(config.goal, dtype=float)
        self.n_roll = max(1, int(round(self.params.predict_time / dt)))
        self._steps = np.arange(self.n_roll, dtype=float) * dt  # time of each rollout step

    def _window(self, control: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        c, p = self.config, self.params
        v0, w0 = float(control[0]), float(control[1])
        v = np.linspace(
            max(0.0, v0 - p.max_accel * self.dt), min(c.max_speed, v0 + p.max_accel * self.dt),
            p.v_samples,
        )
        w_lo = max(-c.max_yaw_rate, w0 - p.max_yaw_accel * self.dt)
        w_hi = min(c.max_yaw_rate, w0 + p.max_yaw_accel * self.dt)
        w = np.linspace(w_lo, w_hi, p.omega_samples)
        if w_lo <= 0.0 <= w_hi:  # driving straight must stay an exact candidate
            w = np.union1d(w, [0.0])
        vv, ww = np.meshgrid(v, w, indexing="ij")
        return vv.ravel(), ww.ravel()

    def step(self, state: VictimState, obstacles: NDArray[np.float64]) -> NDArray[np.float64]:
        c, p, dt = self.config, self.params, self.dt
        v, w = self._window(state.control)
        theta = state.heading + w[:, None] * self._steps  # heading during each rollout step
        xs = state.position[0] + dt * v[:, None] * np.cumsum(np.cos(theta), axis=1)
        ys = state.position[1] + dt * v[:, None] * np.cumsum(np.sin(theta), axis=1)

        to_goal_x, to_goal_y = self.goal[0] - xs, self.goal[1] - ys
        goal_dist = np.hypot(to_goal_x, to_goal_y)
        # heading to goal at the rollout's end, or where it enters the goal disc if it does (past
        # the goal the end heading means nothing; scoring every such rollout 1.0 made argmax take
        # the first, most clockwise one, so the victim veered off its goal line near the goal)
        reached = goal_dist <= c.goal_tolerance
        j = np.where(reached.any(axis=1), reached.argmax(axis=1), self.n_roll - 1)
        i = np.arange(len(v))
        heading_err = np.abs(
            wrap_angle(np.arctan2(to_goal_y[i, j], to_goal_x[i, j]) - (theta[i, j] + w * dt))
        )
        heading_score = 1.0 - heading_err / np.pi

        clearance = np.full(v.shape, p.clearance_cap)
        if len(obstacles):
            obs = np.asarray(obstacles, dtype=float)
            gap = (
                np.hypot(xs[:, :, None] - obs[:, 0], ys[:, :, None] - obs[:, 1])
                - obs[:, 2] - c.radius
            )
            clearance = np.minimum(gap.min(axis=(1, 2)), p.clearance_cap)
        admissible = (clearance > 0) & (v <= np.sqrt(2.0 * np.maximum(clearance, 0) * p.max_accel))
        if not admissible.any():  # brake: nothing in the window is safe; stop turning as fast
            w0, dw = float(state.control[1]), p.max_yaw_accel * dt  # as the yaw limit allows
            return np.array([max(0.0, float(state.control[0]) - p.max_accel * dt),
                             w0 - min(max(w0, -dw), dw)])
        score = (
            p.heading_weight * heading_score
            + p.clearance_weight * clearance / p.clearance_cap
            + p.speed_weight * v / c.max_speed
        )
        best = int(np.argmax(np.where(admissible, score, -np.inf)))
        return np.array([v[best], w[best]])
