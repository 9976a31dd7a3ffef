"""Cost and quality of a refit against its number of samples (the refinement's budget).

A refit is ``refinement.refit`` on J (the base model's data, rebuilt from its excitation record)
plus attack episodes' samples, each episode thinned to at most ``--episode-budgets`` samples by
``refinement.thin`` (as ``refine`` does). For each budget and each SVR stopping tolerance it
prints the refit's size, wall time (cross-validated grid search and final fits, ``--jobs``
processes), support vectors, the chosen hyperparameters and its one-step RMS error on held-out
samples: the episodes of another refinement (``--held-out``), which the refit never saw.

    python benchmarks/bench_refit.py --model runs/paper-sim/model.npz \\
        --episodes runs/paper-sim/refined-episodes.npz --held-out other-episodes.npz \\
        --episode-budgets 50 100 200 400 0 --tol 1e-3 --jobs 2

``0`` as a budget: every sample. Episode files are the ``*-episodes.npz`` checkpoints that
``mpcattack refine`` writes next to its output.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mpcattack.experiment import excitation_path  # noqa: E402
from mpcattack.learning.dataset import build_dataset  # noqa: E402
from mpcattack.learning.excitation import ExcitationLog  # noqa: E402
from mpcattack.model.avoidance import AvoidanceModel  # noqa: E402
from mpcattack.refinement import load_episodes, refit, thin  # noqa: E402
from mpcattack.scenarios import load_scenario  # noqa: E402
from mpcattack.world.trajectory import Trajectory  # noqa: E402


def episodes(path: Path) -> list[tuple[np.ndarray, np.ndarray, dict]]:
    """(q_in, q_out, row) of every episode in a refine checkpoint, in its order."""
    return list(load_episodes(path)[1].values())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, required=True, help="base model from mpcattack learn")
    ap.add_argument("--scenario", default="paper-sim")
    ap.add_argument("--episodes", type=Path, required=True, help="episodes to refit on")
    ap.add_argument("--held-out", type=Path, required=True, help="episodes to score on")
    ap.add_argument("--episode-budgets", type=int, nargs="+", default=[50, 100, 200, 400, 0])
    ap.add_argument("--tol", type=float, nargs="+", default=[1e-3])
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()

    base = AvoidanceModel.load(args.model)
    traj = Trajectory.load(excitation_path(args.model))
    data = build_dataset(traj, ExcitationLog.from_dict(traj.meta["excitation_log"]),
                         load_scenario(args.scenario), base.kinematics)
    train = episodes(args.episodes)
    test = episodes(args.held_out)
    test_in = np.vstack([e[0] for e in test])
    test_out = np.vstack([e[1] for e in test])
    print(f"J: {len(data.q_in)} samples; episodes: "
          f"{', '.join(str(len(e[0])) for e in train)} samples; held out: {len(test_in)} "
          f"samples in {len(test)} episodes", flush=True)
    print("| episode budget | refit samples | SVR tol | seconds | support vectors | "
          "hyperparameters (C, epsilon, gamma) | held-out RMSE ds | held-out RMSE dtheta |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |", flush=True)
    for budget in args.episode_budgets:
        parts = [(qi[k], qo[k]) for qi, qo, _ in train
                 for k in [thin(len(qi), budget if budget > 0 else len(qi))]]
        q_in = np.vstack([data.q_in] + [p[0] for p in parts])
        q_out = np.vstack([data.q_out] + [p[1] for p in parts])
        for tol in args.tol:
            base.svr_tol = tol
            start = time.perf_counter()
            model = refit(base, q_in, q_out, {}, n_jobs=args.jobs)
            seconds = time.perf_counter() - start
            err = np.sqrt(np.mean((model.predict(test_in) - test_out) ** 2, axis=0))
            hp = "; ".join(f"{h['C']:g}, {h['epsilon']:g}, {h['gamma']:g}"
                           for h in model.hyperparameters_)
            print(f"| {budget or 'all'} | {len(q_in)} | {tol:g} | {seconds:.1f} | "
                  f"{model.n_support_vectors} | {hp} | {err[0]:.5f} | {err[1]:.5f} |",
                  flush=True)


if __name__ == "__main__":
    main()
