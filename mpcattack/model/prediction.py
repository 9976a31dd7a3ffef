"""Batch prediction of the victim's next state: through the learned surrogate, or (studies only,
labelled) through the true victim.

The sampling planners and the MPC planners predict through the same CasADi surrogate
(``mpcattack.model.surrogate.to_casadi``), so a comparison between them measures the
planners, not two different readings of the model.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpcattack.geometry import wrap_angle
from mpcattack.model.avoidance import AvoidanceModel
from mpcattack.model.codegen import compiled
from mpcattack.model.surrogate import Surrogate, to_casadi
from mpcattack.protocols import Victim, VictimState
from mpcattack.scenarios.model import Scenario, sensing
from mpcattack.world.perception import perceived
from mpcattack.world.simulator import advance_victim, static_obstacles


def body_offsets(pose: NDArray, points: NDArray) -> NDArray:
    """``points`` (n, 2) relative to a victim at ``pose`` (3,), in its body frame (n, 2)."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    rel = points - pose[:2]
    return np.column_stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]])


def from_body(poses: NDArray, offsets: NDArray) -> NDArray:
    """World positions (n, 2) of body-frame ``offsets`` (n, 2) of victims at ``poses`` (n, 3)."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    return poses[:, :2] + np.column_stack([c * offsets[:, 0] - s * offsets[:, 1],
                                           s * offsets[:, 0] + c * offsets[:, 1]])


class BatchPredictor:
    """``step(pose, vel, p_a)``: the victim one sensor period ahead for each attacker position.

    ``pose`` (3,) and ``vel`` (3,) are one victim state, ``p_a`` (n, 2) candidate attacker
    positions; returns next poses (n, 3) and next velocity states (n, 3). A subclass implements
    the row-wise :meth:`step_many`.
    """

    def step_many(
        self, poses: ArrayLike, vels: ArrayLike, p_a: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        raise NotImplementedError

    def step(
        self, pose: ArrayLike, vel: ArrayLike, p_a: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        pa = np.atleast_2d(np.asarray(p_a, dtype=float))
        n = len(pa)
        return self.step_many(np.tile(np.asarray(pose, dtype=float), (n, 1)),
                              np.tile(np.asarray(vel, dtype=float), (n, 1)), pa)

    def hold_offset(self, pose: ArrayLike, vel: ArrayLike, attacker: ArrayLike,
                    n: int) -> NDArray[np.float64]:
        """Attacker positions (2, n) that keep ``attacker``'s offset in the frame of the victim
        rolled out from ``pose``, ``vel`` (the initial guess of a horizon plan)."""
        offset = body_offsets(np.asarray(pose, dtype=float),
                              np.asarray(attacker, dtype=float)[None])
        return self.pursue_offsets(pose, vel, attacker, offset, n, np.inf)[0]

    def pursue_offsets(self, pose: ArrayLike, vel: ArrayLike, attacker: ArrayLike,
                       offsets: ArrayLike, n: int, reach: float) -> NDArray[np.float64]:
        """Plans (k, 2, n): for each body-frame offset (k, 2), the attacker heads from
        ``attacker`` for that offset of the victim rolled out from ``pose``, ``vel`` (which
        reacts to it), moving at most ``reach`` per sensor period."""
        offsets = np.atleast_2d(np.asarray(offsets, dtype=float))
        k = len(offsets)
        poses = np.tile(np.asarray(pose, dtype=float), (k, 1))
        vels = np.tile(np.asarray(vel, dtype=float), (k, 1))
        p_a = np.tile(np.asarray(attacker, dtype=float), (k, 1))
        out = []
        for _ in range(n):
            delta = from_body(poses, offsets) - p_a
            dist = np.maximum(np.sqrt(delta[:, 0] ** 2 + delta[:, 1] ** 2), 1e-12)
            p_a = p_a + delta * np.minimum(1.0, reach / dist)[:, None]
            out.append(p_a)
            poses, vels = self.step_many(poses, vels, p_a)
        return np.stack(out, axis=2)

    def waypoint_rollouts(self, pose: ArrayLike, vel: ArrayLike, attacker: ArrayLike,
                          waypoints: ArrayLike, n: int, reach: float
                          ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Macro-action rollouts: for each waypoint (k, 2) the attacker goes from ``attacker``
        straight to it, at most ``reach`` per sensor period, and then stands there, while the
        victim, from ``pose``, ``vel``, reacts. Returns the victim's poses (k, n, 3) and the
        attacker's positions (k, n, 2) at the n sensor instants, the attacker's j-th position
        being the one the victim's j-th pose reacts to."""
        w = np.atleast_2d(np.asarray(waypoints, dtype=float))
        k = len(w)
        poses = np.tile(np.asarray(pose, dtype=float), (k, 1))
        vels = np.tile(np.asarray(vel, dtype=float), (k, 1))
        p_a = np.tile(np.asarray(attacker, dtype=float), (k, 1))
        victim, moved = [], []
        for _ in range(n):
            delta = w - p_a
            dist = np.maximum(np.sqrt(delta[:, 0] ** 2 + delta[:, 1] ** 2), 1e-12)
            p_a = p_a + delta * np.minimum(1.0, reach / dist)[:, None]
            victim.append(poses)
            moved.append(p_a)
            poses, vels = self.step_many(poses, vels, p_a)
        return np.stack(victim, axis=1), np.stack(moved, axis=1)


class Predictor(BatchPredictor):
    """Through the learned surrogate (``mpcattack.model.surrogate.to_casadi``); ``codegen``: the
    batch pursuit runs as compiled C (:mod:`mpcattack.model.codegen`). ``scenario`` with
    ``attack.predict_static_obstacles``: the victim also reacts to its static obstacles, which
    the attacker sees (the composite impact of :func:`mpcattack.model.surrogate.compose`); otherwise
    to the attacker alone. ``max_speed`` (length/s): cap the predicted speed there (the
    victim's re-estimated top speed; None: f^'s)."""

    def __init__(self, model: AvoidanceModel, sharpness: float = 20.0,
                 codegen: bool = False, scenario: Scenario | None = None,
                 max_speed: float | None = None) -> None:
        self.model, self.codegen = model, codegen
        statics, radius = None, 0.0
        if scenario is not None and scenario.attack.predict_static_obstacles:
            statics, radius = static_obstacles(scenario), scenario.attacker.radius
        self.surrogate: Surrogate = to_casadi(model, sharpness, statics, radius, max_speed)
        self._maps: dict[int, ca.Function] = {}
        self._pursuits: dict[tuple[int, int], ca.Function] = {}
        self._macros: dict[tuple[int, int], ca.Function] = {}

    @classmethod
    def compressed(cls, model: AvoidanceModel, centres: int | None,
                   random_state: int = 0, codegen: bool = False,
                   scenario: Scenario | None = None, max_speed: float | None = None
                   ) -> Predictor:
        """Through ``model.compress(centres)`` when it has more support vectors per output
        than ``centres`` (the size the optimisation-based planners plan with); None: all."""
        if centres is not None and max(model.n_support_vectors) > centres:
            model = model.compress(centres, random_state=random_state)
        return cls(model, codegen=codegen, scenario=scenario, max_speed=max_speed)

    def pursue_offsets(self, pose: ArrayLike, vel: ArrayLike, attacker: ArrayLike,
                       offsets: ArrayLike, n: int, reach: float) -> NDArray[np.float64]:
        """As :meth:`BatchPredictor.pursue_offsets`, the n periods in one CasADi call (the
        per-period calls cost more than the surrogate's evaluations)."""
        offsets = np.atleast_2d(np.asarray(offsets, dtype=float))
        k = len(offsets)
        if (n, k) not in self._pursuits:
            mapped = self._pursuit(n).map(k)
            self._pursuits[(n, k)] = compiled(mapped) if self.codegen else mapped
        plans = self._pursuits[(n, k)](np.asarray(pose, dtype=float), np.asarray(vel, float),
                                       np.asarray(attacker, dtype=float), offsets.T, reach)
        return np.asarray(plans).reshape(2, k, n).transpose(1, 0, 2)  # (2, k n): k blocks

    def waypoint_rollouts(self, pose: ArrayLike, vel: ArrayLike, attacker: ArrayLike,
                          waypoints: ArrayLike, n: int, reach: float
                          ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """As :meth:`BatchPredictor.waypoint_rollouts`, in one CasADi call: one period's
        step accumulated over n periods (``mapaccum``) and mapped over the waypoints."""
        w = np.atleast_2d(np.asarray(waypoints, dtype=float))
        k = len(w)
        if (n, k) not in self._macros:
            mapped = self._macro_step().mapaccum("macro", n).map(k)
            self._macros[(n, k)] = compiled(mapped) if self.codegen else mapped
        start = np.concatenate([np.asarray(pose, float), np.asarray(vel, float),
                                np.asarray(attacker, float)])
        _, out = self._macros[(n, k)](np.tile(start[:, None], (1, k)),
                                      np.repeat(w.T, n, axis=1), reach)
        rows = np.asarray(out).reshape(5, k, n)  # each block of n columns is one waypoint's rollout
        return rows[:3].transpose(1, 2, 0), rows[3:].transpose(1, 2, 0)

    def _macro_step(self) -> ca.Function:
        """state [pose, vel, p_a] (8,), waypoint (2,), reach -> next state, and the output
        [pose, p_a'] (5,): the victim's pose and the attacker's position it reacts to."""
        state, w, reach = ca.SX.sym("state", 8), ca.SX.sym("w", 2), ca.SX.sym("reach")
        pose, vel, a = state[:3], state[3:6], state[6:]
        delta = w - a
        a = a + delta * ca.fmin(1.0, reach / ca.fmax(ca.norm_2(delta), 1e-12))
        x, v = self.surrogate.step(pose, vel, a)
        return ca.Function("macro_step", [state, w, reach],
                           [ca.vertcat(x, v, a), ca.vertcat(pose, a)])

    def _pursuit(self, n: int) -> ca.Function:
        pose, vel = ca.SX.sym("pose", 3), ca.SX.sym("vel", 3)
        p_a, offset, reach = ca.SX.sym("p_a", 2), ca.SX.sym("offset", 2), ca.SX.sym("reach")
        x, v, a, out = pose, vel, p_a, []
        for _ in range(n):
            c, s = ca.cos(x[2]), ca.sin(x[2])
            delta = x[:2] + ca.vertcat(c * offset[0] - s * offset[1],
                                       s * offset[0] + c * offset[1]) - a
            a = a + delta * ca.fmin(1.0, reach / ca.fmax(ca.norm_2(delta), 1e-12))
            out.append(a)
            x, v = self.surrogate.step(x, v, a)
        return ca.Function("pursuit", [pose, vel, p_a, offset, reach], [ca.horzcat(*out)])

    def step_many(
        self, poses: ArrayLike, vels: ArrayLike, p_a: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Row-wise: victims (n, 3), (n, 3) against attackers (n, 2) -> next (n, 3), (n, 3)."""
        pa = np.atleast_2d(np.asarray(p_a, dtype=float))
        n = len(pa)
        if n not in self._maps:
            self._maps[n] = self.surrogate.step.map(n)
        poses, vels = self._maps[n](np.asarray(poses, dtype=float).T,
                                    np.asarray(vels, dtype=float).T, pa.T)
        return np.asarray(poses).T.reshape(n, 3), np.asarray(vels).T.reshape(n, 3)


class VictimOracle(BatchPredictor):
    """The true victim as the predictor: an upper bound for studies, never for an attack run
    that claims to be learned. Each row is the victim stepped for one sensor period against an
    attacker at ``p_a`` (and the static obstacles), exactly as the simulator steps it, but
    from the present alone: a victim's ``obstacle_memory`` is not replayed."""

    def __init__(self, scenario: Scenario, victim: Victim) -> None:
        self.sc, self.victim = sensing(scenario, victim.kinematics), victim
        victim.reset(self.sc.victim, self.sc.timing.control_period)
        self.statics = static_obstacles(scenario)

    def step_many(
        self, poses: ArrayLike, vels: ArrayLike, p_a: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        sc, kin = self.sc, self.victim.kinematics
        dt, period = sc.timing.control_period, sc.timing.sensor_period
        out_pose, out_vel = [], []
        for pose, vel, pa in zip(np.asarray(poses, dtype=float), np.asarray(vels, dtype=float),
                                 np.atleast_2d(np.asarray(p_a, dtype=float)), strict=True):
            speed, turn = vel[0], vel[1]
            if kin == "unicycle":
                control = np.array([speed, turn])
            else:  # a holonomic victim's velocity along its motion direction
                control = speed * np.array([np.cos(pose[2]), np.sin(pose[2])])
            state = VictimState(pose[:2].copy(), float(pose[2]), control)
            obstacles = np.vstack([self.statics, [*pa, sc.attacker.radius]])
            for _ in range(sc.timing.sensor_every):
                seen = perceived(obstacles, state.position, state.heading, sc.victim)
                u = np.asarray(self.victim.step(state, seen), dtype=float)
                state = advance_victim(state, u, dt, kin, sc.victim.apf.heading_rate)
            moved = state.position - pose[:2]
            if kin == "unicycle":
                new_speed, new_turn = float(state.control[0]), float(state.control[1])
                heading = state.heading
            else:
                new_speed = float(np.hypot(*moved)) / period
                heading = float(np.arctan2(moved[1], moved[0])) if new_speed > 0 else pose[2]
                new_turn = float(wrap_angle(heading - pose[2])) / period
            out_pose.append([*state.position, heading])
            out_vel.append([new_speed, new_turn, (new_speed - speed) / period])
        return np.array(out_pose), np.array(out_vel)
