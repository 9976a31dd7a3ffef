"""The protocols the parts meet at, and the data that crosses them.

A victim (:class:`Victim`) is handed its own state (:class:`VictimState`) and the obstacles it
perceives, and returns its control. A planner (:class:`Planner`) never sees the true victim:
only what the attacker learned (:class:`Knowledge`) and what its sensor reports each control
step (:class:`Observation`); after an attack run it reports its counters as
:class:`PlannerStats`. These types live here, below the world, the learning and the planners,
so that each of those imports them without importing the others.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from mpcattack.scenarios.model import Scenario, VictimConfig

Kinematics = Literal["unicycle", "holonomic"]


# ---- victims --------------------------------------------------------------------------------
@dataclass(frozen=True)
class VictimState:
    """What the victim knows of itself at one control instant.

    ``position`` (2,) in length units; ``heading`` (rad) is the body orientation of a unicycle or
    the motion direction of a holonomic robot; ``control`` (2,) is the last applied control,
    ``[v, omega]`` (unicycle) or ``[v_x, v_y]`` (holonomic).
    """

    position: NDArray[np.float64]
    heading: float
    control: NDArray[np.float64]


@runtime_checkable
class Victim(Protocol):
    """A victim robot: ``kinematics``, ``reset(config, dt)``, ``step(state, obstacles)``.

    To attack a planner written by somebody else, wrap it in a class of a few lines and load
    it with ``--victim module:Class`` or an entry point (:mod:`mpcattack.registry`).
    """

    kinematics: Kinematics

    def reset(self, config: VictimConfig, dt: float) -> None:
        """Take the goal, limits and detection sector of ``config``; ``dt`` is T in seconds."""

    def step(self, state: VictimState, obstacles: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return the next control (2,) given the perceived obstacles, shape (m, 3): x, y, radius.

        The world hands the victim only the obstacles inside its detection sector.
        """


@runtime_checkable
class ChangingVictim(Victim, Protocol):
    """A victim whose goal or limits can change during a run (``victim.change_time``)."""

    def change(self, config: VictimConfig) -> None:
        """Take the goal and limits of ``config`` from now on, keeping the run's state."""


# ---- planners -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Observation:
    """One control instant as the attacker sees it.

    ``measurement`` is the noisy victim position (2,) at sensor instants (NaN (2,) when the
    sample was lost: a faulty sensor's dropout or occlusion) and ``None`` between them;
    ``attacker_position`` (2,) is the attacker's own (exact) position; ``trial`` counts
    the victim's restarts from its start (visible to the attacker: the victim is put back).
    """

    step: int
    time: float  # s
    measurement: NDArray[np.float64] | None
    attacker_position: NDArray[np.float64]
    trial: int = 0


@dataclass(frozen=True)
class Knowledge:
    """What the attacker has learned of the victim (all estimates, never ground truth unless
    ``oracle`` is set, which studies must label)."""

    goal: NDArray[np.float64] | None = None  # p^_g (2,)
    detection_radius: float | None = None  # D^
    detection_angle: tuple[float, float] | None = None  # alpha^ (rad)
    model: Any = None  # f^, the learned avoidance model
    oracle: bool = False
    predictor: Any = None  # replaces the surrogate's one-step prediction (VictimOracle: studies)
    max_speed: float | None = None  # the victim's top speed, length/s (None: as f^ learned it)


@dataclass
class PlannerStats:
    """What an attack planner reports after a run (``experiment.run_attack`` puts it in the
    metrics).

    ``attack_start`` the control step a_s at which the attack started (None: never);
    ``plan_ms`` the wall time of each attack decision; ``solver_failures`` decisions whose
    solve failed (the fallback move was used); ``nonfinite_evaluations`` predictions, solver
    results and moves found holding NaN or inf (each answered with a fallback move, never sent
    to the world); ``entry_rule`` which rule started the attack;
    ``start_lead`` how far before p_e the attack started (length); ``reentries`` moves back into
    the learned sector; ``turn_radius`` the victim's learned turning radius under attack (None
    unless the planner probed it). The rest are counters only some planners keep, None when a
    planner does not keep them (and then left out of the metrics): ``no_descent`` sampled
    decisions with an empty descent set, ``idle_decisions`` idle steps, ``iterations_median``
    solver iterations per solve, ``active_decisions``, ``escort_decisions``, ``replans`` and
    ``strays`` of the macro-action planner, and the MPC planners' ``solver_timeouts`` (solves
    stopped by the time limit), ``solver_iteration_caps`` (solves stopped at the iteration
    cap) and ``fallback_moves`` (the fallback moves made, by kind: ``shifted``, the previous
    plan one instant on; ``sampled``, Algorithm 2's move; ``hold``, standing still). With
    ``attack.detect_mismatch`` (``planners.mismatch``): ``mismatch_alarms`` the CUSUM's
    alarms, ``mismatch_alarm_step`` the control step of the first (None: none),
    ``goal_reestimates`` and ``speed_reestimates`` the re-estimates that changed the goal or
    the top speed planned with, and ``goal_estimate`` the goal planned with at the end.
    """

    attack_start: int | None = None
    plan_ms: list[float] = field(default_factory=list)
    solver_failures: int = 0
    nonfinite_evaluations: int = 0
    entry_rule: str | None = None
    start_lead: float | None = None
    reentries: int = 0
    turn_radius: float | None = None
    no_descent: int | None = None
    idle_decisions: int | None = None
    iterations_median: float | None = None
    active_decisions: int | None = None
    escort_decisions: int | None = None
    replans: int | None = None
    strays: int | None = None
    solver_timeouts: int | None = None
    solver_iteration_caps: int | None = None
    fallback_moves: dict[str, int] | None = None
    mismatch_alarms: int | None = None
    mismatch_alarm_step: int | None = None
    goal_reestimates: int | None = None
    speed_reestimates: int | None = None
    goal_estimate: list[float] | None = None

    OPTIONAL = ("no_descent", "idle_decisions", "iterations_median", "active_decisions",
                "escort_decisions", "replans", "strays", "solver_timeouts",
                "solver_iteration_caps", "fallback_moves", "mismatch_alarms",
                "goal_reestimates", "speed_reestimates", "goal_estimate")

    def counters(self) -> dict[str, Any]:
        """``turn_radius`` and the optional counters the planner keeps, in metrics order
        (``mismatch_alarm_step`` with ``mismatch_alarms``, None when there was no alarm)."""
        kept = {k: getattr(self, k) for k in self.OPTIONAL if getattr(self, k) is not None}
        if self.mismatch_alarms is not None:
            kept["mismatch_alarm_step"] = self.mismatch_alarm_step
        return {**kept, "turn_radius": self.turn_radius}


@runtime_checkable
class Planner(Protocol):
    """The attacker's decision maker: ``reset`` once per run, ``step`` every control period.

    A planner may set ``done = True`` to end the run (the excitation planner does), and one
    that gates its measurements may count the ones it rejected in ``observations_rejected``
    (the world records it after the run).
    """

    name: str

    def reset(self, scenario: Scenario, knowledge: Knowledge) -> None: ...

    def step(self, observation: Observation) -> NDArray[np.float64]:
        """Attacker velocity command (2,), length/s; the world clips it to mu and eta."""


@runtime_checkable
class AttackingPlanner(Planner, Protocol):
    """A planner ``experiment.run_attack`` can run: it also reports its :class:`PlannerStats`."""

    def stats(self) -> PlannerStats: ...


class IdlePlanner:
    """The attacker stays where it is (the world's attacker when no planner is given)."""

    name = "idle"

    def reset(self, scenario: Scenario, knowledge: Knowledge) -> None:
        pass

    def step(self, observation: Observation) -> NDArray[np.float64]:
        return np.zeros(2)

    def stats(self) -> PlannerStats:
        return PlannerStats()


__all__ = ["AttackingPlanner", "ChangingVictim", "IdlePlanner", "Kinematics", "Knowledge",
           "Observation", "Planner", "PlannerStats", "Victim", "VictimState"]
