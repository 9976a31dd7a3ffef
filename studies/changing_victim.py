"""The changing victim: attack success with and without the attacker's mismatch detection.

The victim changes its goal (to (14, 8)) or its top speed (to 0.4) at 8 s, or does not (the
control); every planner attacks every trap with one learned model, with
``attack.detect_mismatch`` off and on, on every seed (:mod:`mpcattack.study.changing_victim`:
the cells, why these changes, the summary). Each run is a row of ``--out/runs.csv`` as it
finishes; a rerun does only the runs not there yet.

    python studies/changing_victim.py --model runs/paper-sim/refined.npz --seeds 0-19 \\
        --jobs 1 --out runs/changing-victim --doc docs/results/changing-victim.md

The MPC planners run through CasADi's interpreter (``codegen=false``) unless a
``--planner-option PLANNER:codegen=true`` says otherwise: a re-estimate after an alarm gives
the planner a new goal or top speed, so a new surrogate, whose compiled problem would be
compiled anew in every run that adopts one. That is why studies/monte_carlo.py's runs are
given ``mpc-p1:codegen=false``, a new model per cell: one mpc-p1 run on a new model took 76 s
compiled (the compile) and 21.6 s interpreted, the same trajectory (commit abc1d42).
``--only PLANNER=CHANGE[,CHANGE]`` keeps a planner to some of the changes (an expensive one to
the changes that matter). It writes ``summary.md`` into ``--out`` and, with ``--doc``, the
page there too, headed by what the study does and the command and commit that made it.
"""

from __future__ import annotations

import argparse
import importlib.util
import shlex
import sys
from pathlib import Path

from mpcattack.cli import check_output, join_coordinates
from mpcattack.errors import InputError
from mpcattack.experiment import parse_seeds, parse_traps
from mpcattack.registry import make_planner, planner_names
from mpcattack.scenarios import load_scenario
from mpcattack.study import changing_victim as cv
from mpcattack.study.compare import file_sha256, git_revision, options_by_planner, trap_key
from mpcattack.study.execution import open_store, resume
from mpcattack.study.tables import publish
from mpcattack.victims import make_victim
from mpcattack.world.simulator import Simulator

INTERPRETED = {"codegen": False}  # the MPC planners' default here (see the docstring)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        raise InputError(message)


def parse_args(argv: list[str]) -> argparse.Namespace:
    """The checked arguments and the study; InputError on any bad one (before anything is run
    or written)."""
    p = _Parser(prog="changing_victim.py", description=__doc__.splitlines()[0])
    p.add_argument("--model", type=Path, required=True, help="the learned model (.npz)")
    p.add_argument("--scenario", default="paper-sim")
    p.add_argument("--victim", default=None, help="a registered victim or module:Class that "
                   "can change during a run (default: the scenario's victim kind)")
    p.add_argument("--planners", nargs="+", default=["sampling-shortest", "mpc-p1"])
    p.add_argument("--changes", nargs="+", choices=list(cv.CHANGES), default=list(cv.CHANGES))
    p.add_argument("--detections", nargs="+", choices=list(cv.DETECTION),
                   default=list(cv.DETECTION), help="the monitor off and/or on")
    p.add_argument("--only", action="append", default=[], metavar="PLANNER=CHANGE[,CHANGE]",
                   help="run PLANNER under these changes only (repeatable)")
    p.add_argument("--traps", default="5,12", help="'all' or X,Y [X,Y ...]")
    p.add_argument("--seeds", nargs="+", default=["0-19"], help="e.g. 0-19 or 0 3 7,9")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   dest="overrides", help="change a scenario field in every run")
    p.add_argument("--planner-option", action="append", default=[], metavar="KEY=VALUE",
                   help="an option for every planner, or PLANNER:KEY=VALUE for one "
                        "(repeatable; VALUE read as JSON); MPC planners default to "
                        "codegen=false")
    p.add_argument("--jobs", type=int, default=1, help="parallel processes")
    p.add_argument("--dask", default=None, metavar="local|ADDRESS",
                   help="run on Dask: a local cluster of --jobs workers, or the scheduler at "
                        "ADDRESS")
    p.add_argument("--out", type=Path, default=Path("runs/changing-victim"),
                   help="folder of runs.csv and summary.md")
    p.add_argument("--doc", type=Path, default=Path("docs/results/changing-victim.md"),
                   help="also write the page here")
    args = p.parse_args(join_coordinates(argv))
    if args.jobs < 1:
        raise InputError(f"--jobs: must be an integer >= 1 (got {args.jobs})")
    scenario = load_scenario(args.scenario, args.overrides)
    victim = args.victim or scenario.victim.kind
    for change in args.changes:  # a bad change, --set or victim fails here, not in a run
        changed = load_scenario(args.scenario, (*cv.CHANGES[change], *cv.DETECTION["on"],
                                                *args.overrides))
        Simulator(changed, make_victim(victim)).change_step()  # refuses one that cannot change
    known = planner_names()
    wrong = [n for n in args.planners if n not in known or args.planners.count(n) > 1]
    if wrong:
        raise InputError(f"--planners: unknown or repeated {', '.join(sorted(set(wrong)))} "
                         f"(registered: {', '.join(known)})")
    options = options_by_planner(args.planner_option, args.planners)
    for planner in args.planners:
        try:  # the MPC planners take codegen; the interpreter unless told otherwise
            make_planner(planner, (0.0, 0.0), **{**INTERPRETED, **options[planner]})
            options[planner] = {**INTERPRETED, **options[planner]}
        except InputError:
            pass
        try:  # an option a planner does not take fails here, not per run
            make_planner(planner, (0.0, 0.0), **options[planner])
        except InputError as exc:
            raise InputError(f"--planner-option {planner}: {str(exc).lstrip('-')}") from None
    only = {}
    for text in args.only:
        planner, sep, names = text.partition("=")
        kept = tuple(n.strip() for n in names.split(",") if n.strip())
        if not sep or planner not in args.planners or not kept or any(
                n not in cv.CHANGES for n in kept):
            raise InputError(f"--only: expected PLANNER=CHANGE[,CHANGE] with one of "
                             f"{', '.join(args.planners)} and changes of "
                             f"{', '.join(cv.CHANGES)} (got {text!r})")
        only[planner] = kept
    traps = tuple(trap_key(t) for t in parse_traps(args.traps, scenario))
    seeds = tuple(parse_seeds(args.seeds))
    if not args.model.is_file():
        raise InputError(f"--model: no such file {args.model}")
    check_output("--out", args.out, folder=True)
    if args.doc is not None:
        check_output("--doc", args.doc)
    if args.dask is not None and importlib.util.find_spec("distributed") is None:
        raise InputError('--dask: Dask is not installed (pip install "dask[distributed]")')
    args.study = cv.Study(str(args.model), file_sha256(args.model), tuple(args.planners), traps,
                          seeds, tuple(args.changes), tuple(args.detections), args.scenario,
                          victim, options, only, tuple(args.overrides))
    args.control_period = scenario.timing.control_period
    a = scenario.attack
    args.monitor = (f"The monitor: CUSUM tuned for a shift of {a.mismatch_shift:g} standard "
                    f"deviations, at most {a.mismatch_false_alarm:g} expected false alarms per "
                    f"tested prediction, predictions {a.mismatch_horizon} sensor periods ahead "
                    "(the scenario's settings).")
    return args


def main(argv: list[str]) -> int:
    try:
        args = parse_args(argv)
        store = open_store(args.out / "runs.csv", cv.columns())
    except InputError as exc:
        print(f"changing_victim.py: error: {exc}", file=sys.stderr)
        return 2
    rows, ran = resume(cv.run_one, args.study.tasks(), store, jobs=args.jobs, dask=args.dask,
                       desc="changing-victim runs")
    made_by = (f"Made by `python studies/changing_victim.py {shlex.join(argv)}` with mpcattack "
               f"from {git_revision()}; {ran}.")
    text = cv.report(rows, args.study, made_by, args.monitor, args.control_period)
    publish(text, args.out / "summary.md", args.doc)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
