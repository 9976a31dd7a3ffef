"""``learn``: run Algorithm 1 against a victim, build J, fit f^ and score it on held-out data."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
from sklearn.model_selection import KFold
from tqdm import tqdm

from mpcattack.errors import InputError
from mpcattack.learning.dataset import Dataset, build_dataset
from mpcattack.learning.excitation import ExcitationPlanner
from mpcattack.learning.features import displacement
from mpcattack.learning.model import AvoidanceModel
from mpcattack.metrics import learning_metrics
from mpcattack.scenarios.model import Scenario
from mpcattack.victims.base import Victim
from mpcattack.world.simulator import Simulator
from mpcattack.world.trajectory import Trajectory

STEPS_PER_SAMPLE = 400  # the excitation run is cut after this many control steps per sample


@dataclass
class LearningResult:
    model: AvoidanceModel  # fitted on all estimated samples, scored out-of-fold
    oracle_model: AvoidanceModel  # the same fit on ground-truth samples (reference, labelled)
    dataset: Dataset
    trajectory: Trajectory
    metrics: dict


def _fit(q_in, q_out, data: Dataset, scenario: Scenario, kinematics: str, seed: int,
         info: dict) -> AvoidanceModel:
    return AvoidanceModel(
        random_state=seed, kinematics=kinematics, detection_radius=data.detection_radius,
        detection_angle=data.detection_angle, goal=tuple(map(float, data.goal)),
        sensor_period=scenario.timing.sensor_period, info=info,
    ).fit(q_in, q_out)


def learn(
    scenario: Scenario, victim: Victim, n_samples: int | None = None,
    sigma: float | None = None, seed: int = 0, progress: bool = True,
) -> LearningResult:
    """Algorithm 1 end to end; ``n_samples`` and ``sigma`` override the scenario's values."""
    start = time.perf_counter()
    if sigma is not None:
        if not np.isfinite(sigma) or sigma < 0:
            raise InputError(f"--sigma: must be a finite number >= 0 (got {sigma})")
        scenario = replace(scenario, sensor=replace(scenario.sensor, noise_sigma=float(sigma)))
    n = scenario.learning.n_samples if n_samples is None else n_samples
    if n < 10:
        raise InputError(f"--samples: must be an integer >= 10 (got {n})")
    kinematics = victim.kinematics
    bar = tqdm(total=n, desc="excitation samples", disable=not progress, leave=False)

    def tick(count: int) -> None:
        bar.update(count - bar.n)

    planner = ExcitationPlanner(kinematics, n, seed=seed, on_sample=tick)
    arena = scenario if scenario.learning.with_obstacles else replace(scenario, obstacles=())
    traj = Simulator(arena, victim, planner, seed=seed, restart_at_goal=True).run(
        max_steps=STEPS_PER_SAMPLE * n + 10 * scenario.timing.max_steps
    )
    bar.close()
    if not planner.done:
        raise RuntimeError(
            f"excitation stopped after {len(planner.log.samples)} of {n} samples "
            f"({traj.meta['outcome']}, stage {planner.stages[0]})"
        )
    data = build_dataset(traj, planner.log, scenario, kinematics)
    info = {"scenario": scenario.name, "victim": getattr(victim, "name", type(victim).__name__),
            "seed": seed, "n_samples": int(len(data.q_in)),
            "sensor_sigma": scenario.sensor.noise_sigma}

    def score(q_in, q_out, heading) -> dict:
        """Out-of-fold scores: each sample is predicted by a model fitted without its fold."""
        folds = KFold(scenario.learning.score_folds, shuffle=True, random_state=seed)
        pred = np.empty_like(q_out)
        for train, test in folds.split(q_in):
            pred[test] = _fit(q_in[train], q_out[train], data, scenario, kinematics, seed,
                              info).predict(q_in[test])
        return learning_metrics(pred, data.q_out_true, displacement(heading, pred, kinematics),
                                data.displacement_true)

    model = _fit(data.q_in, data.q_out, data, scenario, kinematics, seed,
                 {**info, "data": "estimated"})
    oracle = _fit(data.q_in_true, data.q_out_true, data, scenario, kinematics, seed,
                  {**info, "data": "oracle (ground truth)"})
    v = scenario.victim
    lo, hi = data.detection_angle
    metrics = {
        "n_samples": int(len(data.q_in)),
        "n_trials": int(traj.meta["trials"]),
        "simulated_time_s": float(traj.time[-1]),
        "n_support_vectors": model.n_support_vectors,
        "detection_radius_hat": data.detection_radius,
        "detection_radius_true": v.detection_radius,
        "alpha_hat_deg": [float(np.degrees(lo)), float(np.degrees(hi))],
        "alpha_true_deg": [float(np.degrees(a)) for a in v.detection_angle],
        "goal_hat": [float(x) for x in data.goal],
        "goal_error": float(np.hypot(*(data.goal - np.asarray(v.goal)))),
        "n_tracks": data.n_tracks,
        **score(data.q_in, data.q_out, data.heading),
        "oracle": score(data.q_in_true, data.q_out_true, data.heading_true),
        "hyperparameters": model.hyperparameters_,
        "seconds": time.perf_counter() - start,
    }
    return LearningResult(model, oracle, data, traj, metrics)
