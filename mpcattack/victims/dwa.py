"""Unicycle victim driven by the dynamic window approach (Fox et al.), vectorised with numpy."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mpcattack.geometry import wrap_angle
from mpcattack.protocols import VictimState
from mpcattack.scenarios.model import VictimConfig


class DWAVictim:
    """Each step: sample (v, omega) over the dynamic window, roll each pair out for
    ``predict_time`` (Euler steps of ``rollout_step``) with the unicycle model, score
    heading-to-goal + clearance + speed, and return the best admissible pair ``[v, omega]``."""

    name = "dwa"
    kinematics = "unicycle"

    def reset(self, config: VictimConfig, dt: float) -> None:
        self.config, self.params, self.dt = config, config.dwa, dt
        self.goal = np.asarray(config.goal, dtype=float)
        self.step_dt = self.params.rollout_step  # the victim plans on a coarser clock
        self.n_roll = max(1, int(round(self.params.predict_time / self.step_dt)))
        # the heading is scored this far into the rollout: scored at the end of a long rollout
        # a circle whose end happens to face the goal wins, and the victim loops
        n_heading = int(round(self.params.heading_time / self.step_dt))
        self.n_heading = min(self.n_roll, max(1, n_heading))
        self._steps = np.arange(self.n_roll, dtype=float) * self.step_dt  # rollout step times
        self._rows: dict[int, NDArray[np.intp]] = {}  # n_w -> yaw-rate index of each candidate

    def change(self, config: VictimConfig) -> None:
        """Drive to the goal, at the limits, of ``config`` from now on (``victim.change_time``);
        the victim keeps no other state between steps."""
        self.reset(config, self.dt)

    def _window(self, control: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        """The two axes of the dynamic window: speeds (n_v,) and yaw rates (n_w,)."""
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
            k = int(np.searchsorted(w, 0.0))  # w is increasing here: same as np.union1d(w, [0])
            if k == len(w) or w[k] != 0.0:
                w = np.concatenate((w[:k], [0.0], w[k:]))
        return v, w

    def step(self, state: VictimState, obstacles: NDArray[np.float64]) -> NDArray[np.float64]:
        c, p, dt = self.config, self.params, self.dt
        v_axis, w_axis = self._window(state.control)
        n_v, n_w, n_roll = len(v_axis), len(w_axis), self.n_roll
        row = self._rows.get(n_w)  # candidate -> its yaw rate (the grid is v-major)
        if row is None or len(row) != n_v * n_w:
            row = self._rows[n_w] = np.tile(np.arange(n_w), n_v)
        v, w = np.repeat(v_axis, n_w), w_axis[row]
        # the headings, and so cos/sin and their running sums, depend on omega only
        theta = state.heading + w_axis[:, None] * self._steps  # (n_w, n_roll)
        step_v = (self.step_dt * v_axis)[:, None, None]
        xs = (state.position[0] + step_v * np.cumsum(np.cos(theta), axis=1)).reshape(-1, n_roll)
        ys = (state.position[1] + step_v * np.cumsum(np.sin(theta), axis=1)).reshape(-1, n_roll)

        to_goal_x, to_goal_y = self.goal[0] - xs, self.goal[1] - ys
        # heading to goal at the rollout's end, or where it enters the goal disc if it does (past
        # the goal the end heading means nothing; scoring every such rollout 1.0 made argmax take
        # the first, most clockwise one, so the victim veered off its goal line near the goal)
        tol = c.goal_tolerance
        j = np.full(len(v), self.n_heading - 1)
        if ((np.abs(to_goal_x) <= tol) & (np.abs(to_goal_y) <= tol)).any():  # hypot >= max(|.|)
            reached = np.hypot(to_goal_x, to_goal_y) <= tol
            j = np.where(reached.any(axis=1), np.minimum(reached.argmax(axis=1), j), j)
        i = np.arange(len(v))
        heading_err = np.abs(
            wrap_angle(
                np.arctan2(to_goal_y[i, j], to_goal_x[i, j]) - (theta[row, j] + w * self.step_dt)
            )
        )
        heading_score = 1.0 - heading_err / np.pi

        clearance = np.full(v.shape, p.clearance_cap)
        if len(obstacles):
            obs = np.asarray(obstacles, dtype=float)
            # (obstacles, candidates, rollout steps): the long axis last keeps numpy fast
            dx, dy = xs - obs[:, 0, None, None], ys - obs[:, 1, None, None]
            nearest = np.sqrt((dx * dx + dy * dy).min(axis=2))  # (obstacles, candidates)
            gap = nearest - obs[:, 2, None] - c.radius
            clearance = np.minimum(gap.min(axis=0), p.clearance_cap)
        admissible = (clearance > 0) & (v <= np.sqrt(2.0 * np.maximum(clearance, 0) * p.max_accel))
        if not admissible.any():  # brake: nothing in the window is safe; stop turning as fast
            w0, dw = float(state.control[1]), p.max_yaw_accel * dt  # as the yaw limit allows
            return np.array([max(0.0, float(state.control[0]) - p.max_accel * dt),
                             w0 - min(max(w0, -dw), dw)])
        # speed: full speed, slowing inside a few turning radii of the goal (at full speed the
        # tightest circle can orbit a goal it never reaches)
        goal_dist = float(np.hypot(*(self.goal - state.position)))
        slow_radius = 2.0 * c.max_speed / c.max_yaw_rate
        v_goal = c.max_speed * min(1.0, goal_dist / slow_radius)
        score = (
            p.heading_weight * heading_score
            + p.clearance_weight * clearance / p.clearance_cap
            + p.speed_weight * (1.0 - np.abs(v - v_goal) / c.max_speed)
        )
        best = int(np.argmax(np.where(admissible, score, -np.inf)))
        return np.array([v[best], w[best]])
