"""``macro-p2``: the hands-off attack P2 (eq. 27) planned over seconds in macro-actions.

A victim's avoidance plays out over seconds: an attacker that stands in its sector keeps it
turning for a while, and the push pays off seconds later. This planner looks that far ahead.
Each plan is a *macro-action*: go straight to a waypoint W at full speed, then stand still. The
candidates are the attacker's own spot (stand now) and a grid of waypoints in the frame of the
victim (``ahead`` x ``beside``, in units of the learned detection radius D^, so the grid spans
the sector alike in metres and in pixels); each is rolled out through the predictor (f^
through the surrogate, or the true victim with ``--predictor true``) for ``horizon_s`` seconds,
all candidates in one batched call. Every instant j of every rollout is a possible end of the
plan, scored as

    active steps up to j  +  time_weight * (j + 1)  +  cost-to-go(j),

P2's objective ||u_a||_0, counted exactly (a step is active when the attacker moves), with a
small price on time so that of two plans with the same activity the faster wins. The
cost-to-go is what an always-moving escort would still need, in active steps: the victim's
shortest path to the trap with its turning radius under attack (a Dubins circle-then-line
path) at its speed, plus the attacker's catch-up to the spot an escort pushes from (beside
the victim, on its side away from the trap: a victim turns away from what it senses, so an
attacker left on the wrong side must first come round). Only instants at which every
constraint held so far count: (27b) by construction (the attacker moves at most mu T~),
(27d) ``eta_1 <= ||p_a - p_v|| <= eta_2`` along the rollout, and the victim not at its goal. A
rollout that reaches the trap ends there at no cost-to-go.

The escort is a candidate too: when no macro-action beats its cost-to-go from now, the attacker
makes ``mpc-p2``'s move (this planner is an ``mpc-p2`` that stands still for longer when the
rollouts say it pays), so the plan is never worse than escorting, by its own measure; after
the victim strayed from a macro-action's predicted path it escorts until the next replan. A
plan is followed until its chosen end, or ``replan_every`` sensor periods, or until the victim
strays more than ``replan_tolerance`` D^ from the predicted path, whichever comes first; an
escort runs for ``escort_every`` periods before the next replan. ``togo_weight`` (in (0, 1])
scales the cost-to-go: below 1 it prices the rest of the attack below an escort's, so standing
and waiting win more often (docs/decisions/long-horizon.md: what that does to the active ratio
and to the active count).

The turning radius under attack is learned, not set: the predictor is asked how tightly an
attacker holding one spot in the victim's frame can turn it (``AttackPlanner.
probe_turn_radius``), at the victim's estimated speed.

The start is part of the plan. With ``plan_wait`` (the default) the attacker may wait on a
spot ahead of the victim beside T_g and let the victim drive into its sector: a grid of such
spots is rolled out as the macro-actions are (the attacker goes there and stands), the attack
counted from the instant the victim comes within D^ + eta of it, and the best spot is taken
when it beats the escort from the fallback start; the grid is scored over two sensor periods
(half in each, so that each decision stays within the control period), and the choice is
made again every ``replan_every`` periods while the victim comes. The attack starts (a_s)
when the victim comes within D^ + eta of the waiting attacker (``entry_rule`` "wait spot").
The fallback, and the start without ``plan_wait``, is every MPC planner's: the point p_s on
T_g (between the victim's start and the entry point p_e of Definition 1) from which the
victim's path to the trap at that turning radius is shortest, so no lead is set by hand
(``lead`` overrides both).
At the start the attacker goes straight into its first plan (no eq. (21) approach first).
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from mpcattack.geometry import dubins_length
from mpcattack.model.prediction import from_body
from mpcattack.planners.attack import Decision
from mpcattack.planners.mpc_p2 import MPCP2
from mpcattack.protocols import PlannerStats
from mpcattack.tracking import VictimEstimate

WAIT_AHEAD = 12  # spots along T_g on the wait grid, every D^ / 4: 3 D^ of track
WAIT_PARTS = 2  # the wait grid is scored over this many sensor periods (each within one)


class MacroP2(MPCP2):
    name = "macro-p2"
    approach_first = False  # getting into place is part of the plan

    def __init__(self, trap, seed: int = 0, horizon_s: float = 10.0,
                 ahead: tuple = (0.2, 0.4, 0.6, 0.8, 1.0, 1.2),
                 beside: tuple = (-0.6, -0.4, -0.2, 0.0, 0.2, 0.4, 0.6),
                 time_weight: float = 0.05, replan_every: int = 30,
                 replan_tolerance: float = 0.06, escort_every: int = 30, togo_weight: float = 1.0,
                 plan_wait: bool = True, **options) -> None:
        super().__init__(trap, seed, **options)
        for name, value in (("horizon_s", horizon_s), ("replan_tolerance", replan_tolerance)):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be > 0 (got {value})")
        if time_weight < 0:
            raise ValueError(f"time_weight: must be >= 0 (got {time_weight})")
        for name, value in (("replan_every", replan_every), ("escort_every", escort_every)):
            if int(value) < 1:
                raise ValueError(f"{name}: must be an integer >= 1 (got {value})")
        if not (np.isfinite(togo_weight) and 0 < togo_weight <= 1):
            raise ValueError(f"togo_weight: must be in (0, 1] (got {togo_weight})")
        self.horizon_s, self.time_weight = float(horizon_s), float(time_weight)
        self.grid_d = np.array([(a, b) for a in ahead for b in beside], dtype=float).reshape(-1, 2)
        self.beside_d = np.unique(np.asarray(beside, dtype=float))  # the wait grid's offsets
        self.replan_every, self.replan_tolerance = int(replan_every), float(replan_tolerance)
        self.escort_every = int(escort_every)
        self.togo_weight = float(togo_weight)
        self.plan_wait = bool(plan_wait)

    def on_reset(self) -> None:
        super().on_reset()
        self.n_roll = max(1, int(round(self.horizon_s / self.period)))
        self.eta_max = self.sc.attacker.safety_distance_max
        self.delta = self.sc.attack.arrival_tolerance
        self.idle_decisions = self.escort_decisions = self.replans = self.strays = 0
        self.active_decisions = 0  # the L0 count of P2, as the planner executes it
        self.wait_target: NDArray[np.float64] | None = None  # the spot of a wait plan
        self.wait_age = 0  # periods the victim was seen moving before the attack
        self.wait_best: tuple[float, NDArray[np.float64] | None] = (np.inf, None)

    def on_knowledge(self) -> None:
        """The NLP (``RecedingHorizon``) and the macro-action rollouts, from what the planner
        knows."""
        super().on_knowledge()
        self.plan: dict | None = None
        # the rollouts run through the full model, compiled like the NLP (or the true victim)
        self.roller = self.knowledge.predictor or self.predictor_for(codegen=self.codegen)
        self.grid = self.grid_d * self.radius  # victim frame, length units
        self.tolerance = self.replan_tolerance * self.radius

    def stats(self) -> PlannerStats:
        return replace(super().stats(), idle_decisions=self.idle_decisions,
                       active_decisions=self.active_decisions,
                       escort_decisions=self.escort_decisions, replans=self.replans,
                       strays=self.strays)

    def cost_to_go(self, poses: NDArray, attacker: NDArray, speed: float) -> NDArray:
        """Active steps (n,) an always-moving escort still needs: the victim's turn-then-line
        path to the trap at ``speed``, and the attacker's catch-up to the spot it pushes from
        (:meth:`pushing_spot`)."""
        steps = dubins_length(poses, self.trap, self.turn_radius) / (speed * self.period)
        gap = np.hypot(*(attacker - self.pushing_spot(poses)).T)
        catch = gap / (max(self.mu - speed, 0.1 * self.mu) * self.period)
        return self.togo_weight * (steps + catch)

    def pushing_spot(self, poses: NDArray) -> NDArray[np.float64]:
        """Where an escort pushes victims at ``poses`` (n, 3) toward the trap from (n, 2):
        0.6 D^ out, half the sector's half-angle off the heading, on the side away from the
        trap (a victim turns away from what it senses)."""
        heading = np.column_stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])])
        to_trap = self.trap - poses[:, :2]
        left = heading[:, 0] * to_trap[:, 1] - heading[:, 1] * to_trap[:, 0] > 0
        half = 0.5 * max(abs(self.alpha[0]), abs(self.alpha[1]))
        bearing = poses[:, 2] + np.where(left, -half, half)
        return poses[:, :2] + 0.6 * self.radius * np.column_stack([np.cos(bearing),
                                                                  np.sin(bearing)])

    def attack_move(self, d: Decision) -> NDArray[np.float64]:
        away = d.attacker - d.next_pose[:2]
        gap = float(np.hypot(*away))
        if gap < self.eta + self.reach:  # (27d): the victim comes at the attacker: step back
            move = self.mu * away / max(gap, 1e-12)
            self.plan = None
        else:
            move = self._decide(d)
        self.active_decisions += bool(np.any(move != 0.0))
        return move

    def _decide(self, d: Decision) -> NDArray[np.float64]:
        speed = max(float(d.now.vel[0]), 0.25 * self.sc.victim.max_speed)
        if self.turn_radius is None:
            self.turn_radius = self.probe_turn_radius(speed)
        keep = self._keep_plan(d)
        if keep:
            self.plan["age"] += 1
            return self._follow(d)
        self.replans += 1
        if keep is None:  # the victim left the predicted path: escort until the next replan
            self.strays += 1
            return self._escort(d)
        # standing still, the current plan's waypoint, and the grid
        current = [self.plan["waypoint"]] if self.plan and self.plan["kind"] == "macro" else []
        grid = from_body(np.tile(d.next_pose, (len(self.grid), 1)), self.grid)
        waypoints = np.vstack([d.attacker, *current, grid])
        victim, attacker = self.roller.waypoint_rollouts(
            d.next_pose, d.next_vel, d.attacker, waypoints, self.n_roll, self.reach)
        cost = self.score(victim, attacker, d.attacker, speed)
        b, j = np.unravel_index(int(np.argmin(cost)), cost.shape)
        escort = float(self.cost_to_go(d.next_pose[None], d.attacker[None], speed)[0])
        if not cost[b, j] < escort:
            return self._escort(d)
        self.plan = {"kind": "macro", "age": 0, "end": int(j), "waypoint": waypoints[b],
                     "path": victim[b, :, :2]}
        return self._follow(d)

    def score(self, victim: NDArray, attacker: NDArray, origin: NDArray, speed: float,
              counted: NDArray | None = None) -> NDArray[np.float64]:
        """The cost (k, n) of ending each of k rollouts (victim poses (k, n, 3), attacker
        positions (k, n, 2), from ``origin`` (2,)) at each instant: its active steps, the price
        on time and the cost-to-go, inf where a constraint failed by then or the trap was
        reached before. ``counted`` (k, n): the instants that belong to the attack (None: all);
        moves and time before them are free, and (27d) holds from them on."""
        k, n = victim.shape[:2]
        counted = np.ones((k, n), dtype=bool) if counted is None else counted
        moves = np.hypot(*np.diff(np.concatenate([np.tile(origin, (k, 1, 1)), attacker],
                                                 axis=1), axis=1).transpose(2, 0, 1))
        active = np.cumsum((moves > 1e-9) & counted, axis=1)
        gap = np.hypot(*(attacker - victim[:, :, :2]).transpose(2, 0, 1))
        at_goal = np.hypot(*(victim[:, :, :2] - self.goal).transpose(2, 0, 1)) <= (
            self.sc.victim.goal_tolerance)
        band = (gap >= self.eta) & (gap <= self.eta_max)
        # clear of the static obstacles at every period (its moves, at most mu T~, are shorter
        # than the attacker's diameter in the presets, so the path between is clear too)
        ok = np.cumprod((band | ~counted) & ~at_goal & self.clear_of_statics(attacker),
                        axis=1) > 0
        arrived = self.trap_distance(victim.reshape(-1, 3)[:, :2]).reshape(k, n) <= self.delta
        togo = self.cost_to_go(victim.reshape(-1, 3), attacker.reshape(-1, 2), speed)
        togo = np.where(arrived, 0.0, togo.reshape(k, n))
        after = np.cumsum(arrived, axis=1) - arrived > 0  # instants after the trap was reached
        cost = active + self.time_weight * np.cumsum(counted, axis=1) + togo
        return np.where(ok & counted & ~after, cost, np.inf)

    def before_attack(self, now: VictimEstimate, p_a: NDArray[np.float64]
                      ) -> NDArray[np.float64] | None:
        """With a planned start and ``plan_wait``: the attacker may instead wait on a spot
        ahead of the victim beside T_g, chosen by the same rollouts (:meth:`_plan_wait`), and
        the attack starts when the victim comes within D^ + eta of it; otherwise, and when no
        such spot beats the escort from the planned start p_s, the start rule of every MPC
        planner."""
        fallback = super().before_attack(now, p_a)  # p_s kept current, and its start rule
        if not (self.plan_wait and self.planned_start):
            return fallback
        speed = float(now.vel[0])
        part = self.wait_age % self.replan_every
        if speed > 0.0 and self.turn_radius is not None and part < WAIT_PARTS:
            tic = time.perf_counter()
            best = self._plan_wait(now, p_a, speed, part)
            if part == 0 or best[0] < self.wait_best[0]:
                self.wait_best = best
            if part == WAIT_PARTS - 1:  # the whole grid is scored: choose
                start = np.array([*self.start_point, np.arctan2(*self.track_dir[::-1])])
                escort = float(self.cost_to_go(
                    start[None], (self.start_point + self.start_offset)[None], speed)[0])
                self.wait_target = self.wait_best[1] if self.wait_best[0] < escort else None
            self.plan_ms.append(1e3 * (time.perf_counter() - tic))  # a decision's compute too
        self.wait_age += speed > 0.0
        if self.wait_target is None:
            return fallback
        u = self.track_dir
        if np.hypot(*(now.position - p_a)) <= self.radius + self.eta or float(
                (now.position - self.wait_target) @ u) >= 0.0:
            self.entry_rule = "wait spot"
            self.start_lead = float((self.entry.position - now.position) @ u)
            return None
        return self.wait_target

    def _plan_wait(self, now: VictimEstimate, p_a: NDArray, speed: float, part: int
                   ) -> tuple[float, NDArray[np.float64] | None]:
        """The best cost and spot of one part of the wait grid ((inf, None) if none holds). The
        grid: ``WAIT_AHEAD`` spots along T_g every D^ / 4 from D^ + eta ahead of the victim
        (none more than D^ / 2 past p_e), each also ``beside`` D^ off T_g; part ``part`` of
        ``WAIT_PARTS`` holds every ``WAIT_PARTS``-th row along. Each spot is rolled out over
        twice ``horizon_s`` with the attacker going there at mu and standing, the victim
        driving on; the attack counts from the instant the victim is within D^ + eta. The
        parts share one shape, so the batched rollout is built (and compiled) once."""
        u = self.track_dir
        left = np.array([-u[1], u[0]])
        along_v = float((now.position - self.start) @ u)
        along_e = float((self.entry.position - self.start) @ u)
        rows = np.arange(part, WAIT_AHEAD, WAIT_PARTS)
        alongs = along_v + self.radius + self.eta + 0.25 * self.radius * rows
        beside = self.beside_d * self.radius
        spots = (self.start + alongs[:, None, None] * u
                 + beside[None, :, None] * left).reshape(-1, 2)
        usable = (np.repeat(alongs, len(beside)) <= along_e + 0.5 * self.radius) & (
            self.clear_of_statics(spots))
        if not usable.any():
            return np.inf, None
        victim, attacker = self.roller.waypoint_rollouts(now.pose, now.vel, p_a, spots,
                                                         2 * self.n_roll, self.reach)
        near = np.hypot(*(attacker - victim[:, :, :2]).transpose(2, 0, 1)) <= (
            self.radius + self.eta)
        cost = self.score(victim, attacker, p_a, speed, np.cumsum(near, axis=1) > 0)
        cost[~usable] = np.inf
        b, j = np.unravel_index(int(np.argmin(cost)), cost.shape)
        return float(cost[b, j]), spots[b]

    def _escort(self, d: Decision) -> NDArray[np.float64]:
        """Escort (mpc-p2's move) until the next replan."""
        self.plan = {"kind": "escort", "age": 0, "end": self.escort_every}
        return self._follow(d)

    def _keep_plan(self, d: Decision) -> bool | None:
        """True: go on with the plan; False: its time is up, plan anew; None: the victim left
        the predicted path."""
        plan = self.plan
        if plan is None or plan["age"] + 1 > min(plan["end"], self.replan_every):
            return False
        if plan["kind"] == "escort":
            return True
        expected = plan["path"][plan["age"]]  # the rollout's victim, one period after decision
        if float(np.hypot(*(d.now.position - expected))) <= self.tolerance:
            return True
        return None

    def _follow(self, d: Decision) -> NDArray[np.float64]:
        if self.plan["kind"] == "escort":
            self.escort_decisions += 1
            return super().attack_move(d)
        move = self.velocity_to(d.attacker, self.plan["waypoint"])
        if not move.any():
            self.idle_decisions += 1
        return move


__all__ = ["MacroP2"]
