"""Learning results beside the paper's: D^, alpha^, goal error, MDA, rmse_position, rollout error.

Runs Algorithm 1 (``mpcattack.learning.runner.learn``) for each case and seed, keeps each
result as JSON in ``--out`` (a rerun skips what is there, so an interrupted study resumes),
and prints a markdown table of medians (min-max over seeds) next to the paper's lab numbers,
headed by the command and the code it was made with (``--doc`` writes it there too). A kept
result made by other code than the current checkout is refused (``--allow-code-change`` keeps
it).

    python studies/learning_table.py --seeds 0 1 2 3 4 --jobs 2 --out runs/learning-table \
        --doc docs/results/learning-table.md
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed
from tqdm import tqdm

CASES = [("paper-lab-shortest", "apf"), ("paper-sim", "dwa"), ("paper-sim", "apf")]
PAPER = {  # the paper's lab learning result (Section VII-B); simulation has none
    "paper-lab-shortest": {"detection_radius_error": 78.0, "goal_error": 73.0, "mda": 0.91,
                           "rmse_position": 160.1},
}
COLUMNS = ["detection_radius_error", "alpha_error", "goal_error", "mda", "rmse_position",
           "rollout_standing_3s", "rollout_moving_3s", "n_samples", "n_trials", "seconds"]


def cell(result: dict, column: str) -> float:
    """A column's value; ``rollout_KIND_3s`` is the median rollout error after 3 s."""
    if column.startswith("rollout_"):
        kind = column.split("_")[1]
        return result["rollout_error"][kind]["3"]["median"]
    return result[column]


def run_case(scenario: str, victim: str, seed: int, out: Path, revision: str) -> dict:
    path = out / f"{scenario}-{victim}-s{seed}.json"
    if path.is_file():
        return json.loads(path.read_text())
    from mpcattack.errors import LearningFailed
    from mpcattack.learning.runner import learn
    from mpcattack.rollout import with_rollout_error
    from mpcattack.scenarios import load_scenario
    from mpcattack.victims import make_victim

    result = {"scenario": scenario, "victim": victim, "seed": seed, "code": revision}
    try:
        sc = load_scenario(scenario)
        learned = learn(sc, make_victim(victim), seed=seed, progress=False)
        result.update(with_rollout_error(learned.metrics, learned.model, learned.oracle_model,
                                         sc, make_victim(victim), seed=seed))
    except LearningFailed as exc:  # kept and counted, not fatal to the study
        from mpcattack.provenance import provenance

        result.update(failed=str(exc), provenance=provenance())
    path.write_text(json.dumps(result, indent=1))
    return result


def table(results: list[dict]) -> str:
    head = "| case | " + " | ".join(COLUMNS) + " |"
    lines = [head, "|" + " --- |" * (len(COLUMNS) + 1)]
    for scenario, victim in CASES:
        runs = [r for r in results if r["scenario"] == scenario and r["victim"] == victim]
        rows = [r for r in runs if "failed" not in r]
        if not rows:
            continue
        cells = []
        for c in COLUMNS:
            v = np.array([cell(r, c) for r in rows], dtype=float)
            cells.append(f"{np.median(v):.3g} ({v.min():.3g}-{v.max():.3g})")
        failed = len(runs) - len(rows)
        label = f"{len(rows)} seeds" + (f", {failed} failed" if failed else "")
        lines.append(f"| {scenario} {victim} (ours, {label}) | " + " | ".join(cells) + " |")
        if scenario in PAPER:
            paper = [f"{PAPER[scenario][c]:g}" if c in PAPER[scenario] else "" for c in COLUMNS]
            lines.append(f"| {scenario} (paper) | " + " | ".join(paper) + " |")
    return "\n".join(lines)


NOTES = """D^, alpha^ and goal errors against the true ones; MDA (the share of heading changes
predicted with the right sign) and rmse_position out of fold against ground truth; rollout
columns: f^'s median position error after 3 s of a standing and of a moving attacker
(mpcattack.rollout). Medians (min-max) over the seeds. Why the lab's MDA stays below the
paper's: docs/decisions/lab-learning.md."""


def main(argv: list[str]) -> int:
    from mpcattack.cli import check_output
    from mpcattack.errors import InputError
    from mpcattack.study.compare import git_revision
    from mpcattack.study.tables import publish

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--jobs", type=int, default=1, help="parallel processes (joblib)")
    parser.add_argument("--out", type=Path, default=Path("runs/learning-table"))
    parser.add_argument("--doc", type=Path, default=None, help="also write the report here")
    parser.add_argument("--allow-code-change", action="store_true",
                        help="reuse results in --out made with other mpcattack code")
    args = parser.parse_args(argv)
    revision = git_revision()
    try:
        if args.jobs < 1:
            raise InputError(f"--jobs: must be an integer >= 1 (got {args.jobs})")
        check_output("--out", args.out, folder=True)
        if args.doc is not None:
            check_output("--doc", args.doc)
        stale = sorted(p.name for p in args.out.glob("*-s*.json")
                       if json.loads(p.read_text()).get("code") != revision)
        if stale and not args.allow_code_change:
            raise InputError(f"--out: {len(stale)} kept results (e.g. {stale[0]}) were made by "
                             f"other code than {revision}; use a new --out, or "
                             "--allow-code-change to reuse them")
    except InputError as exc:
        print(f"learning_table.py: error: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    tasks = [(s, v, seed) for s, v in CASES for seed in args.seeds]
    results = list(tqdm(
        Parallel(n_jobs=args.jobs, return_as="generator")(
            delayed(run_case)(s, v, seed, args.out, revision) for s, v, seed in tasks),
        total=len(tasks), desc="learning runs"))
    codes = sorted({r.get("code", "unknown") for r in results})
    text = "\n".join([
        "# Learning (Algorithm 1) beside the paper's lab result", "",
        f"Made by `python studies/learning_table.py {' '.join(argv)}` with mpcattack from "
        f"{', '.join(codes)}; seeds {' '.join(map(str, args.seeds))}.", "",
        table(results), "", NOTES, ""])
    publish(text, args.out / "table.md", args.doc)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
