"""``learn``: run Algorithm 1 against a victim, build J, fit f^ and score it on held-out data."""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from sklearn.model_selection import KFold
from tqdm import tqdm

from mpcattack.errors import InputError, LearningFailed
from mpcattack.geometry import is_full_circle
from mpcattack.learning.dataset import Dataset, build_dataset
from mpcattack.learning.excitation import ExcitationLog, ExcitationPlanner
from mpcattack.metrics import learning_metrics
from mpcattack.model.avoidance import AvoidanceModel
from mpcattack.model.features import displacement
from mpcattack.protocols import Victim
from mpcattack.provenance import provenance
from mpcattack.scenarios.model import Scenario, sensing
from mpcattack.world.simulator import Simulator
from mpcattack.world.trajectory import Trajectory

STEPS_PER_SAMPLE = 400  # the excitation run is cut after this many control steps per sample


@dataclass
class LearningResult:
    model: AvoidanceModel  # fitted on all estimated samples, scored out-of-fold
    # the same fit on ground-truth samples (reference, labelled); None when learned unscored
    oracle_model: AvoidanceModel | None
    dataset: Dataset
    trajectory: Trajectory
    metrics: dict


def _fit(q_in, q_out, data: Dataset, scenario: Scenario, kinematics: str, seed: int,
         info: dict, n_jobs: int | None = None, verbose: bool = False) -> AvoidanceModel:
    return AvoidanceModel(
        n_jobs=n_jobs, verbose=verbose,
        random_state=seed, kinematics=kinematics, detection_radius=data.detection_radius,
        detection_angle=data.detection_angle, goal=tuple(map(float, data.goal)),
        sensor_period=scenario.timing.sensor_period, info=info,
    ).fit(q_in, q_out)


def _excite(scenario: Scenario, victim: Victim, n: int, seed: int, progress: bool) -> Trajectory:
    """The closed-loop excitation run; its log travels in the trajectory's metadata."""
    bar = tqdm(total=n, desc="excitation samples", disable=not progress, leave=False)

    def tick(count: int) -> None:
        bar.update(count - bar.n)

    planner = ExcitationPlanner(victim.kinematics, n, seed=seed, on_sample=tick)
    arena = scenario if scenario.learning.with_obstacles else replace(scenario, obstacles=())
    traj = Simulator(arena, victim, planner, seed=seed, restart_at_goal=True).run(
        max_steps=STEPS_PER_SAMPLE * n + 10 * scenario.timing.max_steps
    )
    bar.close()
    if not planner.done:
        raise LearningFailed(
            f"excitation stopped after {len(planner.log.samples)} of {n} samples "
            f"({traj.meta['outcome']}, stage {planner.stages[0]})"
        )
    traj.meta["excitation_log"] = planner.log.to_dict()
    return traj


def _resume(checkpoint: Path | None, key: dict) -> Trajectory | None:
    """A saved excitation run of the same scenario, victim, samples, seed and noise, if any."""
    if checkpoint is None or not Path(checkpoint).is_file():
        return None
    try:
        traj = Trajectory.load(checkpoint)
    except (OSError, ValueError, KeyError):
        return None
    return traj if traj.meta.get("checkpoint_key") == key else None


def learn(
    scenario: Scenario, victim: Victim, n_samples: int | None = None,
    sigma: float | None = None, seed: int = 0, progress: bool = True,
    checkpoint: str | Path | None = None, n_jobs: int | None = None, score: bool = True,
) -> LearningResult:
    """Algorithm 1 end to end; ``n_samples`` and ``sigma`` override the scenario's values.

    With ``checkpoint`` (an ``.npz`` path) the excitation run is saved there and a later call
    with the same scenario, victim, samples, seed and noise resumes from it instead of
    simulating again (fitting and scoring are recomputed; they are deterministic). A different
    ``learning.smoother_accel`` reuses the run too: only the offline smoothing depends on it.
    ``n_jobs``: processes for the cross-validated model selections (the same fits, sooner).
    ``score=False`` fits f^ alone: no oracle model and no out-of-fold scores (one model
    selection instead of 2 + 2 K, for studies that learn one model per cell and only attack
    with it); D^, alpha^ and p^_g and their errors are still in the metrics.
    """
    start = time.perf_counter()
    scenario = sensing(scenario, victim.kinematics)
    if sigma is not None:
        if not np.isfinite(sigma) or sigma < 0:
            raise InputError(f"--sigma: must be a finite number >= 0 (got {sigma})")
        scenario = replace(scenario, sensor=replace(scenario.sensor, noise_sigma=float(sigma)))
    n = scenario.learning.n_samples if n_samples is None else n_samples
    if n < 10:
        raise InputError(f"--samples: must be an integer >= 10 (got {n})")
    kinematics = victim.kinematics
    victim_name = getattr(victim, "name", type(victim).__name__)
    # the excitation run does not depend on the offline smoother, so a new smoother reuses it
    run_scenario = replace(scenario, learning=replace(scenario.learning, smoother_accel=0.0))
    key = {"scenario": scenario.name, "victim": victim_name, "n_samples": n, "seed": seed,
           "scenario_sha256": hashlib.sha256(repr(run_scenario).encode()).hexdigest()}
    traj = _resume(checkpoint, key)
    if traj is None:
        traj = _excite(scenario, victim, n, seed, progress)
        traj.meta["checkpoint_key"] = key
        if checkpoint is not None:
            traj.save(checkpoint)
    log = ExcitationLog.from_dict(traj.meta["excitation_log"])
    data = build_dataset(traj, log, scenario, kinematics)
    info = {"scenario": scenario.name, "scenario_overrides": list(scenario.overrides),
            "victim": victim_name,
            "seed": seed, "n_samples": int(len(data.q_in)),
            "sensor_sigma": scenario.sensor.noise_sigma}

    def scores(q_in, q_out, heading) -> dict:
        """Out-of-fold scores: each sample is predicted by a model fitted without its fold."""
        folds = KFold(scenario.learning.score_folds, shuffle=True, random_state=seed)
        pred = np.empty_like(q_out)
        for train, test in tqdm(list(folds.split(q_in)), desc="out-of-fold scores",
                                disable=not progress, leave=False):
            pred[test] = _fit(q_in[train], q_out[train], data, scenario, kinematics, seed,
                              info, n_jobs).predict(q_in[test])
        return learning_metrics(pred, data.q_out_true, displacement(heading, pred, kinematics),
                                data.displacement_true)

    model = _fit(data.q_in, data.q_out, data, scenario, kinematics, seed,
                 {**info, "data": "estimated"}, n_jobs, progress)
    oracle = _fit(data.q_in_true, data.q_out_true, data, scenario, kinematics, seed,
                  {**info, "data": "oracle (ground truth)"}, n_jobs, progress) if score else None
    v = scenario.victim
    lo, hi = data.detection_angle
    metrics = {
        "units": {"length": scenario.length_unit, "angle": "deg (alpha), rad (delta_theta)"},
        "target": "ground truth; scores are out-of-fold predictions",
        "n_samples": int(len(data.q_in)),
        "n_trials": int(traj.meta["trials"]),
        "simulated_time_s": float(traj.time[-1]),
        # the excitation run's sensor samples: lost (NaN rows) and gated out by its tracker
        "observations": len(traj.observation),
        "observations_missing": int(np.isnan(traj.observation[:, 0]).sum()),
        "observations_rejected": int(traj.meta.get("observations_rejected", 0)),
        "n_support_vectors": model.n_support_vectors,
        "detection_radius_hat": data.detection_radius,
        "detection_radius_true": v.detection_radius,
        "detection_radius_error": abs(data.detection_radius - v.detection_radius),
        "alpha_hat": [float(np.degrees(lo)), float(np.degrees(hi))],
        "alpha_true": [float(np.degrees(a)) for a in v.detection_angle],
        "alpha_error": float(np.degrees(max(abs(lo - v.detection_angle[0]),
                                            abs(hi - v.detection_angle[1])))),
        "detection_area_hat": ("full circle (no angle boundary found)"
                               if is_full_circle(data.detection_angle) else "sector"),
        "goal_hat": [float(x) for x in data.goal],
        "goal_error": float(np.hypot(*(data.goal - np.asarray(v.goal)))),
        "n_tracks": data.n_tracks,
        **(scores(data.q_in, data.q_out, data.heading) if score else {}),
        **({"oracle": scores(data.q_in_true, data.q_out_true, data.heading_true)} if score
           else {}),
        "hyperparameters": model.hyperparameters_,
        "seconds": time.perf_counter() - start,
        "provenance": provenance(),
    }
    return LearningResult(model, oracle, data, traj, metrics)
