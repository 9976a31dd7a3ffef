"""Where did an attack go? A saved run, sensor period by sensor period, in the victim's frame.

For each printed instant: the victim's position, heading (deg) and turn rate over the next
control step (rad/s), the trap's direction and the goal's direction off its heading (deg,
positive: to its left), and where the attacker stood: distance and bearing off the heading
(deg). The goal is the scenario's true goal: this reads the ground truth, after the fact.

    mpcattack attack paper-sim --planner mpc-p1 --model runs/paper-sim/model.npz --trap 5,12 \\
        --seed 0 --out runs/attack-p1-512
    python studies/attack_trace.py runs/attack-p1-512/trajectory.npz --every 4 --periods 140
"""

from __future__ import annotations

import argparse

import numpy as np

from mpcattack.errors import InputError
from mpcattack.scenarios import load_scenario
from mpcattack.study.trace import COLUMNS, trace
from mpcattack.world.trajectory import Trajectory


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("trajectory", help="trajectory.npz written by mpcattack attack --out")
    p.add_argument("--start", type=int, default=None,
                   help="first control step (default: the run's attack start)")
    p.add_argument("--every", type=int, default=1, help="print every k-th sensor period")
    p.add_argument("--periods", type=int, default=100, help="sensor periods to cover")
    p.add_argument("--scenario", default=None,
                   help="preset or TOML file of the run (default: the name the run recorded)")
    args = p.parse_args()
    try:
        traj = Trajectory.load(args.trajectory)
    except (OSError, ValueError, KeyError) as exc:
        raise SystemExit(f"trajectory: cannot read {args.trajectory} ({exc})") from None
    if args.every < 1 or args.periods < 1:
        raise SystemExit("--every, --periods: must be integers >= 1")
    meta = traj.meta
    try:
        sc = load_scenario(args.scenario or meta["scenario"])
    except InputError as exc:
        raise SystemExit(f"{exc} (a run of a scenario file: pass --scenario FILE)") from None
    per = max(1, int(round(sc.timing.sensor_period / sc.timing.control_period)))
    start = args.start if args.start is not None else meta.get("attack_start") or 0
    if not 0 <= start < traj.steps:
        raise SystemExit(f"--start: must lie in 0..{traj.steps - 1} (got {start})")
    stop = min(traj.steps, start + args.periods * per)
    rows = trace(traj, meta["trap"], sc.victim.goal, sc.timing.control_period,
                 np.arange(start, stop, per * args.every))
    print(f"{meta['scenario']}, {meta.get('planner')} vs {meta.get('victim')}, trap "
          f"{tuple(meta['trap'])}, seed {meta.get('seed')}, outcome {meta.get('outcome')}; "
          f"attack start {meta.get('attack_start')}")
    print()
    print("| " + " | ".join(COLUMNS) + " |")
    print("|" + " --- |" * len(COLUMNS))
    signed = {"turn_rate", "trap_deg", "goal_deg", "attacker_bearing_deg"}
    for r in rows.rows:
        cells = [f"{v:+.2f}" if name in signed else f"{v:.2f}"
                 for name, v in zip(COLUMNS[1:], r[1:], strict=True)]
        print(f"| {int(r[0])} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
