"""Where is f^ wrong? The learned one-period heading change beside the true victim's.

For a victim state (position, heading deviation from its goal direction, turn rate) the table
gives, for attacker positions on a grid of distances and bearings around the victim, the heading
change over one sensor period predicted by the planners' surrogate (``Predictor``: the learned
model with its sector gate; ``--centres`` compresses it as mpc-p1 does) and by the true victim
(``VictimOracle``, the simulator's victim stepped once, labelled oracle). Both start from the
same exact state, so the difference is the model's error alone, not the tracker's.

    python studies/response_map.py --model runs/paper-sim/model.npz [--centres 15]
        [--deviations 60 120 160 175] [--turn-rates 0 0.35]
"""

from __future__ import annotations

import argparse

import numpy as np

from mpcattack.model.avoidance import AvoidanceModel
from mpcattack.model.prediction import Predictor, VictimOracle
from mpcattack.scenarios import load_scenario
from mpcattack.victims import make_victim


def response_rows(predictor, oracle, position, goal, deviation: float, turn_rate: float,
                  speed: float, distances, bearings) -> list[list[tuple[float, float]]]:
    """[(learned, true) heading change (rad) per bearing] per distance, for a victim at
    ``position`` heading ``deviation`` rad off its goal direction."""
    to_goal = np.subtract(goal, position)
    heading = float(np.arctan2(to_goal[1], to_goal[0])) + deviation
    pose, vel = np.array([*position, heading]), np.array([speed, turn_rate, 0.0])
    rows = []
    for d in distances:
        angles = heading + np.asarray(bearings)
        p_a = np.asarray(position) + d * np.column_stack([np.cos(angles), np.sin(angles)])
        learned = predictor.step(pose, vel, p_a)[0][:, 2] - heading
        true = oracle.step(pose, vel, p_a)[0][:, 2] - heading
        rows.append(list(zip(learned, true, strict=True)))
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="paper-sim")
    p.add_argument("--victim", default="dwa")
    p.add_argument("--model", required=True, help="a model made by mpcattack learn")
    p.add_argument("--centres", type=int, default=None,
                   help="compress to this many kernel centres per output (mpc-p1 uses 15)")
    p.add_argument("--position", type=float, nargs=2, default=[7.0, 11.0])
    p.add_argument("--deviations", type=float, nargs="+", default=[60.0, 120.0, 160.0, 175.0],
                   help="heading off the goal direction, deg (positive: to the left)")
    p.add_argument("--turn-rates", type=float, nargs="+", default=[0.0, 0.35], help="rad/s")
    p.add_argument("--distances", type=float, nargs="+", default=[1.3, 2.0],
                   help="scenario length units")
    p.add_argument("--bearings", type=float, nargs="+", default=[-20.0, -40.0, -55.0, -70.0],
                   help="deg from the victim's heading (negative: to its right)")
    args = p.parse_args()
    sc = load_scenario(args.scenario)
    model = AvoidanceModel.load(args.model)
    predictor = Predictor.compressed(model, args.centres)
    oracle = VictimOracle(sc, make_victim(args.victim))
    bearings = np.radians(args.bearings)
    print(f"{sc.name}, {args.victim} victim at {tuple(args.position)}, speed "
          f"{sc.victim.max_speed}; model {args.model} "
          f"({predictor.surrogate.n_centres} kernel centres); heading change over one sensor "
          f"period in rad, learned / true (oracle)")
    print()
    head = " | ".join(f"{d:g} @ {b:g} deg" for d in args.distances for b in args.bearings)
    print(f"| deviation (deg) | turn rate (rad/s) | {head} |")
    print("|" + " --- |" * (2 + len(args.distances) * len(args.bearings)))
    for dev in args.deviations:
        for w in args.turn_rates:
            rows = response_rows(predictor, oracle, args.position, sc.victim.goal,
                                 np.radians(dev), w, sc.victim.max_speed, args.distances,
                                 bearings)
            cells = " | ".join(f"{lrn:+.3f} / {tru:+.3f}" for row in rows for lrn, tru in row)
            print(f"| {dev:g} | {w:g} | {cells} |")


if __name__ == "__main__":
    main()
