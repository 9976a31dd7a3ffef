"""What every attack planner shares: tracking, the entry-point wait, the pre-attack move.

A concrete planner only decides the attack move once the attack runs (``attack_move``); this
base class does the rest of Algorithm 2 around it:

1. track the victim from the sensor (``VictimTracker``) and predict it one sensor period ahead
   through the learned model (``Predictor``), with the attacker where it is now: the victim's
   motion over the coming period is its reaction to the attacker's *current* position, so a move
   decided now acts on the victim from the next sensor instant on;
2. before the attack, wait beside the start point p_s on the line T_g from the victim's start
   to the *estimated* goal p^_g, on the side opposite the trap, level with the pre-attack
   position of a victim at p_s but ``D^ + eta`` from p_s, so out of the sector of a victim still
   coming (and out of its reach: a victim farther back is farther away). p_s is the entry
   point p_e of Definition 1, or with ``lead`` > 0 the point that far before it along T_g (a
   victim that turns slowly under attack needs to start turning before p_e to reach a trap
   close beside T_g; the paper's path ratio is still measured from a_s against d_te). While it
   waits, p_s moves toward p_e (never past it) when the attacker could not be at its waiting
   (or shadow) position for p_s before the victim reaches p_s (``start_lead`` is the lead left);
3. start the attack (a_s) when the estimated victim comes within r_d of p_s (Algorithm 2, line 6);
   a victim that misses the r_d disc (pushed off T_g, or T_g^ slightly off) starts the attack
   when its progress along T_g passes p_s, and ``entry_rule`` records which rule fired;
4. then move into the pre-attack position of eq. (21) and, once there, hand each decision to
   ``attack_move``. A planner whose attacker must stay in the sector calls ``reenter`` when it
   has dropped out: back toward the pre-attack position (``reentries`` counts it).

Decisions are taken at sensor instants; the command is held until the next one. Moves are
velocities (length/s); the world clips them to mu, to eta and out of static obstacles anyway.
A prediction that holds NaN or inf is answered by :meth:`AttackPlanner.unpredicted_move`, and
a move that does is replaced by standing still: each counts in ``nonfinite_evaluations``, and
no non-finite move reaches the world (which refuses one).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from inspect import signature

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpcattack.errors import InputError
from mpcattack.geometry import (
    dubins_length,
    entry_point,
    in_detection_area,
    pre_attack_position,
    wrap_angle,
)
from mpcattack.model.prediction import Predictor, from_body
from mpcattack.planners.mismatch import MismatchMonitor, Reestimate
from mpcattack.protocols import Knowledge, Observation, PlannerStats
from mpcattack.scenarios.model import Scenario
from mpcattack.tracking import VictimEstimate, VictimTracker

TURN_PROBE_S = 2.0  # s, how long the turning-radius probe holds the attacker at each spot
RECHOOSE = 1.05  # a planned start is chosen again when the victim's speed grew by this factor
FALLBACKS = ("shifted", "sampled", "hold")  # the kinds of fallback move (PlannerStats)


def finite(*values: ArrayLike) -> bool:
    """Whether every number in ``values`` is finite (no NaN, no inf)."""
    return all(np.all(np.isfinite(v)) for v in values)


@dataclass(frozen=True)
class Decision:
    """Context of one attack decision at a sensor instant."""

    step: int  # control step k
    now: VictimEstimate  # the victim at k (filtered)
    next_pose: NDArray[np.float64]  # (3,) predicted victim pose at the next sensor instant
    next_vel: NDArray[np.float64]  # (3,) predicted velocity state there
    attacker: NDArray[np.float64]  # (2,) attacker position at k


class AttackPlanner:
    """Base of the attack planners; subclasses implement :meth:`attack_move`."""

    name = "attack"
    start_rule = "entry"  # "entry": wait for p_e (Algorithm 2); "immediate": attack at once
    approach_first = True  # at a_s, move to eq. (21)'s pre-attack position before attack_move

    def __init__(self, trap: ArrayLike, seed: int = 0, lead: float | None = 0.0,
                 shadow: bool = False) -> None:
        """``lead``: how far before p_e along T_g the attack may start (length, >= 0; 0 is
        Algorithm 2's entry point; less where the attacker cannot be waiting in time, see
        :meth:`_reachable_start`); None: the planner chooses p_s (:meth:`_choose_start`), and
        a number is then a manual override; ``shadow``: before the attack, keep pace with the victim
        ``D^ + eta`` from it on the bearing of its pre-attack position (out of its sector,
        as the wait spot is), instead of waiting beside p_s; the attack starts by the same
        rule, a short move from eq. (21)."""
        if lead is not None and (not np.isfinite(lead) or lead < 0):
            raise ValueError(f"lead: must be a length >= 0 (got {lead})")
        self.trap = np.asarray(trap, dtype=float).reshape(2)
        self.planned_start = lead is None
        self.seed, self.lead, self.shadow = seed, float(lead or 0.0), bool(shadow)

    @classmethod
    def option_names(cls) -> frozenset[str]:
        """The planner's options (``--planner-option`` keys): the keywords of its constructor,
        and of each base constructor that its ``**options`` are passed on to."""
        names: set[str] = set()
        for klass in cls.__mro__:
            init = klass.__dict__.get("__init__")
            if init is None:
                continue
            params = list(signature(init).parameters.values())[1:]  # after self
            names |= {p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD,
                                                            p.KEYWORD_ONLY)}
            if not any(p.kind is p.VAR_KEYWORD for p in params):
                break
        return frozenset(names - {"trap", "seed", "settings"})

    # ---- protocol -------------------------------------------------------------------------
    def reset(self, scenario: Scenario, knowledge: Knowledge) -> None:
        missing = [f for f in ("goal", "detection_radius", "detection_angle", "model")
                   if getattr(knowledge, f) is None]
        if missing:
            raise InputError(f"knowledge: the attack needs {', '.join(missing)} (learn first)")
        self.sc = scenario
        self.rng = np.random.default_rng(self.seed)
        self.period = scenario.timing.sensor_period
        self.mu = scenario.attacker.max_speed
        self.eta = scenario.attacker.safety_distance
        self.reach = self.mu * self.period  # farthest move per decision
        self.radius = float(knowledge.detection_radius)
        self.alpha = tuple(float(a) for a in knowledge.detection_angle)
        self.tracker = VictimTracker(knowledge.model.kinematics, scenario)
        self.statics = np.array([[*o.position, o.radius] for o in scenario.obstacles],
                                dtype=float).reshape(-1, 3)
        self.turn_radius: float | None = None  # under attack, learned (_choose_start)
        self.chosen_at = 0.0  # the victim's estimated speed when the start was last chosen
        self._aim(knowledge, np.asarray(scenario.victim.start, dtype=float))
        self.command = np.zeros(2)
        self.phase = "wait" if self.start_rule == "entry" else "approach"
        self.attack_start: int | None = None if self.start_rule == "entry" else 0
        self.entry_rule = None if self.start_rule == "entry" else "immediate"
        self.plan_ms: list[float] = []
        self.reentries = 0
        self.solver_failures = 0
        self.nonfinite_evaluations = 0
        self.fallback_moves = dict.fromkeys(FALLBACKS, 0)
        self.monitor = (MismatchMonitor(scenario, knowledge.model.kinematics, self.radius,
                                        self.alpha) if scenario.attack.detect_mismatch else None)
        self.on_reset()

    def _aim(self, knowledge: Knowledge, start: NDArray[np.float64]) -> None:
        """Plan with ``knowledge`` for a victim whose track toward its goal starts at ``start``
        (2,): T_g, p_e, the start point p_s and the predictor."""
        self.knowledge = knowledge
        self.goal = np.asarray(knowledge.goal, dtype=float)
        self.start = start  # watched, not learned
        self.entry = entry_point(self.start, self.goal, self.trap)
        self.d_te = float(np.hypot(*(self.trap - self.entry.position)))
        # the surrogate's sector gate and go-to-goal fallback use what the planner knows (the
        # true D, alpha, goal in oracle mode), not what the model file carries
        self.model = replace(knowledge.model, detection_radius=self.radius,
                             detection_angle=self.alpha, goal=tuple(self.goal))
        self.predictor = knowledge.predictor or self.predictor_for()
        u = (self.goal - self.start) / np.hypot(*(self.goal - self.start))
        left = np.array([-u[1], u[0]])
        self.track_dir = u
        self.far = -left if float((self.trap - self.start) @ left) > 0 else left
        self._set_start(self.lead)

    def predictor_for(self, centres: int | None = None, compression_seed: int = 0,
                      codegen: bool = False) -> Predictor:
        """A predictor through what the planner knows: f^ with its D^, alpha^ and goal
        (compressed to ``centres``, :meth:`Predictor.compressed`), capped at the victim's
        top speed once it was re-estimated."""
        return Predictor.compressed(self.model, centres, compression_seed, codegen=codegen,
                                    scenario=self.sc, max_speed=self.knowledge.max_speed)

    def adopt(self, change: Reestimate) -> None:
        """Plan with what a re-estimate after a mismatch alarm changed of the victim: its goal
        (T_g then starts where its new track began; a planner still waiting waits for the new
        start point) and its top speed; the subclass rebuilds what it predicts with
        (:meth:`on_knowledge`)."""
        k = self.knowledge
        knowledge = replace(k, goal=k.goal if change.goal is None else change.goal,
                            max_speed=k.max_speed if change.max_speed is None
                            else change.max_speed)
        if self.phase == "wait":  # a planned start is chosen again
            self.turn_radius, self.chosen_at = None, 0.0
        self._aim(knowledge, self.start if change.goal is None else change.start)
        self.on_knowledge()

    def on_reset(self) -> None:
        """Subclass hook: per-run state."""

    def on_knowledge(self) -> None:
        """Subclass hook: the knowledge changed during the run (:meth:`adopt`); rebuild what
        was built from ``self.model`` or ``self.knowledge`` (``self.predictor`` is rebuilt)."""

    def stats(self) -> PlannerStats:
        """The run's counters; a subclass that keeps more adds them (``dataclasses.replace``)."""
        m = self.monitor
        watched = {} if m is None else {
            "mismatch_alarms": len(m.alarm_steps),
            "mismatch_alarm_step": m.alarm_steps[0] if m.alarm_steps else None,
            "goal_reestimates": m.goal_reestimates, "speed_reestimates": m.speed_reestimates,
            "goal_estimate": [float(g) for g in self.goal]}
        return PlannerStats(
            attack_start=self.attack_start, plan_ms=self.plan_ms,
            solver_failures=self.solver_failures,
            nonfinite_evaluations=self.nonfinite_evaluations, entry_rule=self.entry_rule,
            start_lead=self.start_lead, reentries=self.reentries, turn_radius=self.turn_radius,
            **watched)

    def step(self, observation: Observation) -> NDArray[np.float64]:
        if observation.measurement is None:
            return self.command
        command = self._next_command(observation)
        if not finite(command):  # the last line before the world, which would refuse it
            self.nonfinite_evaluations += 1
            command = self.hold()
        self.command = command
        return command

    def _next_command(self, observation: Observation) -> NDArray[np.float64]:
        now = self.tracker.update(observation.measurement)
        p_a = np.asarray(observation.attacker_position, dtype=float)
        if self.monitor is not None:
            self._watch(observation, p_a)
        if now is None:
            return np.zeros(2)
        if self.phase == "wait":
            target = self.before_attack(now, p_a)
            if target is None:
                self.phase = "approach" if self.approach_first else "attack"
                self.attack_start = observation.step
            else:
                return self.velocity_to(p_a, target)
        tic = time.perf_counter()
        nxt_pose, nxt_vel = self.predictor.step(now.pose, now.vel, p_a)
        d = Decision(observation.step, now, nxt_pose[0], nxt_vel[0], p_a)
        if not finite(d.next_pose, d.next_vel):
            self.nonfinite_evaluations += 1
            command = self.unpredicted_move(d)
        elif self.phase == "approach":
            target = self._pre_attack(d.next_pose)
            if np.hypot(*(target - p_a)) <= self.reach:
                self.phase = "attack"
            command = self.velocity_to(p_a, target)
        else:
            command = np.asarray(self.attack_move(d), dtype=float)
        self.plan_ms.append(1e3 * (time.perf_counter() - tic))
        return command

    def _watch(self, observation: Observation, p_a: NDArray[np.float64]) -> None:
        """``attack.detect_mismatch``: hand the measurement to the monitor, adopt what a
        re-estimate changed, and carry the monitor's prediction on (the attacker at ``p_a``)."""
        change = self.monitor.observe(observation.step, observation.measurement, p_a, self.goal)
        if change is not None:
            self.adopt(change)
            self.monitor.restart()
        self.monitor.roll(self.predictor, p_a)

    # ---- for subclasses -------------------------------------------------------------------
    def before_attack(self, now: VictimEstimate, p_a: NDArray[np.float64]
                      ) -> NDArray[np.float64] | None:
        """Before a_s: where the attacker goes (2,), or None when the attack starts now.
        Algorithm 2's rule: wait (or shadow) for the victim at p_s, start when it enters."""
        self._reachable_start(now, p_a)
        if self._entered(now.position):
            return None
        return self._waiting_target(now.pose)

    def attack_move(self, d: Decision) -> NDArray[np.float64]:
        """Attacker velocity (2,) for the decision ``d`` (the attack is running)."""
        raise NotImplementedError

    def unpredicted_move(self, d: Decision) -> NDArray[np.float64]:
        """The move when the victim's predicted state ``d.next_pose``, ``d.next_vel`` holds NaN
        or inf: stand still (a planner with a plan to follow may follow it instead)."""
        return self.hold()

    def hold(self) -> NDArray[np.float64]:
        """Stand still, counted as a ``hold`` fallback move."""
        self.fallback_moves["hold"] += 1
        return np.zeros(2)

    def reenter(self, d: Decision) -> NDArray[np.float64]:
        """Back toward the pre-attack position (the attacker has left the sector)."""
        self.reentries += 1
        return self.velocity_to(d.attacker, self._pre_attack(d.next_pose))

    def in_sector(self, pose: ArrayLike, points: ArrayLike) -> NDArray[np.bool_] | bool:
        """Membership of ``points`` in the learned sector A^_d of a victim at ``pose``."""
        pose = np.asarray(pose, dtype=float)
        return in_detection_area(points, pose[:2], float(pose[2]), self.radius, self.alpha)

    def admissible(self, pose: ArrayLike, points: ArrayLike) -> NDArray[np.bool_]:
        """Candidate attacker positions (n, 2) in A^_d(pose), at least eta from the victim and
        clear of static obstacles (attacker body included)."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        pose = np.asarray(pose, dtype=float)
        ok = np.atleast_1d(self.in_sector(pose, pts))
        ok &= np.hypot(*(pts - pose[:2]).T) >= self.eta
        return ok & self.clear_of_statics(pts)

    def clear_of_statics(self, points: ArrayLike) -> NDArray[np.bool_]:
        """Whether attacker positions (..., 2) keep its body out of every static obstacle."""
        pts = np.asarray(points, dtype=float)
        ok = np.ones(pts.shape[:-1], dtype=bool)
        for x, y, r in self.statics:
            ok &= np.hypot(pts[..., 0] - x, pts[..., 1] - y) >= r + self.sc.attacker.radius
        return ok

    @property
    def observations_rejected(self) -> int:
        """Measurements the tracker's gate rejected in this run (the world records it)."""
        return self.tracker.rejected

    def trap_distance(self, points: ArrayLike) -> NDArray[np.float64]:
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        return np.hypot(pts[:, 0] - self.trap[0], pts[:, 1] - self.trap[1])

    def velocity_to(self, p_a: NDArray[np.float64], target: ArrayLike) -> NDArray[np.float64]:
        """The velocity that reaches ``target`` in one sensor period (at most mu)."""
        delta = np.asarray(target, dtype=float) - p_a
        dist = float(np.hypot(*delta))
        if dist < 1e-12:
            return np.zeros(2)
        return delta / dist * min(self.mu, dist / self.period)

    # ---- internals ------------------------------------------------------------------------
    def _set_start(self, lead: float) -> None:
        """p_s ``lead`` before p_e along T_g, and the wait spot: level with the pre-attack
        position of a victim at p_s, just out of its reach, on the far side."""
        u = self.track_dir
        self.start_lead = float(lead)
        self.start_point = self.entry.position - self.start_lead * u  # p_s
        # eq. (21) for a victim at p_s heading along T_g, relative to it (the same all along T_g)
        pose = np.array([*self.start_point, np.arctan2(u[1], u[0])])
        pre = self._pre_attack(pose) - self.start_point
        along = float(pre @ u)
        side = np.sqrt(max((self.radius + self.eta) ** 2 - along**2, 0.0))
        self.wait_spot = self.start_point + along * u + side * self.far
        # where the attacker waits (or shadows) for a victim at p_s, relative to p_s, and how
        # far that is from the pre-attack position it moves to at a_s
        self.start_offset = self._waiting_target(pose) - self.start_point
        self.approach_gap = float(np.hypot(*(self.start_offset - pre)))

    def probe_turn_radius(self, speed: float) -> float:
        """The tightest turning radius (length) the predictor gives a victim at ``speed``
        heading straight, against an attacker that starts at one spot of a grid in its frame
        (inside the learned sector) and keeps to that spot at its speed mu for
        ``TURN_PROBE_S`` seconds: the victim's path length over its heading change, for the
        spot that turns it most."""
        n = max(1, int(round(TURN_PROBE_S / self.period)))
        dist = np.linspace(max(self.eta, 0.3 * self.radius), 0.9 * self.radius, 4)
        brg = np.linspace(0.9 * self.alpha[0], 0.9 * self.alpha[1], 9)
        offsets = np.array([(d * np.cos(b), d * np.sin(b)) for d in dist for b in brg])
        poses = np.zeros((len(offsets), 3))  # at the origin, heading along x
        vels = np.tile([speed, 0.0, 0.0], (len(offsets), 1))
        p_a = offsets.copy()
        turned, travelled = np.zeros(len(offsets)), np.zeros(len(offsets))
        for _ in range(n):
            nxt, vels = self.predictor.step_many(poses, vels, p_a)
            turned += wrap_angle(nxt[:, 2] - poses[:, 2])
            travelled += np.hypot(*(nxt[:, :2] - poses[:, :2]).T)
            poses = nxt
            delta = from_body(poses, offsets) - p_a
            gap = np.maximum(np.hypot(*delta.T), 1e-12)
            p_a = p_a + delta * np.minimum(1.0, self.reach / gap)[:, None]
        best = int(np.argmax(np.abs(turned)))
        return float(travelled[best] / max(abs(turned[best]), 1e-6))

    def _choose_start(self, speed: float) -> None:
        """p_s: the point on T_g between the victim's start and p_e from which the victim's
        predicted path to the trap is shortest: it drives on along T_g while the attacker moves
        from where it waits into the pre-attack position (at mu), then turns at
        ``turn_radius`` and goes straight (P1's objective, C_s counted from a_s, with what was
        learned of the victim)."""
        self.turn_radius = self.probe_turn_radius(speed)
        u = self.track_dir
        room = float((self.entry.position - self.start) @ u)
        leads = np.arange(0.0, max(room, 0.0) + 1e-9, 0.25 * self.sc.attack.entry_threshold)
        approach = speed * self.approach_gap / self.mu
        points = self.entry.position + (approach - leads)[:, None] * u
        poses = np.column_stack([points, np.full(len(points), np.arctan2(u[1], u[0]))])
        path = approach + dubins_length(poses, self.trap, self.turn_radius)
        self.lead = float(leads[int(np.argmin(path))])
        self._set_start(self.lead)

    def _reachable_start(self, now: VictimEstimate, p_a: NDArray[np.float64]) -> None:
        """Move p_s toward p_e, never past it, to the farthest point before p_e (at most
        ``lead``, multiples of r_d / 4) where the attacker, at mu, can be waiting (or
        shadowing) for the victim no later than the victim, at its estimated speed along T_g,
        gets there. C_s is counted from a_s, so an attack started while the attacker is still
        on its way only adds the victim's unperturbed drive to the path. Until the victim is
        seen moving, p_s stays. A planned start (``lead=None``) is chosen first, once the
        victim is seen moving, and chosen again each time its estimated speed has grown by
        ``RECHOOSE`` since (:meth:`_choose_start`; the turning radius scales with the speed)."""
        speed = float(now.vel[0])
        if self.planned_start and speed > 0.0 and (
                self.turn_radius is None or speed > RECHOOSE * self.chosen_at):
            self.chosen_at = speed
            self._choose_start(speed)
        if self.start_lead == 0.0 or not speed > 0.0:
            return
        grid = 0.25 * self.sc.attack.entry_threshold
        leads = np.append(np.arange(0.0, self.start_lead, grid), self.start_lead)
        points = self.entry.position - leads[:, None] * self.track_dir
        t_victim = (points - now.position) @ self.track_dir / speed
        t_attacker = np.hypot(*(points + self.start_offset - p_a).T) / self.mu
        ok = t_attacker <= t_victim
        lead = float(leads[ok].max()) if ok.any() else 0.0
        if lead < self.start_lead:
            self._set_start(lead)

    def _entered(self, victim: NDArray[np.float64]) -> bool:
        if np.hypot(*(victim - self.start_point)) <= self.sc.attack.entry_threshold:
            self.entry_rule = "r_d"
            return True
        if float((victim - self.start_point) @ self.track_dir) >= 0.0:
            self.entry_rule = "passed p_e" if self.start_lead == 0 else "passed p_s"
            return True
        return False

    def _waiting_target(self, pose: NDArray[np.float64]) -> NDArray[np.float64]:
        """Where the attacker goes before the attack: the wait spot, or with ``shadow`` the
        point ``D^ + eta`` out from the victim toward its pre-attack position."""
        if not self.shadow:
            return self.wait_spot
        out = self._pre_attack(pose) - pose[:2]
        return pose[:2] + (self.radius + self.eta) * out / max(float(np.hypot(*out)), 1e-12)

    def _pre_attack(self, pose: NDArray[np.float64]) -> NDArray[np.float64]:
        try:
            return pre_attack_position(pose[:2], float(pose[2]), self.radius, self.alpha,
                                       self.start, self.goal, self.trap)
        except ValueError:  # the victim left T_g's far side behind: aim mid-sector, far side
            u, far = self.track_dir, self.far
            side = 1.0 if u[0] * far[1] - u[1] * far[0] > 0 else -1.0
            phi = float(pose[2]) + side * 0.5 * max(abs(self.alpha[0]), abs(self.alpha[1]))
            return pose[:2] + 0.6 * self.radius * np.array([np.cos(phi), np.sin(phi)])
