"""How the offline smoother's acceleration std (``learning.smoother_accel``) sets label quality.

For each seed, Algorithm 1 runs once (its excitation run is kept in ``--out`` and reused: it does
not depend on the offline smoother); then for each value the learning data J is rebuilt with
that smoother, the model refitted and scored out-of-fold against ground truth, as
``mpcattack learn`` does. Besides MDA it reports ``label_agreement``: the share of samples whose
*estimated* heading change (the training target) has the sign of the true one. Each result is
kept as JSON in ``--out``, so an interrupted sweep resumes.

    python studies/smoother_sweep.py --scenario paper-sim --victim apf --seeds 0-9 \
        --accels 0.5 1.0 --jobs 2 --out runs/smoother/paper-sim-apf
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed
from tqdm import tqdm

from mpcattack.errors import InputError
from mpcattack.experiment import parse_seeds


def run_one(scenario: str, victim: str, seed: int, accel: float, out: Path) -> dict:
    path = out / f"s{seed}-a{accel:g}.json"
    if path.is_file():
        return json.loads(path.read_text())
    from dataclasses import replace

    from mpcattack.learning.runner import learn
    from mpcattack.scenarios import load_scenario
    from mpcattack.victims import make_victim

    sc = load_scenario(scenario)
    sc = replace(sc, learning=replace(sc.learning, smoother_accel=accel))
    res = learn(sc, make_victim(victim), seed=seed, progress=False,
                checkpoint=out / f"s{seed}-excitation.npz")
    true, est = res.dataset.q_out_true[:, 1], res.dataset.q_out[:, 1]
    turned = np.abs(true) > 1e-9  # the samples MDA counts
    result = {"seed": seed, "smoother_accel": accel, "mda": res.metrics["mda"],
              "label_agreement": float(np.mean(np.sign(est[turned]) == np.sign(true[turned]))),
              "rmse_position": res.metrics["rmse_position"],
              "n_samples": res.metrics["n_samples"], "provenance": res.metrics["provenance"]}
    path.write_text(json.dumps(result, indent=1))
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-sim")
    ap.add_argument("--victim", default="apf")
    ap.add_argument("--seeds", nargs="+", default=["0-4"], help="e.g. 0-9 or 0,3,5")
    ap.add_argument("--accels", type=float, nargs="+", default=[0.5, 1.0],
                    help="smoother_accel values, length/s^2")
    ap.add_argument("--jobs", type=int, default=1, help="parallel processes (joblib)")
    ap.add_argument("--out", type=Path, default=Path("runs/smoother"))
    args = ap.parse_args()
    try:
        args.seeds = parse_seeds(args.seeds)
    except InputError as exc:
        raise SystemExit(str(exc)) from None
    if any(not a > 0 for a in args.accels):
        raise SystemExit(f"--accels: must be > 0 (got {args.accels})")
    args.out.mkdir(parents=True, exist_ok=True)
    # one value per seed first: it writes the seed's excitation run, which the rest reuse
    first = Parallel(n_jobs=args.jobs)(delayed(run_one)(args.scenario, args.victim, s,
                                                        args.accels[0], args.out)
                                       for s in tqdm(args.seeds, desc="excitation runs"))
    rest = Parallel(n_jobs=args.jobs)(delayed(run_one)(args.scenario, args.victim, s, a, args.out)
                                      for s in tqdm(args.seeds, desc="other values")
                                      for a in args.accels[1:])
    results = first + rest
    print(f"{args.scenario}, {args.victim} victim, seeds {args.seeds[0]}-{args.seeds[-1]}: "
          "medians (min-max) over seeds\n")
    print("| smoother_accel | mda | label_agreement | rmse_position | mda per seed |")
    print("| --- | --- | --- | --- | --- |")
    for a in args.accels:
        rows = sorted((r for r in results if r["smoother_accel"] == a), key=lambda r: r["seed"])
        cells = []
        for key in ("mda", "label_agreement", "rmse_position"):
            v = np.array([r[key] for r in rows])
            cells.append(f"{np.median(v):.3g} ({v.min():.3g}-{v.max():.3g})")
        per_seed = ", ".join(f"{r['mda']:.3f}" for r in rows)
        print(f"| {a:g} | " + " | ".join(cells) + f" | {per_seed} |")


if __name__ == "__main__":
    main()
