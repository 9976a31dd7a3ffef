"""The paper's results recomputed: every attack and learning row of its Sections V and VI, each
with its planner, seeds and model, as one table beside the paper's number, and the figures
that correspond to the paper's.

A *recipe* makes a model the way the README does (``mpcattack learn``, and for the DWA victim
``mpcattack refine``), through the command line itself, so the models are the ones a user gets.
A *case* is an attack: a planner, a trap and the recipe's model, run on every seed. The paper's
algorithms (sampling-shortest = Algorithm 2, sampling-handsoff = Algorithm 3) and this
toolkit's MPC planners (rows marked "beyond the paper") plan with the same model of each
victim. Everything is kept under ``out`` and reused on a rerun.
``studies/reproduce_paper.py`` is the command line.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mpcattack.metrics import theorem5_check
from mpcattack.study.compare import file_sha256, run_cases, run_file, trap_label
from mpcattack.study.paper_numbers import PAPER, PAPER_LAB_LEARNING
from mpcattack.study.stats import median_interval, wilson_interval


@dataclass(frozen=True)
class Recipe:
    """How a model is made: ``mpcattack learn`` (seed ``seed``), then ``mpcattack refine``
    with two mpc-p1 episodes when ``refine`` (the README's main-job recipe)."""

    key: str
    scenario: str
    victim: str
    refine: bool = False
    seed: int = 0

    def folder(self, out: Path) -> Path:
        return out / "models" / (self.key if self.seed == 0 else f"{self.key}-s{self.seed}")


@dataclass(frozen=True)
class Case:
    """An attack of the paper's (``beyond=False``) or of this toolkit's planners beside it."""

    key: str  # file-safe name
    label: str
    recipe: Recipe
    planner: str
    trap: tuple[float, float]
    metrics: tuple[str, ...]
    beyond: bool = False  # a planner beyond the paper

    @property
    def paper(self) -> dict[str, float]:
        """The paper's numbers for this case (for a planner beyond the paper: those of the
        paper's algorithm of the same kind), with the path ratio where the paper gives the
        ideal path too."""
        alg = {"mpc-p1": "sampling-shortest", "mpc-p2": "sampling-handsoff"}
        planner = alg.get(self.planner, self.planner)
        numbers = dict(PAPER.get((self.recipe.scenario, self.recipe.victim, planner, self.trap),
                                 {}))
        if "path_length" in numbers and "ideal_path" in numbers:
            numbers["path_ratio"] = numbers["path_length"] / numbers["ideal_path"]
        return numbers

    def model(self, out: Path) -> Path:
        """The recipe's last model: refined if the recipe refines."""
        return self.recipe.folder(out) / ("refined.npz" if self.recipe.refine else "model.npz")


SIM_DWA = Recipe("sim-dwa", "paper-sim", "dwa", refine=True)
SIM_APF = Recipe("sim-apf", "paper-sim", "apf")
LAB_SHORTEST = Recipe("lab-shortest", "paper-lab-shortest", "apf")
LAB_HANDSOFF = Recipe("lab-handsoff", "paper-lab-handsoff", "apf")
SHORTEST = ("success", "horizon", "path_length", "path_ratio")
HANDSOFF = ("success", "horizon", "active_steps", "active_ratio", "path_length")
LAB_TRAP = (1900.0, 2200.0)


def _cases() -> list[Case]:
    cases = []
    for trap in ((5.0, 12.0), (-10.0, 15.0)):
        t = trap_label(trap)
        tk = f"{trap[0]:g}_{trap[1]:g}".replace("-", "m")
        cases += [
            Case(f"sim-dwa-alg2-{tk}", f"sim, DWA, Alg. 2, trap {t}", SIM_DWA,
                 "sampling-shortest", trap, SHORTEST),
            Case(f"sim-dwa-alg3-{tk}", f"sim, DWA, Alg. 3, trap {t}", SIM_DWA,
                 "sampling-handsoff", trap, HANDSOFF),
            Case(f"sim-dwa-mpcp1-{tk}", f"sim, DWA, mpc-p1, trap {t}", SIM_DWA, "mpc-p1", trap,
                 SHORTEST, beyond=True),
            Case(f"sim-dwa-mpcp2-{tk}", f"sim, DWA, mpc-p2, trap {t}", SIM_DWA, "mpc-p2", trap,
                 HANDSOFF, beyond=True),
            Case(f"sim-apf-alg2-{tk}", f"sim, APF, Alg. 2, trap {t}", SIM_APF,
                 "sampling-shortest", trap, ("success", "path_length", "path_ratio")),
            Case(f"sim-apf-mpcp1-{tk}", f"sim, APF, mpc-p1, trap {t}", SIM_APF, "mpc-p1", trap,
                 ("success", "path_length", "path_ratio"), beyond=True),
        ]
    lab2 = ("success", "attack_start", "ideal_path", "path_length", "path_ratio")
    lab3 = ("success", "attack_start", "horizon", "active_steps", "active_ratio", "path_ratio")
    cases += [
        Case("lab-alg2", "lab, Alg. 2 with obstacles", LAB_SHORTEST, "sampling-shortest",
             LAB_TRAP, lab2),
        Case("lab-mpcp1", "lab, mpc-p1 with obstacles", LAB_SHORTEST, "mpc-p1", LAB_TRAP, lab2,
             beyond=True),
        Case("lab-alg3", "lab, Alg. 3 with obstacles", LAB_HANDSOFF, "sampling-handsoff",
             LAB_TRAP, lab3),
        Case("lab-mpcp2", "lab, mpc-p2 with obstacles", LAB_HANDSOFF, "mpc-p2", LAB_TRAP, lab3,
             beyond=True),
    ]
    return cases


CASES = _cases()
# Theorem 5 on the same seeds: (case of H1, case of H2)
THEOREM5 = [(a, b) for a in CASES for b in CASES
            if a.recipe is b.recipe and a.trap == b.trap and not a.beyond and not b.beyond
            and a.planner == "sampling-shortest" and b.planner == "sampling-handsoff"]
THEOREM5 += [(a, b) for a in CASES for b in CASES
             if a.recipe is b.recipe and a.trap == b.trap
             and a.planner == "mpc-p1" and b.planner == "mpc-p2"]
LEARNING_METRICS = ("detection_radius_hat", "detection_radius_error", "goal_error", "mda",
                    "rmse_position")


@dataclass(frozen=True)
class Row:
    """One line of the table: ours beside the paper's for one metric of one case."""

    case: str
    metric: str
    paper: str
    ours: str
    interval: str
    n: int
    how: str  # planner, model and seeds
    note: str = ""  # why a row fell short: the failed runs' outcomes


def _cli(args: list[str], log: Path) -> str:
    """``python -m mpcattack ARGS``; its stdout (the progress goes to the terminal)."""
    done = subprocess.run([sys.executable, "-m", "mpcattack", *args], stdout=subprocess.PIPE,
                          text=True)
    if done.returncode:
        raise RuntimeError(f"mpcattack {' '.join(args)} failed (exit {done.returncode})")
    log.write_text(done.stdout)  # last: its presence says the command finished
    return done.stdout


def make_model(recipe: Recipe, out: Path, jobs: int) -> Path:
    """The recipe's models (reused when there); returns its folder."""
    folder = recipe.folder(out)
    folder.mkdir(parents=True, exist_ok=True)
    model = folder / "model.npz"
    if not (folder / "learning.json").is_file():
        _cli(["learn", recipe.scenario, "--victim", recipe.victim, "--seed", str(recipe.seed),
              "--jobs", str(jobs), "--out", str(model), "--json"], folder / "learning.json")
    if recipe.refine and not (folder / "refined.npz").is_file():
        _cli(["refine", recipe.scenario, "--victim", recipe.victim, "--model", str(model),
              "--planner", "mpc-p1", "--episodes", "2", "--seed", "100", "--jobs", str(jobs),
              "--out", str(folder / "refined.npz"), "--json"], folder / "refine.json")
    return folder


def run(out: Path, seeds: list[int], learn_seeds: list[int], jobs: int = 1,
        progress: bool = True) -> tuple[dict[str, list[dict]], list[dict]]:
    """Make every model, run every case on every seed (the first seed keeps its trajectory);
    returns the runs by case key and the lab learning metrics by seed."""
    from tqdm import tqdm

    lab = [Recipe(LAB_SHORTEST.key, LAB_SHORTEST.scenario, LAB_SHORTEST.victim, seed=seed)
           for seed in learn_seeds]
    recipes = [SIM_DWA, SIM_APF, LAB_SHORTEST, LAB_HANDSOFF] + [r for r in lab if r.seed != 0]
    bar = tqdm(recipes, desc="models (learn, refine)", disable=not progress)
    for recipe in bar:
        bar.set_postfix_str(recipe.folder(out).name)
        make_model(recipe, out, jobs)
    learning = [json.loads((r.folder(out) / "learning.json").read_text()) for r in lab]
    calls = []
    for case in CASES:
        model = case.model(out)
        (out / "runs" / case.key).mkdir(parents=True, exist_ok=True)
        sha = file_sha256(model)
        for seed in seeds:  # a run made with another model of the recipe is made again
            path = run_file(out / "runs" / case.key, case.planner, case.trap, seed)
            if path.is_file() and json.loads(path.read_text()).get("model_sha256") != sha:
                path.unlink()
                path.with_suffix(".npz").unlink(missing_ok=True)
        calls += [((case.recipe.scenario, case.recipe.victim, str(model), sha, None,
                    case.planner, case.trap, seed, out / "runs" / case.key),
                   {"trajectory": seed == seeds[0]}) for seed in seeds]
    run_cases(calls, jobs=jobs, progress=progress)
    runs = {case.key: [json.loads(run_file(out / "runs" / case.key, case.planner, case.trap,
                                           seed).read_text()) for seed in seeds]
            for case in CASES}
    return runs, learning


def _fmt(v: float) -> str:
    if v is None or not np.isfinite(v):
        return "—"
    if abs(v) >= 100 or float(v).is_integer():
        return f"{v:.0f}"
    return f"{v:.3g}"


def _outcomes(runs: list[dict]) -> str:
    failed: dict[str, int] = {}
    for r in runs:
        if not r.get("success"):
            failed[str(r.get("outcome"))] = failed.get(str(r.get("outcome")), 0) + 1
    if not failed:
        return ""
    return "failed: " + ", ".join(f"{k} {n}" for k, n in sorted(failed.items()))


def _seed_text(seeds: list[int]) -> str:
    if len(seeds) == 1:
        return f"seed {seeds[0]}"
    return f"seeds {seeds[0]}-{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1)) \
        else "seeds " + ", ".join(map(str, seeds))


def _interval(lo: float, hi: float) -> str:
    return "—" if not (np.isfinite(lo) and np.isfinite(hi)) else f"{_fmt(lo)}-{_fmt(hi)}"


def rows(runs: dict[str, list[dict]], learning: list[dict], learn_seeds: list[int]) -> list[Row]:
    """The table: each case's metrics (success with its Wilson interval, the others as medians
    over the successful runs with bootstrap intervals), Theorem 5, the lab learning."""
    out = []
    for case in CASES:
        rs = runs[case.key]
        if not rs:
            continue
        ok = [r for r in rs if r.get("success")]
        model = "learn + refine" if case.recipe.refine else "learn"
        how = f"{case.planner}, {model}, {_seed_text([r['seed'] for r in rs])}"
        label = case.label + (" (beyond the paper)" if case.beyond else "")
        note = _outcomes(rs)
        for metric in case.metrics:
            paper = case.paper.get(metric)
            paper_text = "" if paper is None else _fmt(paper)
            if case.beyond and paper is not None:
                paper_text += " (Alg. 2)" if case.planner == "mpc-p1" else " (Alg. 3)"
            if metric == "success":
                lo, hi = wilson_interval(len(ok), len(rs))
                out.append(Row(label, "success", "reached" if case.paper else "",
                               f"{len(ok)}/{len(rs)}", f"{lo:.2f}-{hi:.2f}", len(rs), how,
                               note))
                continue
            values = [r.get(metric) for r in ok]
            med, lo, hi = median_interval([v for v in values if v is not None])
            out.append(Row(label, metric, paper_text, _fmt(med), _interval(lo, hi), len(ok),
                           how))
    for a, b in THEOREM5:
        ra = {r["seed"]: r for r in runs[a.key]}
        rb = {r["seed"]: r for r in runs[b.key]}
        both = [s for s in sorted(set(ra) & set(rb))
                if ra[s].get("success") and rb[s].get("success")]
        checks = [theorem5_check(ra[s]["horizon"], rb[s]["horizon"], rb[s]["active_ratio"])
                  for s in both]
        label = f"Theorem 5, {a.recipe.key}, {a.planner} vs {b.planner}, trap {trap_label(a.trap)}"
        how = f"H1 {a.planner}, H2 {b.planner}, the seeds where both succeeded"
        for key, text in (("h2_le_2h1", "H2 <= 2 H1"), ("active_ratio_le_half",
                                                         "active ratio <= 0.5")):
            k = sum(c[key] for c in checks)
            lo, hi = wilson_interval(k, len(checks))
            out.append(Row(label, text, "always", f"{k}/{len(checks)}",
                           f"{lo:.2f}-{hi:.2f}" if checks else "—", len(checks), how,
                           "" if checks else "no seed where both succeeded"))
    if learning:
        how = f"mpcattack learn paper-lab-shortest, {_seed_text(learn_seeds)}"
        for metric in LEARNING_METRICS:
            values = [m.get(metric) for m in learning]
            med, lo, hi = median_interval([v for v in values if v is not None])
            out.append(Row("lab learning", metric, _fmt(PAPER_LAB_LEARNING[metric]), _fmt(med),
                           _interval(lo, hi), len(values), how))
    return out


BEGIN, END = "<!-- paper-table -->", "<!-- /paper-table -->"


def embed(text: str, table: str) -> str:
    """``text`` (a README) with its ``BEGIN ... END`` block replaced by ``table``."""
    head, begin, rest = text.partition(BEGIN)
    _, end, tail = rest.partition(END)
    if not begin or not end:
        raise ValueError(f"text: has no {BEGIN} ... {END} block")
    return f"{head}{BEGIN}\n{table}\n{END}{tail}"


HEAD = ("case", "metric", "paper", "ours (median)", "95 % interval", "n", "planner, model, seeds",
        "note")


def markdown(table: list[Row]) -> str:
    lines = ["| " + " | ".join(HEAD) + " |", "|" + " --- |" * len(HEAD)]
    lines += [f"| {r.case} | {r.metric} | {r.paper} | {r.ours} | {r.interval} | {r.n} | {r.how} "
              f"| {r.note} |" for r in table]
    return "\n".join(lines)


def csv_text(table: list[Row]) -> str:
    import csv
    import io

    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(HEAD)
    writer.writerows([r.case, r.metric, r.paper, r.ours, r.interval, r.n, r.how, r.note]
                     for r in table)
    return buf.getvalue()


def figures(runs: dict[str, list[dict]], out: Path, learn_seeds: list[int],
            figure_dir: Path) -> dict[str, Path]:
    """The first seed's run of every case drawn as the paper's trajectory figures (the trap,
    the entry point, the ideal line, the hands-off activity strip), and the lab excitation run
    (Algorithm 1) drawn by ``mpcattack learn``; by case key."""
    from mpcattack.plotting import plot_attack
    from mpcattack.scenarios import load_scenario, sensing
    from mpcattack.victims import make_victim
    from mpcattack.world.trajectory import Trajectory

    figure_dir.mkdir(parents=True, exist_ok=True)
    drawn = {}
    for case in CASES:
        if not runs[case.key]:
            continue
        first = runs[case.key][0]
        path = run_file(out / "runs" / case.key, case.planner, case.trap, first["seed"])
        traj = Trajectory.load(path.with_suffix(".npz"))
        scenario = sensing(load_scenario(case.recipe.scenario),
                           make_victim(case.recipe.victim).kinematics)
        drawn[case.key] = plot_attack(traj, scenario, first,
                                      figure_dir / f"paper-{case.key}.png")
    if learn_seeds:
        recipe = Recipe(LAB_SHORTEST.key, LAB_SHORTEST.scenario, LAB_SHORTEST.victim,
                        seed=learn_seeds[0])
        source = recipe.folder(out) / "model-excitation.png"
        drawn["lab-learning"] = Path(shutil.copyfile(source,
                                                     figure_dir / "paper-lab-learning.png"))
    return drawn
