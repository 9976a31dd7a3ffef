"""Rollout accuracy: how far the learned model's prediction drifts over seconds.

A planner that plans over seconds iterates f^ in closed loop, each prediction fed back as the
next state. Its one-step RMSE does not say how fast that drifts; this does. From true victim
states (on the victim's free drive to its goal, held out from the learning data) the model and
the true victim are both stepped one sensor period at a time against the same attacker path,
and the position error is read after 1, 2, 3 and 5 s:

* ``standing``: the attacker stands still ahead of the victim, where a hands-off attacker waits:
  distance uniform in ``[0.4 D, 0.9 D]``, bearing in the middle half of the sector
  (``0.5 alpha``; the true D and alpha: the metric is a reference, not an attacker's tool); the
  reaction plays out over seconds;
* ``moving``: it starts anywhere in the sector (distance in ``[eta + r_a, 0.9 D]``, bearing in
  ``0.9 alpha``) and moves in a straight line at a constant velocity (speed uniform in [0, mu],
  direction uniform).

``rollout_error(...)[kind][horizon]`` is ``{"median", "p90"}`` of the position error (length
units); ``push`` beside them compares the sideways displacement (normal to the start heading)
after 3 s of a standing attacker: the true one and f^'s, medians of their absolute values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mpcattack.model.prediction import BatchPredictor, Predictor, VictimOracle
from mpcattack.protocols import Victim
from mpcattack.scenarios.model import Scenario, sensing
from mpcattack.world.simulator import Simulator

HORIZONS_S = (1.0, 2.0, 3.0, 5.0)
KINDS = ("standing", "moving")
PUSH_HORIZON_S = 3.0


@dataclass(frozen=True)
class Episodes:
    """Held-out rollout episodes: ``poses`` (n, 3) and ``vels`` (n, 3) true start states,
    ``attacker`` (n, m, 2) the attacker's position at each of the m sensor periods."""

    poses: NDArray[np.float64]
    vels: NDArray[np.float64]
    attacker: NDArray[np.float64]


def sample_episodes(scenario: Scenario, victim: Victim, kind: str, n: int, seed: int,
                    horizon_s: float = max(HORIZONS_S)) -> Episodes:
    """``n`` episodes of ``kind`` (``"standing"`` or ``"moving"``) on the victim's free drive,
    starting no later than ``horizon_s`` of driving before its goal."""
    if kind not in KINDS:
        raise ValueError(f"kind: must be one of {', '.join(KINDS)} (got {kind!r})")
    rng = np.random.default_rng(seed)
    sc = sensing(scenario, victim.kinematics)
    v = sc.victim
    period, every = sc.timing.sensor_period, sc.timing.sensor_every
    m = int(round(horizon_s / period))
    free = Simulator(sc, victim, seed=seed).run()
    poses = free.victim_pose[::every]
    speed = np.concatenate([[0.0], free.victim_control[every - 1::every, 0]])[: len(poses)]
    turn = np.concatenate([[0.0], free.victim_control[every - 1::every, 1]])[: len(poses)]
    accel = np.diff(speed, prepend=0.0) / period
    room = np.hypot(*(poses[:, :2] - np.asarray(v.goal)).T) - v.goal_tolerance
    usable = np.flatnonzero((room > v.max_speed * horizon_s) & (np.arange(len(poses)) > 2))
    if len(usable) == 0:
        raise ValueError("scenario: the victim's free drive is too short for rollout episodes")
    k = rng.choice(usable, size=n)
    share = 0.5 if kind == "standing" else 0.9
    lo, hi = (share * a for a in v.detection_angle)
    near = (0.4 * v.detection_radius if kind == "standing"
            else sc.attacker.safety_distance + sc.attacker.radius)
    dist = rng.uniform(near, 0.9 * v.detection_radius, n)
    phi = poses[k, 2] + rng.uniform(lo, hi, n)
    start = poses[k, :2] + dist[:, None] * np.column_stack([np.cos(phi), np.sin(phi)])
    attacker = np.repeat(start[:, None, :], m, axis=1)
    if kind == "moving":
        speed_a = rng.uniform(0.0, sc.attacker.max_speed, n)
        course = rng.uniform(-np.pi, np.pi, n)
        vel_a = speed_a[:, None] * np.column_stack([np.cos(course), np.sin(course)])
        attacker = attacker + vel_a[:, None, :] * (period * np.arange(1, m + 1))[None, :, None]
    vels = np.column_stack([speed[k], turn[k], accel[k]])
    return Episodes(poses[k].copy(), vels, attacker)


def rollouts(predictor: BatchPredictor, episodes: Episodes) -> NDArray[np.float64]:
    """Positions (n, m, 2) of the victims of ``episodes`` stepped by ``predictor`` in closed
    loop: each period's prediction is the next period's state."""
    poses, vels = episodes.poses, episodes.vels
    out = []
    for j in range(episodes.attacker.shape[1]):
        poses, vels = predictor.step_many(poses, vels, episodes.attacker[:, j])
        out.append(poses[:, :2])
    return np.stack(out, axis=1)


def position_errors(model: BatchPredictor, truth: BatchPredictor, episodes: Episodes,
                    period: float, horizons_s=HORIZONS_S) -> dict[str, dict[str, float]]:
    """``{"1": {"median", "p90"}, ...}``: the position error of ``model`` against ``truth``
    after each horizon (s), over the episodes."""
    return _errors(rollouts(model, episodes), rollouts(truth, episodes), period, horizons_s)


def _errors(paths: NDArray, true_paths: NDArray, period: float,
            horizons_s=HORIZONS_S) -> dict[str, dict[str, float]]:
    gap = np.hypot(*(paths - true_paths).transpose(2, 0, 1))
    out = {}
    for h in horizons_s:
        e = gap[:, int(round(h / period)) - 1]
        out[f"{h:g}"] = {"median": float(np.median(e)), "p90": float(np.quantile(e, 0.9))}
    return out


def sideways_push(predictor: BatchPredictor, episodes: Episodes, period: float,
                  horizon_s: float = PUSH_HORIZON_S) -> NDArray[np.float64]:
    """Signed displacement (n,) normal to each episode's start heading after ``horizon_s``."""
    return _push(rollouts(predictor, episodes), episodes, period, horizon_s)


def _push(paths: NDArray, episodes: Episodes, period: float,
          horizon_s: float = PUSH_HORIZON_S) -> NDArray[np.float64]:
    p = paths[:, int(round(horizon_s / period)) - 1]
    th = episodes.poses[:, 2]
    rel = p - episodes.poses[:, :2]
    return -np.sin(th) * rel[:, 0] + np.cos(th) * rel[:, 1]


def rollout_errors(models: list, scenario: Scenario, victim: Victim, n: int = 60,
                   seed: int = 0) -> list[dict]:
    """The rollout error of each learned model (an ``AvoidanceModel``, predicting through the
    surrogate the planners use) against ``victim``, ``n`` episodes of each kind, the same
    episodes and true rollouts for all."""
    truth = VictimOracle(scenario, victim)
    period = scenario.timing.sensor_period
    out = [{"episodes": n, "seed": seed, "unit": scenario.length_unit} for _ in models]
    learned = [Predictor(model, scenario=scenario) for model in models]
    for i, kind in enumerate(KINDS):
        episodes = sample_episodes(scenario, victim, kind, n, seed + 7919 * i)
        true_paths = rollouts(truth, episodes)
        true_push = _push(true_paths, episodes, period)
        for result, predictor in zip(out, learned, strict=True):
            paths = rollouts(predictor, episodes)
            result[kind] = _errors(paths, true_paths, period)
            if kind == "standing":
                push = _push(paths, episodes, period)
                result["push"] = {"horizon_s": PUSH_HORIZON_S,
                                  "true_median": float(np.median(np.abs(true_push))),
                                  "predicted_median": float(np.median(np.abs(push))),
                                  "same_side": float(np.mean(np.sign(true_push)
                                                             == np.sign(push)))}
    return out


def rollout_error(model, scenario: Scenario, victim: Victim, n: int = 60,
                  seed: int = 0) -> dict:
    """:func:`rollout_errors` of one model."""
    return rollout_errors([model], scenario, victim, n, seed)[0]


def with_rollout_error(metrics: dict, model, oracle_model, scenario: Scenario, victim: Victim,
                       seed: int = 0) -> dict:
    """``learn``'s metrics with the rollout error of the learned model (``rollout_error``) and
    of the model fitted on true states (``oracle.rollout_error``), on the same episodes."""
    learned, oracle = rollout_errors([model, oracle_model], scenario, victim, seed=seed)
    return {**metrics, "rollout_error": learned,
            "oracle": {**metrics.get("oracle", {}), "rollout_error": oracle}}


def error_table(names: list[str], results: list[dict]) -> str:
    """Markdown: one row per model of :func:`rollout_errors`' ``results``, named ``names``."""
    horizons = [f"{h:g}" for h in HORIZONS_S]
    unit = results[0]["unit"]
    head = (["model"] + [f"{kind} {h} s" for kind in KINDS for h in horizons]
            + [f"push after {PUSH_HORIZON_S:g} s (true)", "push on the true side"])
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for name, r in zip(names, results, strict=True):
        cells = [name]
        for kind in KINDS:
            cells += [f"{r[kind][h]['median']:.3g} ({r[kind][h]['p90']:.3g})" for h in horizons]
        push = r["push"]
        cells += [f"{push['predicted_median']:.3g} ({push['true_median']:.3g})",
                  f"{100 * push['same_side']:.0f} %"]
        lines.append("| " + " | ".join(cells) + " |")
    return (f"Position error of f^'s rollout against the true victim, median (p90), {unit}; "
            f"{results[0]['episodes']} episodes of each kind, seed {results[0]['seed']}.\n\n"
            + "\n".join(lines))
