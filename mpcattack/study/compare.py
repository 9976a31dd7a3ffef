"""Attack planners compared on one scenario and victim: the runs of a study, kept one JSON
file per (planner, trap, seed) so that an interrupted study resumes, and the markdown report
of their medians beside the paper's numbers, Theorem 5's check and paired medians.
``studies/compare_planners.py`` is its command line.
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

from mpcattack.experiment import ORACLE_LABEL as ORACLE  # a planner on the true victim
from mpcattack.files import atomic_write_text
from mpcattack.study.paper_numbers import PAPER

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




def run_file(out: Path, planner: str, trap, seed: int) -> Path:
    name = planner.removesuffix(ORACLE) + ("-oracle" if planner.endswith(ORACLE) else "")
    return out / f"{name}-trap{trap[0]:g}_{trap[1]:g}-s{seed}.json"


def run_case(scenario_name: str, victim_name: str, model_path: str, model_sha: str,
             max_sector_deg: float | None, planner: str, trap: tuple[float, float], seed: int,
             out: Path, oracle: str = "none", options: dict | None = None,
             overrides: tuple[str, ...] = (), trajectory: bool = False) -> dict:
    """One attack run's metrics (kept in ``out``; an existing file is returned as it is).
    ``planner`` ending in ``ORACLE`` predicts with the true victim (``oracle="victim"``).
    ``trajectory``: also keep the run's trajectory, as ``<the JSON file>.npz``."""
    path = run_file(out, planner, trap, seed)
    variant = planner
    if planner.endswith(ORACLE):
        planner, oracle = planner.removesuffix(ORACLE), "victim"
    if path.is_file() and (not trajectory or path.with_suffix(".npz").is_file()):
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
        run = run_attack(scenario, make_victim(victim_name), planner, knowledge, trap,
                         seed=seed, planner_options=options)
        metrics = run.metrics
        if trajectory:
            run.trajectory.save(path.with_suffix(".npz"))
        result.update(metrics)
        result.update(planner=variant, victim=victim_name, planner_label=metrics["planner"])
    except Exception as exc:  # kept, counted and reported, not fatal to the study
        result.update(error=f"{type(exc).__name__}: {exc}", success=False, outcome="error")
    result["seconds"] = time.perf_counter() - start
    if "provenance" not in result:  # a run that failed before its metrics
        from mpcattack.provenance import provenance

        result["provenance"] = provenance()
    atomic_write_text(path, json.dumps(result, indent=1))
    return result


def run_cases(calls: list[tuple[tuple, dict]], jobs: int = 1, desc: str = "attack runs",
              progress: bool = True) -> list[dict]:
    """``run_case(*args, **kwargs)`` for each ``(args, kwargs)`` of ``calls`` on ``jobs``
    processes (joblib), in the order they finish, with a progress bar."""
    from joblib import Parallel, delayed
    from tqdm import tqdm

    return list(tqdm(Parallel(n_jobs=jobs, return_as="generator_unordered")(
        delayed(run_case)(*a, **kw) for a, kw in calls), total=len(calls), desc=desc,
        disable=not progress))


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
        "end; 'paper' rows are the paper's (Sections V and VI). T4 within upper: runs whose "
        "Theorem 4 check applies and holds / runs where it applies."
        + (f" Wall time per run (one process): median {np.median(secs):.1f} s, max "
           f"{secs.max():.1f} s." if len(secs) else ""), "",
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


