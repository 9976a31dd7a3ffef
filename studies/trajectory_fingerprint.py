"""Fingerprints of seeded attacks: did a change leave the closed loop's behaviour as it was?

Runs ``mpcattack.experiment.run_attack`` for every planner of ``mpcattack.planners.PLANNERS``
(or ``--planners``) on each trap, with one seed, and writes per (planner, trap) the sha256 of
the trajectory's arrays (``Trajectory.sha256``: their dtype, shape and bytes, in
order), the victim's final position and the metrics that do not depend on wall time (their
own sha256 too) to a JSON. Two fingerprints of the same code and inputs are identical; a
refactoring that is meant to change nothing must leave every trajectory hash, final position
and metric that both report as it was (a metric only one of them reports is listed, not
counted as a difference):

    python studies/trajectory_fingerprint.py --model runs/paper-sim/model.npz \\
        --out /tmp/fingerprint-before.json
    ... change the code ...
    python studies/trajectory_fingerprint.py --model runs/paper-sim/model.npz \\
        --out /tmp/fingerprint-after.json --compare /tmp/fingerprint-before.json

``--compare`` prints every case that differs and exits with status 1 if any does. Runs are
sequential (one process); set ``OMP_NUM_THREADS=1`` and ``OPENBLAS_NUM_THREADS=1`` to keep
them to one core. The MPC planners compile their problems to C once (cached, ``codegen``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

# Metrics that measure wall time or the machine, not the closed loop's behaviour.
TIMING = ("plan_ms_median", "plan_ms_p95", "provenance", "seconds")



def behaviour_metrics(metrics: dict) -> dict:
    """``metrics`` without the wall-time and machine entries, JSON-normalised."""
    kept = {k: v for k, v in metrics.items() if k not in TIMING}
    return json.loads(json.dumps(kept, sort_keys=True, default=float))


def fingerprint(scenario_name: str, victim_name: str, model_path: Path, planner: str,
                trap: tuple[float, float], seed: int) -> dict:
    """One seeded attack's fingerprint (see the module docstring)."""
    from mpcattack.experiment import knowledge_from, run_attack
    from mpcattack.model.avoidance import AvoidanceModel
    from mpcattack.scenarios import load_scenario, sensing
    from mpcattack.victims import make_victim

    scenario = sensing(load_scenario(scenario_name), make_victim(victim_name).kinematics)
    knowledge = knowledge_from(AvoidanceModel.load(model_path))
    start = time.perf_counter()
    result = run_attack(scenario, make_victim(victim_name), planner, knowledge, trap, seed=seed)
    metrics = behaviour_metrics(result.metrics)
    traj = result.trajectory
    return {
        "planner": planner, "trap": list(trap), "seed": seed,
        "trajectory_sha256": traj.sha256(),
        "steps": int(traj.steps),
        "final_victim_position": [float(v) for v in traj.victim_pose[-1, :2]],
        "metrics_sha256": hashlib.sha256(json.dumps(metrics, sort_keys=True).encode())
        .hexdigest(),
        "metrics": metrics,
        "seconds": time.perf_counter() - start,
    }


def case_key(case: dict) -> str:
    return f"{case['planner']} ({case['trap'][0]:g},{case['trap'][1]:g}) seed {case['seed']}"


def compare(now: dict, before: dict) -> list[str]:
    """One line per case whose trajectory, final position or metrics differ, or that only one
    of the two fingerprints has."""
    a = {case_key(c): c for c in before["cases"]}
    b = {case_key(c): c for c in now["cases"]}
    lines = [f"{k}: only in the earlier fingerprint" for k in a if k not in b]
    lines += [f"{k}: only in this fingerprint" for k in b if k not in a]
    for k in a.keys() & b.keys():
        for field in ("trajectory_sha256", "final_victim_position"):
            if a[k][field] != b[k][field]:
                lines.append(f"{k}: {field} differs")
        ma, mb = a[k]["metrics"], b[k]["metrics"]
        diff = sorted(m for m in ma.keys() & mb.keys() if ma[m] != mb[m])
        if diff:
            lines.append(f"{k}: metrics differ ({', '.join(diff)})")
    return sorted(lines)


def added_metrics(now: dict, before: dict) -> list[str]:
    """The metrics one fingerprint reports and the other does not (a new counter is not a
    change of behaviour), as 'only now: ...' / 'only before: ...' lines."""
    a = {m for c in before["cases"] for m in c["metrics"]}
    b = {m for c in now["cases"] for m in c["metrics"]}
    return [f"only {when}: {', '.join(sorted(keys))}"
            for when, keys in (("now", b - a), ("before", a - b)) if keys]


def parse_trap(text: str) -> tuple[float, float]:
    x, y = (float(t) for t in text.split(","))
    return x, y


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-sim")
    parser.add_argument("--victim", default="dwa")
    parser.add_argument("--model", type=Path, default=Path("runs/paper-sim/model.npz"))
    parser.add_argument("--planners", nargs="+", default=None,
                        help="default: every planner of mpcattack.planners.PLANNERS")
    parser.add_argument("--traps", nargs="+", type=parse_trap, default=[(5.0, 12.0),
                                                                         (-10.0, 15.0)],
                        help="X,Y [X,Y ...] (default: 5,12 -10,15)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True, help="the fingerprint JSON")
    parser.add_argument("--compare", type=Path, default=None,
                        help="an earlier fingerprint JSON: report every case that differs")
    args = parser.parse_args()

    from mpcattack.planners import PLANNERS

    if not args.model.is_file():
        raise SystemExit(f"--model: no such file {args.model}")
    planners = args.planners or list(PLANNERS)
    cases = []
    for planner in planners:
        for trap in args.traps:
            case = fingerprint(args.scenario, args.victim, args.model, planner, trap, args.seed)
            cases.append(case)
            print(f"{case_key(case)}: {case['trajectory_sha256'][:16]} "
                  f"final {case['final_victim_position']} ({case['seconds']:.0f} s)",
                  file=sys.stderr, flush=True)
    result = {"scenario": args.scenario, "victim": args.victim, "model": str(args.model),
              "model_sha256": hashlib.sha256(args.model.read_bytes()).hexdigest(),
              "cases": cases}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    if args.compare is not None:
        before = json.loads(args.compare.read_text())
        if before.get("model_sha256") != result["model_sha256"]:
            print("warning: the two fingerprints used different model files", file=sys.stderr)
        diffs = compare(result, before)
        for line in added_metrics(result, before):
            print(f"metrics reported {line}")
        for line in diffs:
            print(line)
        print(f"{len(cases)} cases, {len(diffs)} differences against {args.compare}")
        if diffs:
            raise SystemExit(1)


if __name__ == "__main__":
    main()
