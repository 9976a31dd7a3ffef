"""How well the attacker's online tracker follows the victim, for several process-noise settings.

Replays the sensor samples of a recorded run (``trajectory.npz`` from ``mpcattack attack ...
--out DIR`` or ``mpcattack simulate ... --out DIR``) through the attacker's online tracker
(:class:`mpcattack.tracking.VictimTracker`, the filter the planners decide on) with the
scenario's ``learning.tracker_yaw_accel`` and ``learning.tracker_accel`` replaced by each value
given, and prints the RMS error of its heading (rad) and turn rate (rad/s) against the true
victim, over the sensor instants after the first ``--skip`` where the victim moves faster than
half its top speed (a stopped victim has no heading to track).

    python studies/tracker_error.py DIR/trajectory.npz [--scenario FILE]
        [--yaw-accel 3 2 1 0.5] [--accel 1]

For a unicycle victim (the UKF tracker; a holonomic victim's tracker has no yaw noise).
"""

from __future__ import annotations

import argparse
import sys

from mpcattack.errors import InputError
from mpcattack.scenarios import load_scenario
from mpcattack.study.tracker_error import tracker_errors
from mpcattack.victims import make_victim
from mpcattack.world.trajectory import Trajectory


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("trajectory", help="trajectory.npz of a recorded run")
    ap.add_argument("--scenario", default=None,
                    help="preset or TOML file of the run (default: the name the run recorded)")
    ap.add_argument("--yaw-accel", type=float, nargs="+", default=[3.0, 2.0, 1.0, 0.5],
                    help="tracker yaw-acceleration stds to try (rad/s^2)")
    ap.add_argument("--accel", type=float, nargs="+", default=None,
                    help="tracker acceleration stds to try (default: the scenario's)")
    ap.add_argument("--skip", type=int, default=20, help="sensor instants left out at the start")
    args = ap.parse_args(argv)
    try:
        traj = Trajectory.load(args.trajectory)
    except (OSError, ValueError, KeyError) as exc:
        raise SystemExit(f"trajectory: cannot read {args.trajectory} ({exc})") from None
    try:
        scenario = load_scenario(args.scenario or traj.meta["scenario"])
        kinematics = make_victim(traj.meta.get("victim") or scenario.victim.kind).kinematics
    except InputError as exc:
        raise SystemExit(f"{exc} (a run of a scenario file: pass --scenario FILE)") from None
    if kinematics != "unicycle":
        raise SystemExit(f"trajectory: the run's victim is {kinematics}; this study tracks "
                         "unicycle victims (the UKF's yaw noise)")
    accels = args.accel or [scenario.learning.tracker_accel]
    if min(args.yaw_accel + accels) <= 0 or args.skip < 0:
        raise SystemExit("--yaw-accel, --accel: must be > 0; --skip: must be >= 0")
    print(f"{args.trajectory} on {scenario.name}; the scenario's tracker: yaw accel "
          f"{scenario.learning.tracker_yaw_accel:g}, accel {scenario.learning.tracker_accel:g}")
    print("| tracker_yaw_accel (rad/s^2) | tracker_accel | instants | heading RMS error (rad) "
          "| turn-rate RMS error (rad/s) |")
    print("| --- | --- | --- | --- | --- |")
    for yaw in args.yaw_accel:
        for acc in accels:
            try:
                heading, turn, n = tracker_errors(traj, scenario, yaw, acc, args.skip)
            except ValueError as exc:
                raise SystemExit(str(exc)) from None
            print(f"| {yaw:g} | {acc:g} | {n} | {heading:.4f} | {turn:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
