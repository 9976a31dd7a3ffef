"""Attack planners compared on one scenario and victim, beside the paper's numbers.

Runs ``mpcattack.experiment.run_attack`` for each (planner, trap, seed), keeps each run's
metrics as JSON in ``--out`` (a rerun skips what is there, so an interrupted study resumes; runs
that raised are kept with an ``error`` key and tried again on a rerun) and prints a markdown
table per (planner, trap) of medians (min-max) over the successful runs next to the paper's
number for that case (its Sections V and VI), then Theorem 5 for each (Algorithm 2,
Algorithm 3) pair of planners run on the same seeds, and paired medians of every two planners.
The runs and the report are :mod:`mpcattack.study.compare`; this is its command line.

    python studies/compare_planners.py --scenario paper-sim --victim dwa \\
        --planners sampling-shortest sampling-handsoff --seeds 0-49 --jobs 2 \\
        --model runs/paper-sim/model.npz --out runs/compare/paper-sim-dwa

Without ``--model`` the victim is learned once (Algorithm 1, seed 0; excitation checkpoint and
model in ``--out``, reused on a rerun). Planner names are those of
``mpcattack.registry.planner_names()`` at run time (the built-in ones and those other packages
register by entry point), so planners registered later work unchanged.
``--planner-option KEY=VALUE`` (repeatable; VALUE read as JSON, else as text) is passed to
every planner of the study, e.g. ``--planners mpc-p1 --planner-option compression_seed=1``;
``PLANNER:KEY=VALUE`` to that planner only, e.g. ``--planners sampling-shortest
sampling-handsoff --planner-option sampling-handsoff:idle_rule=alternate``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

from mpcattack.experiment import parse_seeds
from mpcattack.study.compare import (
    ORACLE,
    code_sha256,
    ensure_model,
    file_sha256,
    load_model,
    options_by_planner,
    report,
    run_cases,
    run_file,
    trap_key,
)
from mpcattack.study.tables import publish


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-sim")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        dest="overrides", help="change one field of the scenario (repeatable), "
                        "e.g. victim.obstacle_memory=1.0")
    parser.add_argument("--victim", default=None,
                        help="a registered victim (dwa, apf, socialforce) or module:Class "
                        "(default: the scenario's victim kind)")
    parser.add_argument("--planners", nargs="+", default=["sampling-shortest",
                                                          "sampling-handsoff"])
    parser.add_argument("--seeds", nargs="+", default=["0-4"], help="e.g. 0-49 or 0 3 7,9")
    parser.add_argument("--traps", default="all",
                        help="'all' (the scenario's traps) or X,Y [X,Y ...]")
    parser.add_argument("--model", type=Path, default=None,
                        help="learned model (.npz); default: learn once into --out")
    parser.add_argument("--jobs", type=int, default=1, help="parallel processes (joblib)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--doc", type=Path, default=None, help="also write the report here")
    parser.add_argument("--max-sector-deg", type=float, default=None,
                        help="narrow a learned sector alpha^ wider than this (deg) about its "
                        "centre before use (labelled; default: use alpha^ as learned)")
    parser.add_argument("--oracle", choices=["none", "params", "victim"], default="none",
                        help="labelled upper bounds: 'params' hands the planners the true D, "
                             "alpha and goal; 'victim' also predicts with the true victim "
                             "(the oracle reference, as mpcattack attack --predictor true)")
    parser.add_argument("--predictors", nargs="+", choices=["learned", "true"],
                        default=["learned"],
                        help="run each planner with these predictors: f^ ('learned') and/or "
                             "the true victim ('true', labelled oracle; the reference row "
                             "beside each learned one)")
    parser.add_argument("--planner-option", action="append", default=[], metavar="KEY=VALUE",
                        help="an option for every planner of the study, or PLANNER:KEY=VALUE "
                             "for one (repeatable)")
    parser.add_argument("--allow-code-change", action="store_true",
                        help="reuse results in --out made with other mpcattack code")
    from mpcattack.cli import check_output, join_coordinates

    args = parser.parse_args(join_coordinates(sys.argv[1:]))

    from mpcattack.errors import InputError
    from mpcattack.experiment import parse_traps, theorem2_warning
    from mpcattack.registry import make_planner, planner_names
    from mpcattack.scenarios import load_scenario
    from mpcattack.victims import make_victim

    try:
        scenario = load_scenario(args.scenario, args.overrides)
    except InputError as exc:
        raise SystemExit(str(exc)) from None
    args.victim = args.victim or scenario.victim.kind
    try:
        args.seeds = parse_seeds(args.seeds)
    except InputError as exc:
        raise SystemExit(str(exc)) from None
    registered = planner_names()
    unknown = [p for p in args.planners if p not in registered]
    if unknown:
        raise SystemExit(f"--planners: unknown {', '.join(unknown)} "
                         f"(registered: {', '.join(registered)})")
    try:
        args.planner_options = options_by_planner(args.planner_option, args.planners)
    except InputError as exc:
        raise SystemExit(str(exc)) from None
    for planner in args.planners:  # an option a planner does not take fails here, not per run
        try:
            make_planner(planner, (0.0, 0.0), **args.planner_options[planner])
        except InputError as exc:
            raise SystemExit(f"--planner-option {planner}: {str(exc).lstrip('-')}") from None
    try:
        traps = [trap_key(t) for t in parse_traps(args.traps, scenario)]
        check_output("--out", args.out, folder=True)
        kinematics = make_victim(args.victim).kinematics
    except InputError as exc:
        raise SystemExit(str(exc)) from None
    for trap in traps:
        warning = theorem2_warning(trap, scenario, kinematics, "--traps")
        if warning:
            print(f"warning: {warning}", file=sys.stderr)
    args.out.mkdir(parents=True, exist_ok=True)
    model = ensure_model(args)
    info = load_model(model, None).info
    learned_on = (info.get("scenario"), info.get("scenario_overrides", []), info.get("victim"))
    if learned_on != (scenario.name, args.overrides, args.victim):
        print(f"warning: {model} was learned on {learned_on[0]} {learned_on[1]} / "
              f"{learned_on[2]}, not {scenario.name} {args.overrides} / {args.victim}",
              file=sys.stderr)
    sha = file_sha256(model)
    code = code_sha256()
    args.variants = [p + (ORACLE if predictor == "true" else "")
                     for p in args.planners for predictor in args.predictors]
    tasks = list(itertools.product(args.variants, traps, args.seeds))
    for planner, trap, seed in tasks:  # results of another model or code must not be mixed in
        path = run_file(args.out, planner, trap, seed)
        if not path.is_file():
            continue
        old = json.loads(path.read_text())
        if old.get("model_sha256") != sha:
            raise SystemExit(f"{path}: made with another model than {model}; use a new --out")
        if old.get("max_sector_deg") != args.max_sector_deg:
            raise SystemExit(f"{path}: made with another --max-sector-deg; use a new --out")
        if old.get("scenario_overrides", []) != args.overrides:
            raise SystemExit(f"{path}: made with other --set values; use a new --out")
        if old.get("planner_options", {}) != args.planner_options[planner.removesuffix(ORACLE)]:
            raise SystemExit(f"{path}: made with other --planner-option values; use a new --out")
        if old.get("code_sha256") != code and not args.allow_code_change:
            raise SystemExit(f"{path}: made with other mpcattack code than now; use a new --out "
                             "(or --allow-code-change to keep it)")
    todo = sum(not run_file(args.out, p, t, s).is_file() for p, t, s in tasks)
    print(f"{len(tasks)} runs, {len(tasks) - todo} already in {args.out}", file=sys.stderr)
    results = run_cases([((args.scenario, args.victim, str(model), sha, args.max_sector_deg,
                           p, t, s, args.out, args.oracle,
                           args.planner_options[p.removesuffix(ORACLE)], tuple(args.overrides)),
                          {}) for p, t, s in tasks], jobs=args.jobs)
    text = report(results, args, model, traps)
    publish(text, args.out / "table.md", args.doc)


if __name__ == "__main__":
    main()
