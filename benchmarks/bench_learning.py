"""Cost of learning f^ and of its CasADi surrogate, full and compressed, one core.

1. Learning: wall time of ``learn(...)`` for one scenario and victim, split into the excitation
   simulation and the dataset J built from it, one fit of the final model (a separate
   ``AvoidanceModel.fit`` on J, cross-validated grid search included) and the total, which also
   holds the oracle fit and the out-of-fold scoring fits.
2. Surrogate: for the full model and its ``compress(k)`` copies (k centres per output), the
   number of kernel centres, the time of one CasADi ``step`` call and of one single-sample
   ``model.predict`` (reference), the difference of the compressed ``q_out`` from the full
   model's at random points inside the learned sector, and each model's RMS error against the
   ground-truth targets of J (in-sample: J is what the full model was fitted on).

Random sector points: the victim at a dataset sample's position with that sample's heading
deviation and velocity state ``[v, omega, a]`` (Q_in columns 0-3), the attacker at distance
U(0.3, 0.95) D^ and at a bearing relative to the victim's heading drawn uniformly from the
learned sector alpha^ shrunk to 0.9 of its width about its centre.

    python benchmarks/bench_learning.py [--victim dwa] [--scenario paper-sim] [--samples 200]
                                        [--seed 0]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # before numpy is imported: one core, no BLAS threads

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402

import mpcattack.learning.runner as runner  # noqa: E402
from mpcattack.model.avoidance import AvoidanceModel  # noqa: E402
from mpcattack.model.features import q_in as build_q_in  # noqa: E402
from mpcattack.model.surrogate import to_casadi  # noqa: E402
from mpcattack.scenarios import load_scenario  # noqa: E402
from mpcattack.victims import make_victim  # noqa: E402

COMPRESSED = (10, 20, 40, 80)  # centres per output
N_TIMED = 2000  # calls timed one by one; the median is reported
N_ACCURACY = 1000  # sector points for the compressed-vs-full differences


def timed_learn(scenario, victim, n_samples: int, seed: int):
    """``learn`` with ``build_dataset`` and ``_fit`` wrapped (in this process only) to time stamp
    the end of the excitation simulation, the dataset and every fit."""
    stamps: dict[str, float] = {}
    fits: list[float] = []
    build_dataset, fit = runner.build_dataset, runner._fit

    def build_dataset_timed(*args, **kwargs):
        stamps["simulated"] = time.perf_counter()
        out = build_dataset(*args, **kwargs)
        stamps["dataset"] = time.perf_counter()
        return out

    def fit_timed(*args, **kwargs):
        t0 = time.perf_counter()
        out = fit(*args, **kwargs)
        fits.append(time.perf_counter() - t0)
        return out

    runner.build_dataset, runner._fit = build_dataset_timed, fit_timed
    try:
        t0 = time.perf_counter()
        result = runner.learn(scenario, victim, n_samples=n_samples, seed=seed, progress=False)
        wall = time.perf_counter() - t0
    finally:
        runner.build_dataset, runner._fit = build_dataset, fit
    return result, {"simulation": stamps["simulated"] - t0,
                    "dataset": stamps["dataset"] - stamps["simulated"],
                    "fits": fits, "wall": wall}


def sector_points(result, n: int, rng: np.random.Generator):
    """``n`` (pose, vel, p_a) triples inside the learned sector, as described in the docstring."""
    data, model = result.dataset, result.model
    pos = result.trajectory.victim_pose[result.trajectory.observation_step[data.rows], :2]
    idx = rng.integers(0, len(data.q_in), n)
    p = pos[idx]
    to_goal = np.asarray(model.goal) - p
    heading = np.arctan2(to_goal[:, 1], to_goal[:, 0]) + data.q_in[idx, 0]
    vel = data.q_in[idx, 1:4]
    lo, hi = model.detection_angle
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    bearing = heading + rng.uniform(mid - 0.9 * half, mid + 0.9 * half, n)
    dist = rng.uniform(0.3, 0.95, n) * model.detection_radius
    p_a = p + dist[:, None] * np.column_stack([np.cos(bearing), np.sin(bearing)])
    pose = np.column_stack([p, heading])
    return pose, vel, p_a


def median_call(fn, args_list) -> float:
    """Median seconds of ``fn(*args)`` over ``args_list``, each call timed on its own."""
    for args in args_list[:50]:  # warm up
        fn(*args)
    times = []
    for args in args_list:
        t0 = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def rms(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(np.asarray(x) ** 2, axis=0))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--victim", default="dwa", help="dwa, apf or module:Class")
    ap.add_argument("--scenario", default="paper-sim", help="preset name or scenario TOML path")
    ap.add_argument("--samples", type=int, default=200, help="excitation samples k_max")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    np.random.seed(args.seed)
    rng = np.random.default_rng(args.seed)

    scenario = load_scenario(args.scenario)
    victim = make_victim(args.victim)
    unit = scenario.length_unit

    # ---- 1. learning --------------------------------------------------------------------------
    result, t = timed_learn(scenario, victim, args.samples, args.seed)
    data, model = result.dataset, result.model
    t0 = time.perf_counter()
    AvoidanceModel(
        random_state=args.seed, kinematics=victim.kinematics,
        detection_radius=data.detection_radius, detection_angle=data.detection_angle,
        goal=tuple(map(float, data.goal)), sensor_period=scenario.timing.sensor_period,
    ).fit(data.q_in, data.q_out)
    final_fit = time.perf_counter() - t0
    total = float(result.metrics["seconds"])
    n_sv = model.n_support_vectors
    grid = int(np.prod([len(v) for v in model.param_grid.values()]))

    print(f"Learning: {args.victim} on {scenario.name}, {args.samples} excitation samples, "
          f"seed {args.seed}, one core")
    print(f"  samples in J: {len(data.q_in)}   support vectors (delta_s, delta_theta): "
          f"{n_sv[0]}, {n_sv[1]}   grid {grid} points x {model.cv} folds per output")
    rows = [
        ("(a) excitation simulation", t["simulation"]),
        ("(a) dataset J (smoothing, features)", t["dataset"]),
        ("(a) simulation + dataset", t["simulation"] + t["dataset"]),
        ("(b) final model fit (separate call)", final_fit),
        (f"    all fits inside learn ({len(t['fits'])})", sum(t["fits"])),
        ('learn total (metrics["seconds"])', total),
    ]
    print(f"  {'stage':<40}{'seconds':>9}")
    for name, sec in rows:
        print(f"  {name:<40}{sec:>9.2f}")
    print(f"  (fits inside learn: final model, oracle model and 2 x {scenario.learning.score_folds}"
          f" out-of-fold scoring fits; median {statistics.median(t['fits']):.2f} s each)")
    print()

    # ---- 2. surrogate -------------------------------------------------------------------------
    models = [("full", model)]
    build = {"full": float("nan")}
    for k in COMPRESSED:
        t0 = time.perf_counter()
        models.append((f"k={k}", model.compress(k, random_state=args.seed)))
        build[f"k={k}"] = time.perf_counter() - t0

    pose, vel, p_a = sector_points(result, N_ACCURACY, rng)
    tpose, tvel, tp_a = sector_points(result, N_TIMED, rng)
    step_args = [(tpose[i], tvel[i], tp_a[i]) for i in range(N_TIMED)]
    qin_timed = build_q_in(tpose[:, :2], tpose[:, 2], tvel[:, :2], tvel[:, 2], tp_a, model.goal)
    predict_args = [(qin_timed[i : i + 1],) for i in range(N_TIMED)]
    qin_acc = build_q_in(pose[:, :2], pose[:, 2], vel[:, :2], vel[:, 2], p_a, model.goal)

    table, q_full, check = [], None, {}
    for name, m in models:
        sur = to_casadi(m)
        q = np.asarray(sur.q_out.map(N_ACCURACY)(pose.T, vel.T, p_a.T)).T  # (n, 2)
        check[name] = float(np.abs(q - m.predict(qin_acc)).max())
        if q_full is None:
            q_full = q
            gate = np.asarray(sur.gate.map(N_ACCURACY)(pose.T, p_a.T)).ravel()
        diff = q - q_full
        table.append((
            name, sur.n_centres, build[name],
            median_call(sur.step, step_args) * 1e6, median_call(m.predict, predict_args) * 1e6,
            np.abs(diff).max(axis=0), rms(diff),
            rms(m.predict(data.q_in) - data.q_out_true),
        ))

    print(f"Surrogate: median of {N_TIMED} single calls at random sector points; differences "
          f"from the full model's q_out over {N_ACCURACY} sector points")
    print(f"  {'':<8}{'':>8}{'':>9}{'casadi':>9}{'numpy':>9}"
          f"{'|dq - full| delta_s (' + unit + ')':>26}{'|dq - full| delta_theta (rad)':>30}"
          f"{'RMS vs truth on J':>22}")
    print(f"  {'model':<8}{'centres':>8}{'build s':>9}{'step us':>9}{'pred us':>9}"
          f"{'max':>13}{'rms':>13}{'max':>15}{'rms':>15}"
          f"{'d_s (' + unit + ')':>11}{'d_th (rad)':>11}")
    for name, n_c, b, step_us, pred_us, dmax, drms, true_rms in table:
        b_text = "-" if name == "full" else f"{b:.2f}"
        print(f"  {name:<8}{n_c:>8}{b_text:>9}{step_us:>9.1f}{pred_us:>9.1f}"
              f"{dmax[0]:>13.2e}{drms[0]:>13.2e}{dmax[1]:>15.2e}{drms[1]:>15.2e}"
              f"{true_rms[0]:>11.4f}{true_rms[1]:>11.4f}")
    spread = rms(q_full - q_full.mean(axis=0))
    print(f"  full-model q_out spread at these points (std): delta_s {spread[0]:.3e} {unit}, "
          f"delta_theta {spread[1]:.3e} rad")
    print(f"  sector gate of the full surrogate at these points: min {gate.min():.3f}, "
          f"median {np.median(gate):.3f}")
    print(f"  check, max |casadi q_out - model.predict| over all models: "
          f"{max(check.values()):.1e}")
    print(f"  (build s: compress(k) time; k centres per output, capped at the support vectors; "
          f"RMS vs truth is in-sample, q_in -> q_out_true of J; CasADi {ca.__version__})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
