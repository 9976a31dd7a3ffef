"""Attack planners under sensor faults: success, path ratio and lost/gated samples per cell.

Each cell is a scenario override (``--set``; several comma-joined; a KEY without a dot is a
field of ``[sensor]``, see :mod:`mpcattack.world.sensor`), attacked by every planner on every
seed with one learned model and trap. Each run's metrics are kept as JSON in ``--out``/<cell>/
(``mpcattack.study.compare.run_case``): a rerun reuses them, so an interrupted study resumes;
runs that raised are kept with their error, counted as failures and tried again on a rerun.
The table (``mpcattack.study.sensor_faults``) gives per (cell, planner) the success rate with
its Wilson 95 % interval, the median path ratio over the successful runs, their median active
ratio for the hands-off planners, and the missing and rejected observations summed over the
cell's runs.

    python studies/sensor_faults.py --model runs/paper-sim/model.npz \\
        --cells dropout=0 dropout=0.1 dropout=0.3 outlier_probability=0.01 \\
        --planners mpc-p1 mpc-p2 sampling-shortest --seeds 0-49 --jobs 2 \\
        --out runs/sensor-faults --doc docs/results/sensor-faults.md
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from mpcattack.experiment import parse_seeds, parse_trap
from mpcattack.study.compare import (
    code_sha256,
    file_sha256,
    git_revision,
    run_cases,
    run_file,
    seed_text,
)
from mpcattack.study.sensor_faults import (
    cell_calls,
    cell_folder,
    cell_overrides,
    errors_text,
    summarize,
    table,
)
from mpcattack.study.tables import publish


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-sim")
    parser.add_argument("--victim", default=None,
                        help="a registered victim (dwa, apf, socialforce) or module:Class "
                        "(default: the scenario's victim kind)")
    parser.add_argument("--cells", nargs="+", default=["dropout=0"],
                        help="KEY=VALUE[,KEY=VALUE...] per cell, e.g. dropout=0.1 "
                             "outlier_probability=0.01,dropout=0.1")
    parser.add_argument("--planners", nargs="+", default=["sampling-shortest"])
    parser.add_argument("--seeds", nargs="+", default=["0-4"], help="e.g. 0-49 or 0 3 7,9")
    parser.add_argument("--trap", default=None, help="X,Y (default: the scenario's first)")
    parser.add_argument("--model", type=Path, required=True, help="learned model (.npz)")
    parser.add_argument("--jobs", type=int, default=1, help="parallel processes (joblib)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--doc", type=Path, default=None, help="also write the report here")
    parser.add_argument("--allow-code-change", action="store_true",
                        help="reuse results in --out made with other mpcattack code")
    args = parser.parse_args()

    from mpcattack.cli import check_output
    from mpcattack.errors import InputError
    from mpcattack.registry import planner_names
    from mpcattack.scenarios import load_scenario
    from mpcattack.victims import make_victim

    try:
        scenario = load_scenario(args.scenario)
        args.victim = args.victim or scenario.victim.kind
        make_victim(args.victim)
        seeds = parse_seeds(args.seeds)
        trap = parse_trap(args.trap, scenario)
        for cell in args.cells:  # every cell is checked before any run starts
            load_scenario(args.scenario, cell_overrides(cell))
        check_output("--out", args.out, folder=True)
        if args.doc is not None:
            check_output("--doc", args.doc)
    except (InputError, ValueError) as exc:
        raise SystemExit(str(exc)) from None
    unknown = [p for p in args.planners if p not in planner_names()]
    if unknown:
        raise SystemExit(f"--planners: unknown {', '.join(unknown)} "
                         f"(registered: {', '.join(planner_names())})")
    if not args.model.is_file():
        raise SystemExit(f"--model: no such file {args.model}")
    sha, code = file_sha256(args.model), code_sha256()
    for cell in args.cells:  # results of another model or code must not be mixed in
        cell_folder(args.out, cell).mkdir(parents=True, exist_ok=True)
        for planner in args.planners:
            for seed in seeds:
                path = run_file(cell_folder(args.out, cell), planner, trap, seed)
                if not path.is_file():
                    continue
                old = json.loads(path.read_text())
                if old.get("model_sha256") != sha:
                    raise SystemExit(f"{path}: made with another model than {args.model}; "
                                     "use a new --out")
                if old.get("code_sha256") != code and not args.allow_code_change:
                    raise SystemExit(f"{path}: made with other mpcattack code; use a new "
                                     "--out or --allow-code-change")

    calls = cell_calls(args.cells, args.planners, seeds, trap, args.out, args.scenario,
                       args.victim, str(args.model), sha)
    start = time.perf_counter()
    results = run_cases(calls, jobs=args.jobs, desc="sensor-fault runs")
    wall = time.perf_counter() - start
    rows = summarize(results, args.cells, args.planners)
    errors = errors_text(results)
    text = "\n".join([
        f"## {args.scenario}, {args.victim} victim, under sensor faults", "",
        f"mpcattack at {git_revision()}. Model `{args.model}` (sha256 {sha[:12]}); trap "
        f"({trap[0]:g}, {trap[1]:g}); seeds {seed_text(seeds)}; {len(results)} runs "
        f"({wall:.0f} s wall time on {args.jobs} processes). Each cell is `--set` overrides "
        "(a bare KEY is sensor.KEY). Success: runs that reached the trap / runs (runs that "
        "raised count as failures, and in 'errors'), Wilson 95 % interval. Medians over the "
        "successful runs; the active ratio only for hands-off planners. Missing: samples lost "
        "(dropout, occlusion); rejected: samples the planner's tracker gated out; both summed "
        "over the cell's runs, with their share of its sensor instants.", "",
        table(rows), "",
        *(["Runs that raised:", "", errors, ""] if errors else []),
        "Command: `python studies/sensor_faults.py " + " ".join(sys.argv[1:]) + "`", ""])
    publish(text, args.doc)


if __name__ == "__main__":
    main()
