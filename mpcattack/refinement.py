"""Episodic refinement of f^ (beyond the paper): attack, learn from the victim's reactions, refit.

Algorithm 1 excites a victim that is heading for its goal, so J holds few samples of a victim
held far off that heading, which is where an attack keeps it (the learned model misses the push
of an attacker ahead and to one side of a victim whose goal is behind:
docs/decisions/refinement.md).
Each round of :func:`refine` runs attack *episodes* with the current model, each a mission of
the victim from its start, watched through the same sensor and built into samples exactly as J
is (RTS-smoothed states, the attacker inside the learned sector: ``episode_samples``), and then
refits f^ on J plus every episode so far. What the attacker inferred about the victim (D^,
alpha^, p^_g) is kept. The episodes use their own seeds, so a study's evaluation seeds stay
unseen.

The refit's cost is bounded whatever an episode does: a victim that escapes and drives home
with the attacker in sight yields thousands of samples, and an SVR fit grows faster than
linearly in them. Each episode adds at most ``episode_budget`` samples and the refit set (J plus
every episode) holds at most ``sample_budget``; a longer record is thinned evenly in time
(:func:`thin`), which loses little because samples 0.1 s apart are strongly correlated
(docs/decisions/refit-budget.md).

``checkpoint`` (an ``.npz``) keeps each finished episode's samples: an interrupted refinement
resumes from it, refitting the earlier rounds' models (deterministic) instead of re-running their
episodes.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
from tqdm import tqdm

from mpcattack.errors import InputError
from mpcattack.experiment import knowledge_from, run_attack
from mpcattack.files import atomic_open
from mpcattack.learning.dataset import episode_samples
from mpcattack.model.avoidance import AvoidanceModel
from mpcattack.protocols import Victim
from mpcattack.scenarios.model import Scenario

EPISODE_BUDGET = 100  # samples one episode may add to the refit set
SAMPLE_BUDGET = 800  # samples of the whole refit set (J plus the episodes)


def thin(n: int, budget: int) -> NDArray[np.int64]:
    """Indices of at most ``budget`` of ``n`` time-ordered samples, evenly spaced, the first
    and the last kept (all of them when ``n <= budget``)."""
    if n <= budget:
        return np.arange(n, dtype=np.int64)
    return np.round(np.linspace(0, n - 1, max(budget, 0))).astype(np.int64)


@dataclass
class RefinementResult:
    model: AvoidanceModel  # fitted on J plus every episode's samples
    episodes: list[dict] = field(default_factory=list)  # one row per episode
    rounds: list[dict] = field(default_factory=list)  # one row per refit


def refit(model: AvoidanceModel, q_in: ArrayLike, q_out: ArrayLike, info: dict,
          param_grid: dict | None = None, n_jobs: int | None = None,
          verbose: bool = False) -> AvoidanceModel:
    """A new f^ on ``q_in`` (n, 6), ``q_out`` (n, 2) with ``model``'s inferred D^, alpha^, p^_g,
    sensor period, kinematics, cross-validation seed, solver tolerance and (unless given)
    hyperparameter grid; ``n_jobs`` processes for the grid search (the same fit, sooner)."""
    return AvoidanceModel(
        param_grid=dict(param_grid or model.param_grid), cv=model.cv, n_jobs=n_jobs,
        verbose=verbose, svr_tol=model.svr_tol, tie_band=model.tie_band,
        random_state=model.random_state, kinematics=model.kinematics,
        detection_radius=model.detection_radius, detection_angle=model.detection_angle,
        goal=model.goal, sensor_period=model.sensor_period, info=info,
    ).fit(q_in, q_out)


Episodes = dict[str, tuple[NDArray, NDArray, dict]]  # name -> (q_in, q_out, row)


def load_episodes(path: str | Path) -> tuple[str | None, Episodes]:
    """A checkpoint's key and its episodes, name -> (q_in, q_out, row), in their order."""
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        return meta.get("key"), {name: (data[f"{name}/q_in"], data[f"{name}/q_out"], row)
                                 for name, row in meta["episodes"].items()}


def _load_checkpoint(path: Path | None, key: str) -> Episodes:
    if path is None or not path.is_file():
        return {}
    try:
        stored, done = load_episodes(path)
    except (OSError, ValueError, KeyError):
        return {}
    return done if stored == key else {}


def _save_checkpoint(path: Path, key: str, done: dict) -> None:
    arrays = {}
    for name, (qi, qo, _) in done.items():
        arrays[f"{name}/q_in"], arrays[f"{name}/q_out"] = qi, qo
    meta = {"key": key, "episodes": {name: row for name, (_, _, row) in done.items()}}
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path) as fh:
        np.savez(fh, **arrays, meta=np.array(json.dumps(meta)))


def refine(
    model: AvoidanceModel, q_in: ArrayLike, q_out: ArrayLike, scenario: Scenario,
    victim: Victim, planner: str | Sequence[str], traps: list[tuple[float, float]],
    episodes: int = 2, rounds: int = 1, seed: int = 1000, planner_options: dict | None = None,
    progress: bool = True, checkpoint: str | Path | None = None,
    param_grid: dict | None = None, n_jobs: int | None = None,
    episode_budget: int = EPISODE_BUDGET, sample_budget: int = SAMPLE_BUDGET,
) -> RefinementResult:
    """``rounds`` rounds of ``episodes`` attack episodes per trap with ``planner`` (a name, or
    several: then ``episodes`` by each of them per trap), each round followed by a refit on J
    (``q_in``, ``q_out``: the samples ``model`` was fitted on) plus all episodes so far.
    Episode i of a round on any trap uses seed ``seed + i`` (the same seeds every round and for
    every planner: the victim's missions differ because the model and the planner do).
    ``planner_options`` go to every planner. ``param_grid``:
    the refits' hyperparameter grid (default: ``model``'s); ``n_jobs``: processes for each
    refit's grid search. ``episode_budget``, ``sample_budget``: at most this many samples from
    one episode, and in the refit set (J first; the episodes' share thinned evenly).
    """
    if episodes < 1 or rounds < 1:
        raise InputError(f"episodes, rounds: must be integers >= 1 (got {episodes}, {rounds})")
    if episode_budget < 1:
        raise InputError(f"--episode-budget: must be an integer >= 1 (got {episode_budget})")
    if sample_budget <= len(q_in):
        raise InputError(f"--sample-budget: must be an integer > {len(q_in)}, the samples of "
                         f"J (got {sample_budget})")
    if model.detection_radius is None or model.detection_angle is None or model.goal is None:
        raise InputError("model: lacks D^, alpha^ or the goal (was it made by mpcattack learn?)")
    base_in, base_out = np.asarray(q_in, dtype=float), np.asarray(q_out, dtype=float)
    planners = [planner] if isinstance(planner, str) else list(planner)
    if not planners:
        raise InputError("planner: give at least one planner for the episodes")
    options = dict(planner_options or {})
    data = hashlib.sha256(base_in.tobytes() + base_out.tobytes()).hexdigest()
    ident = {"model": model.info, "data": data, "scenario": repr(scenario),
             "victim": getattr(victim, "name", type(victim).__name__), "planner": planners,
             "traps": [list(map(float, t)) for t in traps], "seed": seed,
             "options": options, "grid": param_grid}
    # the checkpoint keeps every episode's raw samples, so the budgets are not part of its key
    key = hashlib.sha256(json.dumps(ident, sort_keys=True, default=str).encode()).hexdigest()
    path = None if checkpoint is None else Path(checkpoint)
    done = _load_checkpoint(path, key)
    result = RefinementResult(model)
    bar = tqdm(total=rounds * episodes * len(traps) * len(planners), desc="refinement episodes",
               disable=not progress, leave=False)
    gathered_in, gathered_out = [], []
    current = model
    for r in range(rounds):
        for trap, who, i in product(traps, planners, range(episodes)):
            name = f"r{r}-{who}-t{trap[0]:g}_{trap[1]:g}-e{i}"
            if name not in done:
                res = run_attack(scenario, victim, who, knowledge_from(current),
                                 trap, seed + i, options)
                qi, qo = episode_samples(res.trajectory, scenario, current.kinematics,
                                         current.detection_radius, current.detection_angle,
                                         current.goal)
                m = res.metrics
                row = {"round": r, "planner": who, "trap": [float(t) for t in trap],
                       "seed": seed + i, "success": bool(m["success"]),
                       "path_ratio": m["path_ratio"],
                       "outcome": m.get("outcome"),
                       "distance_to_trap": m.get("distance_to_trap"),
                       "samples": int(len(qi))}
                done[name] = (qi, qo, row)
                if path is not None:
                    _save_checkpoint(path, key, done)
            qi, qo, row = done[name]
            if len(qi):  # how well the model that drove the episode predicted it
                err = current.predict(qi)[:, 1] - qo[:, 1]
                row = {**row, "delta_theta_rmse": float(np.sqrt(np.mean(err**2)))}
            keep = thin(len(qi), episode_budget)
            result.episodes.append({**row, "kept": int(len(keep))})
            gathered_in.append(qi[keep])
            gathered_out.append(qo[keep])
            bar.update()
        pool_in, pool_out = np.vstack(gathered_in), np.vstack(gathered_out)
        keep = thin(len(pool_in), sample_budget - len(base_in))
        added = int(len(keep))
        all_in = np.vstack([base_in, pool_in[keep]])
        all_out = np.vstack([base_out, pool_out[keep]])
        current = refit(model, all_in, all_out,
                        {**model.info, "refined": {"planner": planners, "round": r + 1,
                                                   "episodes": len(result.episodes),
                                                   "seed": seed, "options": options,
                                                   "episode_budget": episode_budget,
                                                   "sample_budget": sample_budget}},
                        param_grid, n_jobs, verbose=progress)
        result.rounds.append({"round": r, "n_samples": int(len(all_in)),
                              "episode_samples": added,
                              "n_support_vectors": current.n_support_vectors,
                              "hyperparameters": current.hyperparameters_})
    bar.close()
    result.model = current
    return result
