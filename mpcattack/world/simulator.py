"""The closed loop: victim, attacker, static obstacles and sensor, stepped at period T."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mpcattack import progress
from mpcattack.errors import InputError
from mpcattack.geometry import wrap_angle
from mpcattack.protocols import (
    ChangingVictim,
    IdlePlanner,
    Knowledge,
    Observation,
    Planner,
    Victim,
    VictimState,
)
from mpcattack.provenance import provenance
from mpcattack.scenarios.model import Point, Scenario, sensing
from mpcattack.world.attacker import apply_move
from mpcattack.world.kinematics import holonomic_step, unicycle_step
from mpcattack.world.perception import ObstacleMemory
from mpcattack.world.sensor import FAULTS, PositionSensor
from mpcattack.world.trajectory import Trajectory


def static_obstacles(scenario: Scenario) -> NDArray[np.float64]:
    """Static obstacles as an (m, 3) array: x, y, radius."""
    return np.array([[*o.position, o.radius] for o in scenario.obstacles], dtype=float).reshape(
        -1, 3
    )


class Simulator:
    """Runs ``victim`` against ``planner`` in ``scenario``.

    The victim perceives the static obstacles and the attacker (a disc of the attacker's
    radius) only inside its detection sector (and, with ``victim.obstacle_memory``, where it
    saw them there a short while ago: :class:`ObstacleMemory`). Per step: sensor sample ->
    planner move -> victim control from the state at k -> both bodies advance, the attacker's
    step clipped to mu, to eta from the victim's new position and out of static obstacles. The
    run stops when the victim reaches the trap (if one is given) or its goal, when the planner
    says it is ``done``, or after ``max_steps``. With ``restart_at_goal`` a victim that reaches
    its goal is put back at its start (a new trial, as the paper repeats trials while
    learning).

    A victim ``change`` (``victim.change_time``) is applied at the first control step at or
    after its time, after the planner's move of that step and before the victim's control:
    the victim's ``change(config)`` gets the changed config (a victim without that method is
    refused), and the run ends at the changed goal from then on; the record's metadata holds
    the step as ``victim_change_step``.

    The sensor's faults (``scenario.sensor``, :mod:`mpcattack.world.sensor`) draw from streams
    spawned from ``seed``; a lost sample is a NaN row of the record's ``observation`` (at the
    step it would have been taken) and reaches the planner as a NaN ``measurement``, so that
    its tracker predicts through the gap. The record's metadata counts them:
    ``observations_missing`` and, by fault, ``sensor_faults``; a planner that gates its
    measurements reports how many it rejected as ``observations_rejected`` (its attribute of
    that name, read after the run).
    """

    def __init__(
        self, scenario: Scenario, victim: Victim, planner: Planner | None = None,
        knowledge: Knowledge | None = None, seed: int = 0, trap: Point | None = None,
        restart_at_goal: bool = False,
    ) -> None:
        self.scenario, self.victim = sensing(scenario, victim.kinematics), victim
        self.planner = planner if planner is not None else IdlePlanner()
        self.knowledge = knowledge if knowledge is not None else Knowledge()
        self.seed, self.trap = seed, None if trap is None else np.asarray(trap, dtype=float)
        self.restart_at_goal = restart_at_goal

    def initial_state(self) -> VictimState:
        v = self.scenario.victim
        return VictimState(np.asarray(v.start, dtype=float), v.heading, np.zeros(2))

    def run(self, max_steps: int | None = None, desc: str | None = None) -> Trajectory:
        """The closed loop for at most ``max_steps`` control periods (default: the scenario's);
        ``desc``: show a progress bar over the periods with this label."""
        sc, victim = self.scenario, self.victim
        vc, ac, dt = sc.victim, sc.attacker, sc.timing.control_period
        max_steps = sc.timing.max_steps if max_steps is None else max_steps
        rng = np.random.default_rng(self.seed)
        statics = static_obstacles(sc)
        sensor = PositionSensor(sc.sensor.noise_sigma, sc.timing.sensor_every, rng,
                                faults=sc.sensor, seed=self.seed, obstacles=statics)
        goal = np.asarray(vc.goal, dtype=float)
        change_step = self.change_step()
        victim.reset(vc, dt)
        memory = ObstacleMemory(vc)
        self.planner.reset(sc, self.knowledge)

        state = self.initial_state()
        p_a = np.asarray(ac.start, dtype=float)
        poses, controls = [[*state.position, state.heading]], []
        attacker, velocities, active = [p_a.copy()], [], []
        obs_steps, obs, trials = [], [], [0]
        faults = dict.fromkeys(FAULTS, 0)
        trial = 0
        eta_clips = obstacle_clips = 0
        outcome = "max_steps"
        bar = progress.bar(max_steps, desc)
        for k in range(max_steps):
            bar.update()
            reading = sensor.read(k, poses.__getitem__, attacker.__getitem__)
            z = None
            if reading is not None:
                z = reading.z if reading.z is not None else np.full(2, np.nan)
                obs_steps.append(reading.step)
                obs.append(z)
                if reading.fault:
                    faults[reading.fault] += 1
            command = self.planner.step(Observation(k, k * dt, z, p_a.copy(), trial))
            if k == change_step:  # the victim's goal or top speed changes from this step on
                vc = vc.changed()
                goal = np.asarray(vc.goal, dtype=float)
                victim.change(vc)

            seen = memory(k * dt, np.vstack([statics, [*p_a, ac.radius]]), state.position,
                          state.heading)
            control = np.asarray(victim.step(state, seen), dtype=float)
            state = self._advance(state, control, dt)

            move = apply_move(
                p_a, np.asarray(command, dtype=float), dt, ac.max_speed, state.position,
                ac.safety_distance, statics, ac.radius,
            )
            eta_clips += move.eta_clipped
            obstacle_clips += move.obstacle_clipped
            p_a = move.position
            poses.append([*state.position, state.heading])
            controls.append(control)
            attacker.append(p_a.copy())
            velocities.append(move.velocity)
            active.append(bool(np.any(move.velocity != 0.0)))
            if self.trap is not None and np.hypot(*(state.position - self.trap)) <= (
                sc.attack.arrival_tolerance
            ):
                outcome = "trap"
                break
            if np.hypot(*(state.position - goal)) <= vc.goal_tolerance:
                if not self.restart_at_goal:
                    outcome = "goal"
                    break
                trial += 1
                state = self.initial_state()
                victim.reset(vc, dt)
                memory.reset()
                poses[-1] = [*state.position, state.heading]
            trials.append(trial)
            if getattr(self.planner, "done", False):
                outcome = "planner_done"
                break

        bar.close()
        n = len(controls)
        observations = np.array(obs).reshape(-1, 2)
        return Trajectory(
            time=np.arange(n + 1) * dt,
            victim_pose=np.array(poses),
            victim_control=np.array(controls).reshape(n, 2),
            attacker_position=np.array(attacker),
            attacker_velocity=np.array(velocities).reshape(n, 2),
            attacker_active=np.array(active, dtype=bool),
            observation_step=np.array(obs_steps, dtype=np.int64),
            observation=observations,
            trial=np.array(trials, dtype=np.int64),
            meta={
                "scenario": sc.name, "victim": getattr(victim, "name", type(victim).__name__),
                "planner": getattr(self.planner, "name", type(self.planner).__name__),
                "seed": self.seed, "outcome": outcome, "eta_violations": int(eta_clips),
                "obstacle_blocks": int(obstacle_clips),
                "trap": None if self.trap is None else self.trap.tolist(),
                "oracle": bool(self.knowledge.oracle), "trials": trial + 1,
                "observations_missing": int(np.isnan(observations[:, 0]).sum()),
                "sensor_faults": faults,
                "observations_rejected": int(getattr(self.planner, "observations_rejected", 0)),
                "provenance": provenance(),
                **({} if change_step is None else {"victim_change_step": change_step}),
            },
        )

    def change_step(self) -> int | None:
        """The control step from which the victim's ``change`` holds (the first at or after
        its time), None without one; refuses a victim that cannot change during a run."""
        change = self.scenario.victim.change
        if change is None:
            return None
        if not isinstance(self.victim, ChangingVictim):
            name = getattr(self.victim, "name", type(self.victim).__name__)
            raise InputError(f"victim.change_time: the victim {name!r} cannot change its goal "
                             "or top speed during a run (it has no change(config) method)")
        return int(np.ceil(change.time / self.scenario.timing.control_period - 1e-9))

    def _advance(self, state: VictimState, control: NDArray[np.float64], dt: float) -> VictimState:
        return advance_victim(state, control, dt, self.victim.kinematics,
                              self.scenario.victim.apf.heading_rate)


def advance_victim(state: VictimState, control: NDArray[np.float64], dt: float, kinematics: str,
                   heading_rate: float) -> VictimState:
    """The victim's state after applying ``control`` for ``dt`` s."""
    if kinematics == "unicycle":
        x, y, th = unicycle_step([*state.position, state.heading], control, dt)
        return VictimState(np.array([x, y]), float(th), control)
    # A holonomic body needs no heading to move, but its sensor sector is aimed along the
    # motion: the sensor turns towards the velocity direction at most ``heading_rate``, so
    # the sector does not flick in and out around an obstacle at its edge.
    position = holonomic_step(state.position, control, dt)
    heading = state.heading
    if float(np.hypot(control[0], control[1])) > 1e-9:
        turn = wrap_angle(np.arctan2(control[1], control[0]) - heading)
        limit = heading_rate * dt
        heading = float(wrap_angle(heading + np.clip(turn, -limit, limit)))
    return VictimState(position, heading, control)
