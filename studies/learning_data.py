"""What does J hold? How much of the learned heading change is persistence, and where the
attacker stood when each sample was taken.

``mpcattack learn SCENARIO --out M.npz`` keeps its excitation run in ``M-excitation.npz``; this
rebuilds J from it (as ``learn`` does) and prints, for the estimated samples and for the same
samples from the true states (oracle, labelled):

* persistence: ``delta_theta`` against ``T~ v2`` (the heading change if the victim kept its turn
  rate): their correlation, and the std of ``delta_theta`` beside that of the residual
  ``delta_theta - T~ v2`` -- the part of the one-period response the attacker's position can
  explain;
* coverage: samples per band of the attacker's bearing off the victim's heading and of its
  distance, beside the learned sector half-angles alpha^;
* with ``--noise-split``: the out-of-fold MDA of f^ fitted on estimated or true inputs and
  estimated or true labels (four pairings, 4 x 5 model selections), against the true heading
  changes: where the directional accuracy is lost.

    python studies/learning_data.py runs/paper-sim/model-excitation.npz --scenario paper-sim
"""

from __future__ import annotations

import argparse

import numpy as np

from mpcattack.errors import InputError
from mpcattack.learning.dataset import build_dataset
from mpcattack.learning.excitation import ExcitationLog
from mpcattack.scenarios import load_scenario
from mpcattack.study.excitation_data import BEARING, DISTANCE, counts, noise_split, persistence
from mpcattack.victims import make_victim
from mpcattack.world.trajectory import Trajectory


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("excitation", help="the -excitation.npz file written by mpcattack learn")
    p.add_argument("--scenario", default="paper-sim")
    p.add_argument("--victim", default=None,
                   help="a registered victim or module:Class (default: the scenario's kind)")
    p.add_argument("--bearing-step", type=float, default=15.0, help="deg per bearing band")
    p.add_argument("--noise-split", action="store_true",
                   help="also fit f^ on each pairing of estimated and true inputs and labels")
    p.add_argument("--jobs", type=int, default=1, help="processes for the model selections")
    args = p.parse_args()
    try:
        sc = load_scenario(args.scenario)
        victim = make_victim(args.victim or sc.victim.kind)
    except InputError as exc:
        raise SystemExit(str(exc)) from None
    try:
        traj = Trajectory.load(args.excitation)
        log = ExcitationLog.from_dict(traj.meta["excitation_log"])
    except (OSError, ValueError, KeyError) as exc:
        raise SystemExit(f"excitation: cannot read {args.excitation} as an excitation run "
                         f"({exc})") from None
    if not 0 < args.bearing_step <= 90:
        raise SystemExit(f"--bearing-step: must lie in (0, 90] deg (got {args.bearing_step})")
    if args.jobs < 1:
        raise SystemExit(f"--jobs: must be an integer >= 1 (got {args.jobs})")
    data = build_dataset(traj, log, sc, victim.kinematics)
    period = sc.timing.sensor_period
    lo, hi = np.degrees(data.detection_angle)
    print(f"{sc.name}, {victim.name} victim, {len(data.q_in)} samples; learned sector "
          f"alpha^ = [{lo:.1f}, {hi:.1f}] deg, D^ = {data.detection_radius:.3g} "
          f"{sc.length_unit}")
    print()
    print("| samples | corr(delta_theta, T~ v2) | std delta_theta (rad) | std residual (rad) "
          "| max abs residual (rad) |")
    print("| --- | --- | --- | --- | --- |")
    for name, q, y in (("estimated", data.q_in, data.q_out),
                       ("true (oracle)", data.q_in_true, data.q_out_true)):
        s = persistence(q, y, period)
        print(f"| {name} | {s['correlation']:.4f} | {s['delta_theta_std']:.4f} | "
              f"{s['residual_std']:.4f} | {s['residual_max']:.4f} |")
    print()
    step = args.bearing_step
    edges = np.arange(-180.0, 180.0 + step / 2, step)
    d_edges = np.linspace(0.0, data.detection_radius, 6)
    for name, q in (("estimated", data.q_in), ("true (oracle)", data.q_in_true)):
        b = counts(np.degrees(q[:, BEARING]), edges)
        keep = np.flatnonzero(b)
        span = range(max(keep.min() - 1, 0), min(keep.max() + 2, len(b))) if len(keep) else []
        print(f"{name}: samples per attacker bearing band (deg off the heading; "
              f"negative: to its right)")
        print("| " + " | ".join(f"[{edges[i]:g}, {edges[i + 1]:g})" for i in span) + " |")
        print("|" + " --- |" * len(span))
        print("| " + " | ".join(str(b[i]) for i in span) + " |")
        dist = counts(q[:, DISTANCE], d_edges)
        print(f"{name}: samples per attacker distance band ({sc.length_unit})")
        print("| " + " | ".join(f"[{d_edges[i]:.3g}, {d_edges[i + 1]:.3g})"
                                for i in range(len(dist))) + " |")
        print("|" + " --- |" * len(dist))
        print("| " + " | ".join(str(c) for c in dist) + " |")
        print()
    if args.noise_split:
        split = noise_split(data, sc.learning.score_folds, n_jobs=args.jobs)
        print("out-of-fold MDA against the true heading changes, f^ fitted on:")
        print("| Q_in | Q_out estimated | Q_out true |")
        print("| --- | --- | --- |")
        for x in ("estimated", "true"):
            print(f"| {x} | {split[(x, 'estimated')]:.3f} | {split[(x, 'true')]:.3f} |")


if __name__ == "__main__":
    main()
