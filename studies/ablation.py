"""Named ablations: one setting varied over values, the planners compared at each.

    python studies/ablation.py --ablation noise --planners sampling-shortest mpc-p1 \\
        --seeds 0-9 --jobs 2 --out runs/ablation/noise --doc docs/results/ablation-noise.md

``--ablation``: ``noise`` (sensor.noise_sigma), ``samples`` (learning.n_samples, |J|),
``sensor-period`` (timing.sensor_period, T~), ``detection-radius`` (victim.detection_radius,
D) or ``horizon`` (the MPC planners' horizon option); ``--values`` replaces the default values
(each read as JSON). A scenario setting is learned anew at each value; the runs, models and
excitation records are kept in ``--out`` and reused on a rerun.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

from mpcattack.cli import check_output, join_coordinates
from mpcattack.errors import InputError
from mpcattack.experiment import parse_seeds, parse_traps
from mpcattack.registry import planner_names
from mpcattack.scenarios import load_scenario
from mpcattack.study import ablation
from mpcattack.study.compare import git_revision, options_by_planner, trap_key
from mpcattack.study.tables import publish


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ablation", required=True, choices=sorted(ablation.ABLATIONS))
    p.add_argument("--values", nargs="+", default=None, help="the values (default: the "
                   "ablation's own)")
    p.add_argument("--scenario", default="paper-sim")
    p.add_argument("--victim", default=None, help="a registered victim or module:Class")
    p.add_argument("--planners", nargs="+", default=["sampling-shortest", "mpc-p1"])
    p.add_argument("--planner-option", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--traps", default="all", help="'all' or X,Y [X,Y ...]")
    p.add_argument("--seeds", nargs="+", default=["0-9"])
    p.add_argument("--learn-seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--doc", type=Path, default=None)
    args = p.parse_args(join_coordinates(argv))
    try:
        study = ablation.ABLATIONS[args.ablation]
        if args.values is not None:
            study = replace(study, values=tuple(json.loads(v) if v[:1].isdigit() or v[:1] in
                                                "-[{" else v for v in args.values))
        scenario = load_scenario(args.scenario)
        if study.kind == "scenario":
            for value in study.values:  # a bad value fails here, not after hours
                load_scenario(args.scenario, (f"{study.key}={value}",))
        victim = args.victim or scenario.victim.kind
        unknown = [name for name in args.planners if name not in planner_names()]
        if unknown:
            raise InputError(f"--planners: unknown {', '.join(unknown)}")
        options = options_by_planner(args.planner_option, args.planners)
        traps = [trap_key(t) for t in parse_traps(args.traps, scenario)]
        seeds = parse_seeds(args.seeds)
        if args.jobs < 1:
            raise InputError(f"--jobs: must be an integer >= 1 (got {args.jobs})")
        check_output("--out", args.out, folder=True)
        if args.doc is not None:
            check_output("--doc", args.doc)
    except (InputError, json.JSONDecodeError) as exc:
        print(f"ablation.py: error: {exc}", file=sys.stderr)
        return 2
    runs = ablation.run(study, args.scenario, victim, args.planners, traps, seeds, args.out,
                        args.learn_seed, options, args.jobs)
    text = "\n".join([
        f"# Ablation: {study.key} on {args.scenario} ({victim} victim)", "",
        f"Made by `python studies/ablation.py {' '.join(argv)}` with mpcattack from "
        f"{git_revision()}. "
        + ("Each value is learned anew (Algorithm 1, seed "
           f"{args.learn_seed}) and attacked with that scenario. " if study.kind == "scenario"
           else f"One model (Algorithm 1, seed {args.learn_seed}); the value is a planner "
           "option of the planners that take it. ")
        + f"Seeds {' '.join(args.seeds)}; success with its Wilson 95 % interval, medians over the "
        "successful runs with bootstrap 95 % intervals.", "",
        ablation.summary(study, runs), ""])
    publish(text, args.out / "summary.md", args.doc)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
