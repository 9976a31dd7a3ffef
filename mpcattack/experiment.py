"""One attack experiment: knowledge (learned or oracle), the closed loop, and its metrics."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from mpcattack.errors import InputError
from mpcattack.geometry import convergence_region
from mpcattack.metrics import attack_metrics
from mpcattack.model.avoidance import AvoidanceModel
from mpcattack.protocols import Knowledge, Victim
from mpcattack.registry import make_planner
from mpcattack.scenarios.loader import check_trap
from mpcattack.scenarios.model import Scenario, sensing
from mpcattack.world.simulator import Simulator
from mpcattack.world.trajectory import Trajectory

ORACLE_LABEL = " (oracle)"  # after the planner's name: it predicted with the true victim


@dataclass
class AttackResult:
    trajectory: Trajectory
    metrics: dict


def oracle_path(model_path: str | Path) -> Path:
    """Where ``mpcattack learn`` writes the oracle model next to ``model_path``."""
    p = Path(model_path)
    return p.with_name(p.stem + "-oracle.npz")


def excitation_path(model_path: str | Path) -> Path:
    """Where ``mpcattack learn`` keeps the excitation run (Algorithm 1) of ``model_path``."""
    p = Path(model_path)
    return p.with_name(p.stem + "-excitation.npz")


def knowledge_from(model: AvoidanceModel, scenario: Scenario | None = None,
                   oracle: bool = False, victim: Victim | None = None) -> Knowledge:
    """What the planner may use. ``oracle``: the true D, alpha and goal of ``scenario`` with
    ``model`` (then the model fitted on ground-truth states) — an upper bound, labelled
    "oracle model". With ``victim`` as well, every prediction of the planner comes from that
    true victim (``VictimOracle``; ``--predictor true``, labelled "oracle"); what needs a
    smooth model (the MPC planners' NLP) still uses ``model``."""
    if oracle:
        if scenario is None:
            raise ValueError("scenario: the oracle needs the true victim parameters")
        from mpcattack.model.prediction import VictimOracle

        if victim is not None:
            scenario = sensing(scenario, victim.kinematics)
        v = scenario.victim
        predictor = None if victim is None else VictimOracle(scenario, victim)
        return Knowledge(np.asarray(v.goal, dtype=float), v.detection_radius,
                         tuple(v.detection_angle), model, oracle=True, predictor=predictor)
    needed = {"goal": model.goal, "detection_radius": model.detection_radius,
              "detection_angle": model.detection_angle}
    missing = [k for k, val in needed.items() if val is None]
    if missing:
        raise InputError(f"model: lacks {', '.join(missing)} (was it made by mpcattack learn?)")
    return Knowledge(np.asarray(model.goal, dtype=float), float(model.detection_radius),
                     tuple(model.detection_angle), model)


def parse_trap(text: str | None, scenario: Scenario,
               field: str = "--trap") -> tuple[float, float]:
    """``X,Y`` -> a checked trap; None -> the scenario's first trap; ``field`` names it in
    errors. Either must be within the victim's reach in one run (:func:`check_reach`)."""
    if text is None:
        trap = tuple(float(t) for t in scenario.attack.traps[0])
        check_reach(trap, scenario, "attack.traps[0]")
        return trap
    try:
        x, y = (float(t) for t in text.split(","))
    except ValueError:
        raise InputError(f"{field}: must be two numbers X,Y (got {text!r})") from None
    if not (np.isfinite(x) and np.isfinite(y)):
        raise InputError(f"{field}: must be finite (got {text!r})")
    check_trap((x, y), scenario.victim, scenario.attack.arrival_tolerance, field)
    check_reach((x, y), scenario, field)
    return x, y


def parse_traps(text: str, scenario: Scenario,
                field: str = "--traps") -> list[tuple[float, float]]:
    """``"all"`` (or nothing) -> the scenario's traps; ``"X,Y [X,Y ...]"`` -> those, checked."""
    tokens = text.split()
    if tokens in ([], ["all"]):
        traps = [(float(x), float(y)) for x, y in scenario.attack.traps]
        for i, trap in enumerate(traps):
            check_reach(trap, scenario, f"attack.traps[{i}]")
        return traps
    return [parse_trap(t, scenario, field) for t in tokens]


def _point(p: ArrayLike) -> str:
    return "(" + ", ".join(f"{float(v):g}" for v in p) + ")"


def run_reach(scenario: Scenario) -> float:
    """The farthest the victim can drive in one run (length units): ``victim.max_speed`` for
    ``timing.max_steps`` control periods."""
    t = scenario.timing
    return scenario.victim.max_speed * t.max_steps * t.control_period


def check_reach(trap: ArrayLike, scenario: Scenario, field: str) -> None:
    """Refuse a trap that the victim cannot come within ``attack.arrival_tolerance`` of in one
    run even driving straight at it at full speed: no attack can converge on it, and a run
    would only end at the step limit."""
    v, t, unit = scenario.victim, scenario.timing, scenario.length_unit
    reach = run_reach(scenario)
    allowed = reach + scenario.attack.arrival_tolerance
    distance = float(np.hypot(*(np.asarray(trap, dtype=float) - v.start)))
    if distance > allowed:
        raise InputError(
            f"{field}: the attack cannot converge on {_point(trap)}, {distance:.4g} {unit} from "
            f"victim.start {_point(v.start)}: in one run the victim drives at most {reach:.4g} "
            f"{unit} (victim.max_speed {v.max_speed:g} {unit}/s for timing.max_steps "
            f"{t.max_steps} x {t.control_period:g} s); a trap must lie within {allowed:.4g} "
            f"{unit} of victim.start (or raise timing.max_steps)")


def theorem2_warning(trap: ArrayLike, scenario: Scenario, kinematics: str,
                     field: str = "--trap") -> str | None:
    """Why Theorem 2 rules ``trap`` out, or None when it does not.

    Theorem 2's attack converges on a trap outside A_z1 \\ A_z2 (``geometry.ConvergenceRegion``)
    and, by its proof, on none inside. The region is drawn for a turning victim with its
    turning radius at full speed, r_min = ``victim.max_speed / victim.max_yaw_rate``; a
    holonomic victim turns on the spot, and the region vanishes (None).
    """
    if kinematics != "unicycle":
        return None
    v, unit = scenario.victim, scenario.length_unit
    r_min = v.max_speed / v.max_yaw_rate
    region = convergence_region(v.start, v.goal, r_min)
    if not region.contains(trap):
        return None
    p = np.asarray(trap, dtype=float)
    from_goal = float(np.hypot(*(p - region.goal)))
    if from_goal > region.length:
        why = (f"{from_goal:.4g} {unit} from victim.goal, farther than victim.start "
               f"({region.length:.4g} {unit})")
    else:
        why = "inside a circle of radius r_min tangent to T_g at victim.start"
    return (f"{field}: the attack cannot converge on {_point(trap)} (Theorem 2): it lies in "
            f"A_z1 \\ A_z2, within {np.degrees(2 * region.beta):.3g} deg of the line from "
            f"victim.goal {_point(v.goal)} back through victim.start {_point(v.start)} and {why} "
            f"(r_min = victim.max_speed / victim.max_yaw_rate = {r_min:.3g} {unit}); Theorem 2 "
            "covers a trap outside that wedge, or inside it no farther from victim.goal than "
            "victim.start and outside both r_min circles")


def parse_seeds(tokens: list[str], field: str = "--seeds") -> list[int]:
    """``["0-4", "7,9"]`` -> ``[0, 1, 2, 3, 4, 7, 9]`` (sorted, without repeats): the seeds of
    a study; ``field`` names them in errors."""
    seeds: set[int] = set()
    for token in ",".join(tokens).split(","):
        token = token.strip()
        if not token:
            continue
        m = re.fullmatch(r"(\d+)-(\d+)", token)
        try:
            if m:
                lo, hi = int(m[1]), int(m[2])
                if hi < lo:
                    raise ValueError
                seeds.update(range(lo, hi + 1))
            else:
                seeds.add(int(token))
        except ValueError:
            raise InputError(f"{field}: expected N, A-B or lists of them (got {token!r})") \
                from None
    if not seeds or min(seeds) < 0:
        raise InputError(f"{field}: need at least one seed >= 0")
    return sorted(seeds)


def parse_planner_options(pairs: list[str], field: str = "--planner-option") -> dict:
    """``["centres=30", "solver=sqp"]`` -> ``{"centres": 30, "solver": "sqp"}``: each value is
    read as JSON (numbers, true/false, null, lists) and otherwise kept as text."""
    options = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or not key:
            raise InputError(f"{field}: expected KEY=VALUE (got {pair!r})")
        try:
            options[key] = json.loads(text)
        except json.JSONDecodeError:
            options[key] = text
    return options


def run_attack(
    scenario: Scenario, victim: Victim, planner: str, knowledge: Knowledge, trap: ArrayLike,
    seed: int = 0, planner_options: dict | None = None, max_steps: int | None = None,
) -> AttackResult:
    """The closed loop of ``planner`` against ``victim``; metrics as ``attack_metrics``, with
    the planner's :class:`~mpcattack.protocols.PlannerStats`."""
    trap = np.asarray(trap, dtype=float)
    agent = make_planner(planner, trap, seed=seed, **(planner_options or {}))
    traj = Simulator(scenario, victim, agent, knowledge, seed=seed, trap=trap).run(
        max_steps, desc=f"attack ({agent.name}, control periods)")
    label = agent.name + (ORACLE_LABEL if knowledge.predictor is not None
                          else " (oracle model)" if knowledge.oracle else "")
    stats = agent.stats()
    traj.meta.update(planner=label, attack_start=stats.attack_start)
    metrics = attack_metrics(
        traj, scenario, trap, stats.attack_start, stats.plan_ms,
        stats.solver_failures, victim.kinematics,
    )
    metrics.update(
        planner=label, victim=getattr(victim, "name", type(victim).__name__),
        trap=[float(t) for t in trap], seed=seed, oracle=bool(knowledge.oracle),
        entry_rule=stats.entry_rule, start_lead=stats.start_lead, reentries=stats.reentries,
        nonfinite_evaluations=stats.nonfinite_evaluations, **stats.counters(),
        provenance=traj.meta["provenance"],
    )
    return AttackResult(traj, metrics)
