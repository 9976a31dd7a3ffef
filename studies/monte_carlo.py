"""Attack planners compared over random layouts: success, path ratio, active ratio, plan time.

Each cell is a random layout of ``--base`` (victim start, goal, trap, sensor noise:
``mpcattack.study.layouts``) and a learning seed: f^ is learned once in the cell, then every
planner attacks with it (and with the true victim as its predictor, ``--predictors true``) on
the cell's trap, so the planners are compared on the same cells (paired). Rows go to
``--out/runs.csv`` as each cell finishes; a rerun skips the finished cells. The cells and the
summary are :mod:`mpcattack.study.montecarlo`; this is its command line.

    python studies/monte_carlo.py --layouts 25 --seeds 0-1 --planners sampling-shortest \\
        sampling-handsoff mpc-p1 mpc-p2 --predictors learned --jobs 2 --out runs/mc/main \\
        --doc docs/results/monte-carlo.md

It writes ``summary.md`` and ``summary.csv`` (per victim, Theorem 2 region, planner and
predictor: success rate with its Wilson 95 % interval, medians with bootstrap 95 % intervals;
sign and Wilcoxon tests of every two planners on the same cells) and the figures
``ecdf-path-ratio.png`` and ``box-active-ratio.png`` into ``--out``, and with ``--doc`` the
page there too, headed by the command and the commit it ran at.
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import shlex
import sys
from pathlib import Path

from mpcattack.cli import check_output
from mpcattack.errors import InputError
from mpcattack.experiment import parse_seeds
from mpcattack.registry import make_planner, planner_names
from mpcattack.study import montecarlo
from mpcattack.study.compare import git_revision, options_by_planner
from mpcattack.study.execution import open_store, resume
from mpcattack.study.layouts import KINDS, draw_layouts
from mpcattack.study.store import ResultStore
from mpcattack.study.tables import publish

PREDICTOR = {"learned": "learned", "true": "oracle"}  # --predictors -> the rows' predictor


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        raise InputError(message)


def _number(kind: type, low: float, high: float | None = None):
    """argparse type: a ``kind`` in [low, high], with a one-line error."""
    what = ("an integer" if kind is int else "a number") + (
        f" >= {low:g}" if high is None else f" in [{low:g}, {high:g}]")

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what} (got {text!r})") from None
        if not (low <= value <= (value if high is None else high)):
            raise argparse.ArgumentTypeError(f"must be {what} (got {text})")
        return value

    return parse


def parse_args(argv: list[str]) -> argparse.Namespace:
    """The checked arguments and the study's layouts; InputError on any bad one (before
    anything is run or written)."""
    p = _Parser(prog="monte_carlo.py", description=__doc__.splitlines()[0])
    p.add_argument("--layouts", type=_number(int, 1), default=25, help="random layouts")
    p.add_argument("--layout-seed", type=_number(int, 0), default=0,
                   help="seed of the layouts")
    p.add_argument("--seeds", nargs="+", default=["0-1"], help="learning seeds, e.g. 0-1")
    p.add_argument("--planners", nargs="+", default=["sampling-shortest", "mpc-p1"])
    p.add_argument("--predictors", nargs="+", choices=list(PREDICTOR), default=["learned"],
                   help="f^ ('learned') and/or the true victim ('true', labelled oracle)")
    p.add_argument("--kinds", nargs="+", choices=KINDS, default=list(KINDS),
                   help="victims, in turn over the layouts")
    p.add_argument("--outside-share", type=_number(float, 0.0, 1.0), default=0.2,
                   help="share of the DWA layouts with the trap outside Theorem 2's region")
    p.add_argument("--base", default="paper-sim", help="the preset the layouts vary")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   dest="overrides", help="change a scenario field in every layout")
    p.add_argument("--planner-option", action="append", default=[], metavar="KEY=VALUE",
                   help="an option for every planner, or PLANNER:KEY=VALUE for one (repeatable; "
                        "VALUE read as JSON), e.g. mpc-p1:codegen=false")
    p.add_argument("--jobs", type=_number(int, 1), default=1, help="parallel processes")
    p.add_argument("--dask", default=None, metavar="local|ADDRESS",
                   help="run the cells on Dask: a local cluster of --jobs workers, or the "
                        "scheduler at ADDRESS")
    p.add_argument("--out", type=Path, required=True, help="folder of runs.csv and summary")
    p.add_argument("--doc", type=Path, default=None, help="also write summary.md here")
    p.add_argument("--same-as", type=Path, default=None, metavar="FOLDER",
                   help="then compare the rows with FOLDER/runs.csv of the same study (run "
                        "another way, e.g. on --dask): every column but the timings must "
                        "agree; exit 1 if any differs")
    args = p.parse_args(argv)
    seeds = parse_seeds(args.seeds)
    known = planner_names()
    wrong = [name for name in args.planners if name not in known or args.planners.count(name) > 1]
    if wrong:
        raise InputError(f"--planners: unknown or repeated {', '.join(sorted(set(wrong)))} "
                         f"(registered: {', '.join(known)})")
    options = options_by_planner(args.planner_option, args.planners)
    for planner in args.planners:  # an option a planner does not take fails here, not per run
        try:
            make_planner(planner, (0.0, 0.0), **options[planner])
        except InputError as exc:
            raise InputError(f"--planner-option {planner}: {str(exc).lstrip('-')}") from None
    check_output("--out", args.out, folder=True)
    if args.doc is not None:
        check_output("--doc", args.doc)
    if args.same_as is not None:
        if not (args.same_as / "runs.csv").is_file():
            raise InputError(f"--same-as: no runs.csv in {args.same_as}")
        try:
            args.reference = ResultStore(args.same_as / "runs.csv", montecarlo.columns()).rows()
        except (OSError, ValueError) as exc:
            raise InputError(f"--same-as: {exc}") from None
        if not args.reference:
            raise InputError(f"--same-as: {args.same_as / 'runs.csv'} holds no rows")
    if args.dask is not None and importlib.util.find_spec("distributed") is None:
        raise InputError('--dask: Dask is not installed (pip install "dask[distributed]")')
    layouts = draw_layouts(args.layouts, args.layout_seed, args.kinds, args.outside_share,
                           args.base)
    for layout in layouts:  # a bad --set fails here, not in a cell
        layout.scenario(args.overrides)
    args.study = montecarlo.Study(tuple(layouts), tuple(seeds), tuple(args.planners),
                                  tuple(dict.fromkeys(PREDICTOR[p] for p in args.predictors)),
                                  tuple(args.overrides), options)
    return args


def main(argv: list[str]) -> int:
    try:
        args = parse_args(argv)
        store = open_store(args.out / "runs.csv", montecarlo.columns())
    except InputError as exc:
        print(f"monte_carlo.py: error: {exc}", file=sys.stderr)
        return 2
    rows, ran = resume(montecarlo.run_cell, args.study.tasks(), store, jobs=args.jobs,
                       dask=args.dask, desc="cells")
    summary = montecarlo.summarise(rows, args.study.planners)
    with (args.out / "summary.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(summary[0]))
        writer.writeheader()
        writer.writerows(summary)
    made_by = (f"Made by `python studies/monte_carlo.py {shlex.join(argv)}` with mpcattack "
               f"from {git_revision()}; {ran}.")
    figures = montecarlo.write_figures(rows, args.out)
    text = montecarlo.report(rows, args.study, summary, made_by, figures)
    publish(text, args.out / "summary.md", args.doc)
    if args.same_as is not None:
        differences = montecarlo.same_rows(rows, args.reference)
        print(f"--same-as {args.same_as}: {len(rows)} and {len(args.reference)} rows, "
              f"{len(differences)} differences (timings not compared)")
        for line in differences:
            print(f"  {line}")
        return 1 if differences else 0
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
