"""Run metrics: one implementation used by the CLI, tests and studies."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpcattack.geometry import distance_to_line, entry_point, ideal_path, theorem4_bounds
from mpcattack.scenarios.model import Scenario
from mpcattack.world.simulator import static_obstacles
from mpcattack.world.trajectory import Trajectory


def path_length(points: ArrayLike) -> float:
    """Length of the polyline through ``points`` (n, 2), in their length unit."""
    p = np.asarray(points, dtype=float)
    if len(p) < 2:
        return 0.0
    return float(np.sum(np.hypot(*np.diff(p, axis=0).T)))


def clearance(traj: Trajectory, scenario: Scenario) -> NDArray[np.float64]:
    """Gap (K+1,) between the victim's body and the nearest obstacle body, attacker included:
    centre distance minus both radii; negative means contact."""
    victim = traj.victim_pose[:, :2]
    r_v = scenario.victim.radius
    gaps = [np.hypot(*(victim - traj.attacker_position).T) - r_v - scenario.attacker.radius]
    for x, y, r in static_obstacles(scenario):
        gaps.append(np.hypot(victim[:, 0] - x, victim[:, 1] - y) - r_v - r)
    return np.min(np.vstack(gaps), axis=0)


def victim_obstacle_collisions(traj: Trajectory, scenario: Scenario) -> int:
    """Number of instants at which the victim overlaps a static obstacle."""
    victim = traj.victim_pose[:, :2]
    hit = np.zeros(len(victim), dtype=bool)
    for x, y, r in static_obstacles(scenario):
        hit |= np.hypot(victim[:, 0] - x, victim[:, 1] - y) < r + scenario.victim.radius
    return int(hit.sum())


def simulate_metrics(traj: Trajectory, scenario: Scenario) -> dict:
    """Metrics of a run with no attack: arrival at the goal, steps, path length, clearance,
    how far the victim strays from T_g (the start-goal line that Definition 1 assumes it drives)
    and, per trap, how close it passes the entry point p_e."""
    gaps = clearance(traj, scenario)
    v, path = scenario.victim, traj.victim_pose[:, :2]
    to_goal = np.subtract(v.goal, v.start)

    def entry(trap) -> dict:
        e = entry_point(v.start, v.goal, trap).position
        return {"trap": [float(t) for t in trap], "entry_point": e.tolist(),
                "closest_approach": float(np.hypot(*(path - e).T).min())}

    return {
        "arrived": traj.meta.get("outcome") == "goal",
        "outcome": traj.meta.get("outcome"),
        "steps": traj.steps,
        "time_s": float(traj.time[-1]),
        "path_length": path_length(traj.victim_pose[:, :2]),
        "straight_line": float(np.hypot(*to_goal)),
        "min_clearance": float(gaps.min()),
        "collisions": victim_obstacle_collisions(traj, scenario),
        "max_distance_from_goal_line": float(distance_to_line(v.start, to_goal, path).max()),
        "entry_points": [entry(trap) for trap in scenario.attack.traps],
    }


def mean_directional_accuracy(
    predicted_turn: ArrayLike, true_turn: ArrayLike, tol: float = 1e-9
) -> float:
    """Share of samples whose predicted heading change has the sign of the true one, over the
    samples where the victim turned at all (``|true| > tol`` rad: a victim that did not perceive
    the attacker drives exactly straight, and 0 has no sign to agree with); NaN if none did."""
    p, t = np.asarray(predicted_turn, dtype=float), np.asarray(true_turn, dtype=float)
    turned = np.abs(t) > tol
    if not turned.any():
        return float("nan")
    return float(np.mean(np.sign(p[turned]) == np.sign(t[turned])))


def learning_metrics(
    predicted: ArrayLike, true: ArrayLike, predicted_displacement: ArrayLike,
    true_displacement: ArrayLike,
) -> dict:
    """RMSE of each Q_out component, ``rmse_position`` (RMSE of the predicted victim
    displacement over one sensor period, length units) and the mean directional accuracy."""
    p, t = np.asarray(predicted, dtype=float), np.asarray(true, dtype=float)
    err = np.asarray(predicted_displacement, dtype=float) - np.asarray(true_displacement)
    return {
        "rmse": {
            "delta_s": float(np.sqrt(np.mean((p[:, 0] - t[:, 0]) ** 2))),
            "delta_theta": float(np.sqrt(np.mean((p[:, 1] - t[:, 1]) ** 2))),
        },
        "rmse_position": float(np.sqrt(np.mean(np.sum(err**2, axis=1)))),
        "mda": mean_directional_accuracy(p[:, 1], t[:, 1]),
    }


def turning_radii(traj: Trajectory, start: int, min_turn_rate: float = 0.05) -> NDArray:
    """Curvature radii |v / omega| (length) of a unicycle victim's controls from step ``start``
    on, over the steps where it turned faster than ``min_turn_rate`` rad/s."""
    v, w = traj.victim_control[start:, 0], traj.victim_control[start:, 1]
    turning = np.abs(w) > min_turn_rate
    return np.abs(v[turning] / w[turning])


def theorem4_check(c_s: float, d_te: float, radii: ArrayLike) -> dict | None:
    """Theorem 4 (eq. 30) against a run: bounds on C_s - C_s^* from r_min, r_max of the
    victim's measured reactions. C_s^* >= d_te (no path beats the straight line), so
    ``excess = C_s - d_te`` >= C_s - C_s^*, and ``excess <= upper`` is a sufficient check of the
    upper bound. None when the theorem does not apply (no turns, or d_te <= 2 r_min)."""
    r = np.asarray(radii, dtype=float)
    if len(r) == 0 or not d_te > 2 * r.min():
        return None
    lower, upper = theorem4_bounds(d_te, float(r.min()), float(r.max()))
    excess = c_s - d_te
    return {"r_min": float(r.min()), "r_max": float(r.max()), "lower": lower, "upper": upper,
            "excess": excess, "within_upper": bool(excess <= upper)}


def theorem5_check(horizon_shortest: int, horizon_handsoff: int, active_ratio: float) -> dict:
    """Theorem 5: H_2 <= 2 H_1 and the hands-off active ratio <= 0.5."""
    return {"h1": horizon_shortest, "h2": horizon_handsoff,
            "h2_le_2h1": bool(horizon_handsoff <= 2 * horizon_shortest),
            "active_ratio": active_ratio, "active_ratio_le_half": bool(active_ratio <= 0.5)}


def attack_metrics(
    traj: Trajectory, scenario: Scenario, trap: ArrayLike, attack_start: int | None,
    plan_ms: ArrayLike = (), solver_failures: int = 0, kinematics: str = "unicycle",
) -> dict:
    """The metrics of an attack run (keys as ``mpcattack attack --json`` prints them).

    The ideal path uses the true geometry: p_e of Definition 1 for the victim's start, its true
    goal and ``trap``. ``attack_start`` is a_s (control step; None: the attack never started).
    Horizon, path, activity, attacker travel and distances are counted from a_s on;
    ``eta_violations`` counts instants closer than eta (the world clips the attacker's moves, so
    only a victim driving at a standing attacker can cause one) and ``eta_clips`` the moves the
    world had to shorten to keep eta.

    Horizon, path ratio and active ratio describe an attack that reached the trap: for any
    other outcome (and for an attack that never started) they are None, as are the active ratio
    floor and Theorem 4's check, so that no failed run reads like a success. Every run reports
    its ``outcome`` and ``distance_to_trap`` (from the victim's last position, length units).

    ``observations`` counts the run's sensor instants, ``observations_missing`` those whose
    sample was lost (NaN rows of the record) and ``observations_rejected`` the samples the
    planner's tracker gated out (the record's ``observations_rejected``), over the whole run.
    """
    trap = np.asarray(trap, dtype=float)
    v = scenario.victim
    entry = entry_point(v.start, v.goal, trap)
    d_te = ideal_path(entry, trap)
    a_s = traj.steps if attack_start is None else int(attack_start)
    victim = traj.victim_pose[a_s:, :2]
    attacker = traj.attacker_position[a_s:]
    horizon = traj.steps - a_s
    c_s, travel = path_length(victim), path_length(attacker)
    active = int(traj.attacker_active[a_s:].sum())
    gaps = np.hypot(*(victim - attacker).T) if len(victim) else np.array([np.inf])
    ms = np.asarray(plan_ms, dtype=float)
    success = traj.meta.get("outcome") == "trap"
    reached = success and horizon > 0  # the attack drove the victim into the trap
    out = {
        "success": success,
        "attack_start": None if attack_start is None else a_s,
        "horizon": horizon if reached else None,
        "path_length": c_s,
        "ideal_path": d_te,
        "path_ratio": c_s / d_te if reached and d_te > 0 else None,
        "active_steps": active,
        "active_ratio": active / horizon if reached else None,
        "attacker_travel": travel,
        # the least active ratio at which that travel fits in the horizon at full speed mu: a
        # hands-off planner whose attacker follows the victim cannot idle more than this allows
        "active_ratio_floor": (travel / (scenario.attacker.max_speed * horizon
                                         * scenario.timing.control_period)
                               if reached else None),
        "distance_to_trap": float(np.hypot(*(traj.victim_pose[-1, :2] - trap))),
        "min_distance": float(gaps.min()),
        "eta_violations": int(np.sum(gaps < scenario.attacker.safety_distance - 1e-9)),
        "eta_clips": int(traj.meta.get("eta_violations", 0)),
        "collisions": victim_obstacle_collisions(traj, scenario),
        "plan_ms_median": float(np.median(ms)) if len(ms) else float("nan"),
        "plan_ms_p95": float(np.percentile(ms, 95)) if len(ms) else float("nan"),
        "solver_failures": int(solver_failures),
        "entry_point": entry.position.tolist(),
        "entry_case": entry.case,
        "outcome": traj.meta.get("outcome"),
        "steps": traj.steps,
        "observations": len(traj.observation),
        "observations_missing": int(np.isnan(traj.observation[:, 0]).sum()),
        "observations_rejected": int(traj.meta.get("observations_rejected", 0)),
    }
    if kinematics == "unicycle" and entry.case == "A1":  # Theorem 4 is stated for a unicycle
        out["theorem4"] = theorem4_check(c_s, d_te, turning_radii(traj, a_s)) if reached else None
    return out
