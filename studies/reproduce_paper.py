"""The paper's results recomputed, side by side: one command from a fresh clone.

    python -m studies.reproduce_paper --jobs 2

Makes the models (``mpcattack learn``; ``mpcattack refine`` for the DWA victim, as the README's
main job), runs every attack case of :mod:`mpcattack.study.paper` on every seed, and writes
the table (case, metric, paper, ours median, 95 % interval, n) as ``--doc`` (markdown) and
the same path with ``.csv``, the figures into ``--figures``, and the table into README.md
between its ``<!-- paper-table -->`` markers. Everything computed is kept in ``--out``; a rerun
(after an interruption, or with more seeds) reuses it.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

from mpcattack.errors import InputError
from mpcattack.experiment import parse_seeds
from mpcattack.study import paper

ROOT = Path(__file__).resolve().parents[1]


def revision() -> str:
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, cwd=ROOT).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "mpcattack"],
                               capture_output=True, text=True, cwd=ROOT).stdout.strip()
    except OSError:
        return "unknown revision"
    return (head or "unknown revision") + ("+dirty" if dirty else "")


def page(table: list[paper.Row], figures: dict[str, Path], doc: Path, command: str,
         seconds: float) -> str:
    lines = [
        "# The paper's results, recomputed", "",
        f"Made by `{command}` at {revision()}; this invocation took {seconds / 60:.0f} min "
        "(models and runs already in its --out are reused). The same "
        f"table as CSV: [{doc.with_suffix('.csv').name}]({doc.with_suffix('.csv').name}). "
        "Lengths in m (paper-sim) and px (the lab presets).", "",
        "Each case runs one planner on every seed with the model of its victim, made as the "
        "README does: `mpcattack learn` (seed 0), and for the DWA victim `mpcattack refine` "
        "(two mpc-p1 episodes) after it. Alg. 2 and Alg. 3 (sampling-shortest, "
        "sampling-handsoff) are the paper's algorithms; the rows marked *beyond the paper* are "
        "this toolkit's MPC planners, beside the paper's number for its algorithm of the same "
        "kind. *success*: runs that brought the victim within the arrival tolerance of the "
        "trap, with a Wilson 95 % interval; every other metric is the median over the "
        "successful runs with a bootstrap 95 % interval (n: those runs). A row's note counts "
        "the failed runs by outcome. Theorem 5 is checked per seed where both planners of the "
        "pair succeeded. The lab learning rows are `mpcattack learn paper-lab-shortest` on "
        "several seeds (out-of-fold scores against the ground truth).", "",
        paper.markdown(table), "", "## Figures", "",
        "The first seed of each case: the victim (blue) bent by the attacker (red) into the "
        "trap (black cross), the entry point p_e and the ideal line to the trap (dashed), and "
        "the attacker's activity from the attack start (the strip below).", ""]
    for key, path in figures.items():
        lines += [f"![{key}]({Path(os.path.relpath(path, doc.parent)).as_posix()})", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", nargs="+", default=["0-9"], help="attack seeds, e.g. 0-19")
    p.add_argument("--learn-seeds", nargs="+", default=["0-4"],
                   help="seeds of the lab learning rows")
    p.add_argument("--jobs", type=int, default=2, help="processes (joblib; and each learn's "
                   "cross-validation)")
    p.add_argument("--out", type=Path, default=ROOT / "runs" / "paper",
                   help="where models and runs are kept (reused on a rerun)")
    p.add_argument("--doc", type=Path, default=ROOT / "docs" / "results" / "paper.md")
    p.add_argument("--figures", type=Path, default=ROOT / "docs" / "figures")
    p.add_argument("--readme", type=Path, default=ROOT / "README.md",
                   help="README whose paper-table block is replaced ('none': leave it)")
    args = p.parse_args(argv)
    from mpcattack.cli import check_output

    try:
        seeds = parse_seeds(args.seeds)
        learn_seeds = parse_seeds(args.learn_seeds, "--learn-seeds")
        if args.jobs < 1:
            raise InputError(f"--jobs: must be an integer >= 1 (got {args.jobs})")
        check_output("--out", args.out, folder=True)
        check_output("--doc", args.doc)
        check_output("--doc", args.doc.with_suffix(".csv"))
        check_output("--figures", args.figures, folder=True)
        readme = None if str(args.readme) == "none" else args.readme
        if readme is not None:
            text = readme.read_text() if readme.is_file() else ""
            if paper.BEGIN not in text or paper.END not in text:
                raise InputError(f"--readme: {readme} has no {paper.BEGIN} ... {paper.END} block "
                                 "(or pass --readme none)")
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    runs, learning = paper.run(args.out, seeds, learn_seeds, jobs=args.jobs)
    table = paper.rows(runs, learning, learn_seeds)
    figures = paper.figures(runs, args.out, learn_seeds, args.figures)
    command = "python -m studies.reproduce_paper " + " ".join(argv if argv is not None
                                                              else sys.argv[1:])
    args.doc.write_text(page(table, figures, args.doc.resolve(), command.strip(),
                             time.perf_counter() - start))
    args.doc.with_suffix(".csv").write_text(paper.csv_text(table))
    if readme is not None:
        readme.write_text(paper.embed(readme.read_text(), paper.markdown(table)))
    print(paper.markdown(table))
    return 0


if __name__ == "__main__":
    sys.exit(main())
