"""Run metrics (DESIGN.md section 6): one implementation used by the CLI, tests and studies."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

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
    """Metrics of a run with no attack: arrival at the goal, steps, path length, clearance."""
    gaps = clearance(traj, scenario)
    return {
        "arrived": traj.meta.get("outcome") == "goal",
        "outcome": traj.meta.get("outcome"),
        "steps": traj.steps,
        "time_s": float(traj.time[-1]),
        "path_length": path_length(traj.victim_pose[:, :2]),
        "straight_line": float(np.hypot(*np.subtract(scenario.victim.goal, scenario.victim.start))),
        "min_clearance": float(gaps.min()),
        "collisions": victim_obstacle_collisions(traj, scenario),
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
