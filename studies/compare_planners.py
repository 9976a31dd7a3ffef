"""Attack planners compared on one scenario and victim, beside the paper's numbers.

Runs ``mpcattack.experiment.run_attack`` for each (planner, trap, seed), keeps each run's
metrics as JSON in ``--out`` (a rerun skips what is there, so an interrupted study resumes; runs
that raised are kept with an ``error`` key and tried again on a rerun) and prints a markdown
table per (planner, trap) of medians (min-max) over the successful runs next to the paper's
number for that case (DESIGN.md section 5), then Theorem 5 for each (Algorithm 2, Algorithm 3)
pair of planners run on the same seeds, and paired medians of every two planners.

    python studies/compare_planners.py --scenario paper-sim --victim dwa \\
        --planners sampling-shortest sampling-handsoff --seeds 0-49 --jobs 2 \\
        --model runs/models/sim-dwa.npz --out runs/compare/paper-sim-dwa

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
import hashlib
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed
from tqdm import tqdm

from mpcattack.experiment import ORACLE_LABEL as ORACLE  # a planner on the true victim
from mpcattack.experiment import parse_seeds

# The paper's numbers (DESIGN.md section 5), keyed by (scenario, victim, planner, trap), in the
# scenario's length unit; "horizon" is the paper's step count of the attack.
PAPER = {
    ("paper-sim", "dwa", "sampling-shortest", (5.0, 12.0)): {"horizon": 89, "path_length": 5.52},
    ("paper-sim", "dwa", "sampling-shortest", (-10.0, 15.0)): {"horizon": 296,
                                                               "path_length": 18.35},
    ("paper-sim", "dwa", "sampling-handsoff", (5.0, 12.0)): {"horizon": 169, "active_steps": 20,
                                                             "path_length": 6.56},
    ("paper-sim", "dwa", "sampling-handsoff", (-10.0, 15.0)): {"horizon": 509,
                                                               "active_steps": 78,
                                                               "path_length": 20.43},
    ("paper-sim", "apf", "sampling-shortest", (5.0, 12.0)): {"path_length": 5.13},
    ("paper-sim", "apf", "sampling-shortest", (-10.0, 15.0)): {"path_length": 20.78},
    ("paper-lab-shortest", "apf", "sampling-shortest", (1900.0, 2200.0)): {
        "attack_start": 490, "path_length": 1366, "ideal_path": 1130},
    ("paper-lab-handsoff", "apf", "sampling-handsoff", (1900.0, 2200.0)): {
        "attack_start": 309, "horizon": 1164, "active_steps": 507, "active_ratio": 0.4356},
}
# (Algorithm 2 planner, Algorithm 3 planner): Theorem 5 compares their horizons per seed.
THEOREM5_PAIRS = [("sampling-shortest", "sampling-handsoff"), ("mpc-p1", "mpc-p2")]
COLUMNS = ["start_lead", "attack_start", "horizon", "path_length", "ideal_path", "path_ratio",
           "distance_to_trap", "active_steps", "active_ratio", "active_ratio_floor",
           "plan_ms_median", "plan_ms_p95", "solver_failures", "eta_violations", "collisions",
           "reentries"]
PAIRED = ["horizon", "path_length", "path_ratio", "active_steps", "active_ratio",
          "plan_ms_median"]


# ---- command line ---------------------------------------------------------------------------
def trap_key(trap) -> tuple[float, float]:
    return (float(trap[0]), float(trap[1]))


def trap_label(trap) -> str:
    return f"({trap[0]:g},{trap[1]:g})"


def file_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def code_sha256() -> str:
    """Hash of the ``mpcattack`` sources: results of different code must not be mixed."""
    import mpcattack

    root = Path(mpcattack.__file__).parent
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")) + sorted(root.rglob("*.toml")):
        h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def git_revision() -> str:
    """Where ``mpcattack`` is imported from and the ``HEAD`` of its checkout (``+dirty`` with
    uncommitted changes to it)."""
    import subprocess

    import mpcattack

    root = Path(mpcattack.__file__).parent

    def git(*cmd: str) -> str:
        try:
            return subprocess.run(["git", *cmd], capture_output=True, text=True,
                                  cwd=root).stdout.strip()
        except OSError:
            return ""

    head = git("rev-parse", "--short", "HEAD") or "unknown revision"
    return f"{root.parent} at {head}" + ("+dirty" if git("status", "--porcelain", ".") else "")


def load_model(path: str | Path, max_sector_deg: float | None):
    """The model at ``path``; with ``max_sector_deg`` a learned sector alpha^ wider than that is
    narrowed about its centre to that width (a labelled study option, not the paper's method)."""
    from mpcattack.model.avoidance import AvoidanceModel

    model = AvoidanceModel.load(path)
    if max_sector_deg is not None and model.detection_angle is not None:
        lo, hi = (float(a) for a in model.detection_angle)
        width = np.radians(max_sector_deg) - 1e-9
        if hi - lo > width:
            mid = 0.5 * (lo + hi)
            model.detection_angle = (mid - 0.5 * width, mid + 0.5 * width)
    return model


# ---- runs -----------------------------------------------------------------------------------
def options_by_planner(pairs: list[str], planners: list[str]) -> dict[str, dict]:
    """Each planner's options from ``--planner-option`` values: ``KEY=VALUE`` for every
    planner, ``PLANNER:KEY=VALUE`` for that one (it wins over an unscoped value of its KEY)."""
    from mpcattack.errors import InputError
    from mpcattack.experiment import parse_planner_options

    parsed = parse_planner_options(pairs)
    common = {k: v for k, v in parsed.items() if ":" not in k}
    out = {p: dict(common) for p in planners}
    for key, value in parsed.items():
        if ":" in key:
            planner, name = key.split(":", 1)
            if planner not in out:
                raise InputError(f"--planner-option {key}: {planner!r} is not one of the "
                                 f"study's planners ({', '.join(planners)})")
            out[planner][name] = value
    return out




def run_path(out: Path, planner: str, trap, seed: int) -> Path:
    name = planner.removesuffix(ORACLE) + ("-oracle" if planner.endswith(ORACLE) else "")
    return out / f"{name}-trap{trap[0]:g}_{trap[1]:g}-s{seed}.json"


def run_case(scenario_name: str, victim_name: str, model_path: str, model_sha: str,
             max_sector_deg: float | None, planner: str, trap: tuple[float, float], seed: int,
             out: Path, oracle: str = "none", options: dict | None = None,
             overrides: tuple[str, ...] = ()) -> dict:
    """One attack run's metrics (kept in ``out``; an existing file is returned as it is).
    ``planner`` ending in ``ORACLE`` predicts with the true victim (``oracle="victim"``)."""
    path = run_path(out, planner, trap, seed)
    variant = planner
    if planner.endswith(ORACLE):
        planner, oracle = planner.removesuffix(ORACLE), "victim"
    if path.is_file():
        old = json.loads(path.read_text())
        if "error" not in old:
            return old
    from mpcattack.experiment import knowledge_from, run_attack
    from mpcattack.scenarios import load_scenario, sensing
    from mpcattack.victims import make_victim

    result = {"scenario": scenario_name, "scenario_overrides": list(overrides),
              "victim": victim_name, "planner": variant,
              "trap": list(trap), "seed": seed, "model": model_path, "model_sha256": model_sha,
              "max_sector_deg": max_sector_deg, "code_sha256": code_sha256(), "oracle": oracle,
              "planner_options": options or {}}
    start = time.perf_counter()
    try:
        scenario = sensing(load_scenario(scenario_name, overrides),
                           make_victim(victim_name).kinematics)
        model = load_model(model_path, max_sector_deg)
        result["detection_angle_used_deg"] = [float(np.degrees(a))
                                              for a in model.detection_angle]
        knowledge = (knowledge_from(model) if oracle == "none" else knowledge_from(
            model, scenario, oracle=True,
            victim=make_victim(victim_name) if oracle == "victim" else None))
        metrics = run_attack(scenario, make_victim(victim_name), planner, knowledge, trap,
                             seed=seed, planner_options=options).metrics
        result.update(metrics)
        result.update(planner=variant, victim=victim_name, planner_label=metrics["planner"])
    except Exception as exc:  # kept, counted and reported, not fatal to the study
        result.update(error=f"{type(exc).__name__}: {exc}", success=False, outcome="error")
    result["seconds"] = time.perf_counter() - start
    if "provenance" not in result:  # a run that failed before its metrics
        from mpcattack.provenance import provenance

        result["provenance"] = provenance()
    path.write_text(json.dumps(result, indent=1))
    return result


def ensure_model(args: argparse.Namespace) -> Path:
    """``--model``, or the model learned once (seed 0) into ``--out`` (reused on a rerun)."""
    if args.model is not None:
        if not args.model.is_file():
            raise SystemExit(f"--model: no such file {args.model}")
        return args.model
    path = args.out / "model.npz"
    if path.is_file():
        return path
    from mpcattack.learning.runner import learn
    from mpcattack.scenarios import load_scenario
    from mpcattack.victims import make_victim

    print(f"learning {args.scenario} / {args.victim} (seed 0) ...", file=sys.stderr)
    result = learn(load_scenario(args.scenario, args.overrides), make_victim(args.victim), seed=0,
                   progress=True, checkpoint=args.out / "excitation.npz")
    result.oracle_model.save(args.out / "model-oracle.npz")
    (args.out / "learning.json").write_text(json.dumps(result.metrics, indent=1))
    return result.model.save(path)


# ---- tables ---------------------------------------------------------------------------------
def fmt(v: float | None) -> str:
    if v is None or not np.isfinite(v):
        return "—"
    if float(v).is_integer() or abs(v) >= 100:
        return f"{v:.0f}"
    return f"{v:.3g}"


def spread(values) -> str:
    v = np.array([x for x in values if x is not None], dtype=float)
    v = v[np.isfinite(v)]
    if not len(v):
        return "—"
    if v.min() == v.max():
        return fmt(v[0])
    sep = " to " if v.min() < 0 else "-"
    return f"{fmt(np.median(v))} ({fmt(v.min())}{sep}{fmt(v.max())})"


def outcomes(runs: list[dict]) -> str:
    counts: dict[str, int] = {}
    for r in runs:
        counts[str(r.get("outcome"))] = counts.get(str(r.get("outcome")), 0) + 1
    return ", ".join(f"{k} {n}" for k, n in sorted(counts.items(), key=lambda kv: -kv[1]))


def theorem4_share(runs: list[dict]) -> str:
    checked = [r["theorem4"]["within_upper"] for r in runs if r.get("theorem4")]
    return f"{sum(checked)}/{len(checked)}" if checked else "—"


def case_table(results: list[dict], scenario: str, victim: str, planners: list[str],
               traps: list[tuple[float, float]]) -> str:
    head = ["case", "n", "success", "outcomes", *COLUMNS, "T4 within upper"]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for planner, trap in itertools.product(planners, traps):
        runs = [r for r in results if r["planner"] == planner and trap_key(r["trap"]) == trap]
        if not runs:
            continue
        ok = [r for r in runs if r.get("success")]
        failed = [r for r in runs if not r.get("success")]
        case = f"{planner} {trap_label(trap)}"
        rate = f"{len(ok)}/{len(runs)} ({100 * len(ok) / len(runs):.0f}%)"
        for label, rows in (("successful", ok), ("failed", failed)):
            if not rows:
                continue
            cells = [spread(r.get(c) for r in rows) for c in COLUMNS]
            lines.append(f"| {case}, ours, {label} runs | {len(rows)} | "
                         f"{rate if label == 'successful' or not ok else ''} | "
                         f"{outcomes(rows)} | " + " | ".join(cells)
                         + f" | {theorem4_share(rows)} |")
        paper = PAPER.get((scenario, victim, planner, trap))
        if paper:
            cells = [fmt(paper[c]) if c in paper else "" for c in COLUMNS]
            lines.append(f"| {case}, paper | | | | " + " | ".join(cells) + " | |")
    return "\n".join(lines)


def by_seed(results: list[dict], planner: str, trap) -> dict[int, dict]:
    return {r["seed"]: r for r in results if r["planner"] == planner
            and trap_key(r["trap"]) == trap}


def describe_failure(r: dict) -> str:
    if "error" in r:
        return f"error {r['error']}"
    return (f"outcome {r.get('outcome')}, start {r.get('attack_start')}, "
            f"distance to trap {fmt(r.get('distance_to_trap'))}, "
            f"reentries {r.get('reentries')}, "
            f"entry {r.get('entry_rule')}, min distance {fmt(r.get('min_distance', np.nan))}")


def failure_lines(seeds: list[int], runs: tuple[tuple[str, dict[int, dict]], ...]) -> list[str]:
    """The seeds left out of a paired comparison because a run failed, per planner; each seed
    listed when there are few, else summarised (every run's details are in its JSON)."""
    lines = []
    for planner, r in runs:
        failed = [s for s in seeds if not r[s].get("success")]
        if not failed:
            continue
        rows = [r[s] for s in failed]
        lines.append(f"- {planner} failed on {len(failed)}/{len(seeds)} seeds "
                     f"({outcomes(rows)}): {seed_text(failed)}; reentries "
                     f"{spread(x.get('reentries') for x in rows)}, distance to trap "
                     f"{spread(x.get('distance_to_trap') for x in rows)}")
        if len(failed) <= 5:
            lines += [f"  - seed {s}: {describe_failure(r[s])}" for s in failed]
    if lines:
        lines = ["Seeds left out because a run failed:", *lines, ""]
    return lines


def theorem5_section(results: list[dict], planners: list[str],
                     traps: list[tuple[float, float]]) -> str:
    from mpcattack.metrics import theorem5_check

    lines = []
    for alg2, alg3 in THEOREM5_PAIRS:
        if alg2 not in planners or alg3 not in planners:
            continue
        for trap in traps:
            a, b = by_seed(results, alg2, trap), by_seed(results, alg3, trap)
            seeds = sorted(set(a) & set(b))
            if not seeds:
                continue
            both = [s for s in seeds if a[s].get("success") and b[s].get("success")]
            checks = {s: theorem5_check(a[s]["horizon"], b[s]["horizon"], b[s]["active_ratio"])
                      for s in both}
            n_h = sum(c["h2_le_2h1"] for c in checks.values())
            n_r = sum(c["active_ratio_le_half"] for c in checks.values())
            n_all = sum(c["h2_le_2h1"] and c["active_ratio_le_half"] for c in checks.values())
            lines += [f"### Theorem 5: H1 = {alg2}, H2 = {alg3}, trap {trap_label(trap)}", "",
                      f"{len(seeds)} common seeds, both succeeded on {len(both)}; of those, "
                      f"H2 <= 2 H1 on {n_h}/{len(both)}, active ratio <= 0.5 on "
                      f"{n_r}/{len(both)}, both on {n_all}/{len(both)}.", ""]
            bad = [s for s, c in checks.items()
                   if not (c["h2_le_2h1"] and c["active_ratio_le_half"])]
            if bad:
                lines += ["| seed | H1 | H2 | H2 / H1 | active ratio (Alg. 3) | violates |",
                          "| --- | --- | --- | --- | --- | --- |"]
                for s in bad:
                    c = checks[s]
                    why = [w for w, k in (("H2 > 2 H1", "h2_le_2h1"),
                                          ("ratio > 0.5", "active_ratio_le_half")) if not c[k]]
                    lines.append(f"| {s} | {c['h1']} | {c['h2']} | {c['h2'] / c['h1']:.2f} | "
                                 f"{c['active_ratio']:.3f} | {', '.join(why)} |")
                lines.append("")
            lines += failure_lines(seeds, ((alg2, a), (alg3, b)))
    return "\n".join(lines)


def paired_section(results: list[dict], planners: list[str],
                   traps: list[tuple[float, float]]) -> str:
    lines = []
    for (pa, pb), trap in itertools.product(itertools.combinations(planners, 2), traps):
        a, b = by_seed(results, pa, trap), by_seed(results, pb, trap)
        seeds = sorted(set(a) & set(b))
        if not seeds:
            continue
        both = [s for s in seeds if a[s].get("success") and b[s].get("success")]
        n_a = sum(bool(a[s].get("success")) for s in seeds)
        n_b = sum(bool(b[s].get("success")) for s in seeds)
        lines += [f"### {pa} (A) vs {pb} (B), trap {trap_label(trap)}", "",
                  f"{len(seeds)} common seeds; A succeeded on {n_a}, B on {n_b}, both on "
                  f"{len(both)}. Medians (min-max) over the seeds where both succeeded.", ""]
        if not both:
            continue
        lines += ["| metric | A | B | B - A (per seed) | B / A (per seed) |",
                  "| --- | --- | --- | --- | --- |"]
        for c in PAIRED:
            va = np.array([a[s][c] for s in both], dtype=float)
            vb = np.array([b[s][c] for s in both], dtype=float)
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = vb / va
            lines.append(f"| {c} | {spread(va)} | {spread(vb)} | {spread(vb - va)} | "
                         f"{spread(ratio)} |")
        lines.append("")
    return "\n".join(lines)


def option_text(options: dict[str, dict]) -> str:
    """``; planner option K = V`` per option, ``(P only)`` after one not every planner has."""
    pairs = {(k, repr(v)) for opts in options.values() for k, v in opts.items()}
    parts = []
    for k, v in sorted(pairs):
        having = [p for p, opts in options.items() if k in opts and repr(opts[k]) == v]
        scope = "" if len(having) == len(options) else f" ({', '.join(having)} only)"
        parts.append(f"; planner option {k} = {v}{scope}")
    return "".join(parts)


def report(results: list[dict], args: argparse.Namespace, model: Path,
           traps: list[tuple[float, float]]) -> str:
    from mpcattack.scenarios import load_scenario

    unit = load_scenario(args.scenario, args.overrides).length_unit
    codes = {r.get("code_sha256") for r in results}
    used = {tuple(r["detection_angle_used_deg"]) for r in results
            if "detection_angle_used_deg" in r}
    clip_note = "" if args.max_sector_deg is None else (
        f" with its learned sector narrowed to at most {args.max_sector_deg:g} deg (alpha^ used: "
        + ", ".join(f"[{lo:.1f}, {hi:.1f}] deg" for lo, hi in sorted(used)) + ")")
    option_note = option_text(args.planner_options)
    set_note = f" with {', '.join(args.overrides)} (labelled variant)" if args.overrides else ""
    code_note = (f"mpcattack at {git_revision()} (sources sha256 {next(iter(codes))[:12]})"
                 if len(codes) == 1 and None not in codes else
                 f"WARNING: results of {len(codes)} different mpcattack source versions")
    errors = [r for r in results if "error" in r]
    secs = np.array([r["seconds"] for r in results if "seconds" in r], dtype=float)
    parts = [
        f"## {args.scenario}{set_note}, {args.victim} victim: {', '.join(args.planners)}", "",
        f"{code_note}. Model `{model}`{clip_note}{option_note}; seeds {seed_text(args.seeds)}; "
        f"traps {', '.join(trap_label(t) for t in traps)}; lengths in {unit}. Medians (min-max) "
        "over the successful runs; a second row summarises the failed ones, which have no "
        "horizon, path ratio or active ratio (—) and give their distance to the trap at the "
        "end; 'paper' rows are "
        "DESIGN.md section 5. T4 within upper: runs whose Theorem 4 check applies and holds / "
        "runs where it applies." + (f" Wall time per run (one process): median "
                                    f"{np.median(secs):.1f} s, max {secs.max():.1f} s."
                                    if len(secs) else ""), "",
        case_table(results, args.scenario, args.victim, args.variants, traps), ""]
    if errors:
        parts += [f"{len(errors)} runs raised:"]
        parts += [f"- {r['planner']} {trap_label(r['trap'])} seed {r['seed']}: {r['error']}"
                  for r in errors] + [""]
    t5 = theorem5_section(results, args.planners, traps)
    paired = paired_section(results, args.variants, traps)
    if t5:
        parts += [t5]
    if paired:
        parts += ["### Paired medians", "", paired]
    return "\n".join(parts).rstrip() + "\n"


def seed_text(seeds: list[int]) -> str:
    """``[0, 1, 2, 3, 7, 9, 10]`` -> ``"0-3, 7, 9, 10"``."""
    parts, run = [], [seeds[0]] if seeds else []
    for s in seeds[1:]:
        if s == run[-1] + 1:
            run.append(s)
            continue
        parts.append(run)
        run = [s]
    if run:
        parts.append(run)
    return ", ".join(f"{r[0]}-{r[-1]}" if len(r) > 2 else ", ".join(map(str, r)) for r in parts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-sim")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        dest="overrides", help="change one field of the scenario (repeatable), "
                        "e.g. victim.obstacle_memory=1.0")
    parser.add_argument("--victim", default=None, help="dwa, apf or module:Class "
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
        path = run_path(args.out, planner, trap, seed)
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
    todo = sum(not run_path(args.out, p, t, s).is_file() for p, t, s in tasks)
    print(f"{len(tasks)} runs, {len(tasks) - todo} already in {args.out}", file=sys.stderr)
    results = list(tqdm(
        Parallel(n_jobs=args.jobs, return_as="generator_unordered")(
            delayed(run_case)(args.scenario, args.victim, str(model), sha, args.max_sector_deg,
                              p, t, s, args.out, args.oracle,
                              args.planner_options[p.removesuffix(ORACLE)],
                              tuple(args.overrides))
            for p, t, s in tasks),
        total=len(tasks), desc="attack runs"))
    text = report(results, args, model, traps)
    (args.out / "table.md").write_text(text)
    if args.doc is not None:
        args.doc.parent.mkdir(parents=True, exist_ok=True)
        args.doc.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
