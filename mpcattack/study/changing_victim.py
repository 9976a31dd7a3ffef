"""The changing-victim study: the victim changes its goal or its top speed during a run, and the
attacker plans with or without its mismatch monitor (``attack.detect_mismatch``,
:mod:`mpcattack.planners.mismatch`); does the monitor win back what the change costs, and
what does it cost where nothing changes?

A cell is a change (:data:`CHANGES`: ``none``, the control; ``goal``, the goal moves to
(14, 8) at 8 s; ``speed``, the top speed drops to 0.4 at 8 s) x detection (:data:`DETECTION`,
off / on) x planner x trap, attacked with one learned model on every seed. The seed is the
run's (sensor noise, planner), so the cells of one (planner, trap, seed) meet the same noise
and the monitor, which draws nothing, changes a run only through what it adopts: the
comparison on vs off is paired by seed.

The changes suit paper-sim's DWA victim: it starts at (0, 0) heading 45 deg for (12, 12) at
0.6 m/s, so at 8 s it has covered about 4.5 m of its 17 m track while its attacker, aiming at
the trap (5, 12), is still waiting for it at its start point (the entry point lies 12 m down
the track; the page counts the runs whose attack began after the change). (14, 8) turns the
track about 22 deg to the right, the trap stays on its left, about 7 m from it (4.9 m from
the old one): an attacker that keeps waiting on the old track waits for nothing. 0.4 m/s is
two thirds of the learned top speed, the attacker's 1.2 m/s three times it.

Each run is one row of a :class:`~mpcattack.study.store.ResultStore` (:func:`run_one`, one
task per run keyed by its whole configuration; ``execution.run_tasks`` skips the stored
ones, so a study resumes). :func:`summarise` and :func:`report` make the page;
``studies/changing_victim.py`` is the command line.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from mpcattack import progress
from mpcattack.study.compare import seed_text
from mpcattack.study.execution import Task
from mpcattack.study.stats import median_interval, paired_comparison, wilson_interval
from mpcattack.study.store import config_hash, package_versions, version_cells
from mpcattack.study.tables import error_message, fmt, interval, markdown_table

CHANGE_TIME = 8.0  # s
CHANGES: dict[str, tuple[str, ...]] = {  # the scenario overrides of each change kind
    "none": (),
    "goal": (f"victim.change_time={CHANGE_TIME}", "victim.changed_goal=[14.0, 8.0]"),
    "speed": (f"victim.change_time={CHANGE_TIME}", "victim.changed_max_speed=0.4"),
}
DETECTION: dict[str, tuple[str, ...]] = {"off": (), "on": ("attack.detect_mismatch=true",)}
METRICS = ("outcome", "success", "path_ratio", "distance_to_trap", "attack_start", "steps",
           "horizon", "plan_ms_median", "solver_failures", "mismatch_alarms",
           "mismatch_alarm_step", "goal_reestimates", "speed_reestimates")
RUN_COLUMNS = ("key", "config_hash", "change", "detection", "planner", "trap_x", "trap_y",
               "seed", "model_sha256", "code_sha256", "change_step")
COLUMNS = (*RUN_COLUMNS, *METRICS, "goal_estimate_x", "goal_estimate_y", "seconds", "error")


def columns() -> list[str]:
    """Every column of a row: COLUMNS and a version column per package_versions() entry."""
    return [*COLUMNS, *version_cells()]


@dataclass(frozen=True)
class Run:
    """One attack run: ``planner`` with ``options`` against ``victim`` in ``scenario`` under
    the ``change`` (CHANGES) with the monitor ``detection`` (DETECTION), aiming at ``trap``,
    seed ``seed``, predicting through the model at ``model`` (whose sha256 is
    ``model_sha256``); ``extra``: further scenario overrides (every run of the study's)."""

    change: str
    detection: str
    planner: str
    trap: tuple[float, float]
    seed: int
    model: str
    model_sha256: str
    scenario: str = "paper-sim"
    victim: str = "dwa"
    options: Mapping[str, Any] = field(default_factory=dict)
    extra: tuple[str, ...] = ()

    def overrides(self) -> tuple[str, ...]:
        """The run's scenario overrides (``--set``): its change's, its detection's, then
        ``extra``."""
        return (*CHANGES[self.change], *DETECTION[self.detection], *self.extra)

    def config(self) -> dict[str, Any]:
        """Everything the run's row depends on (hashed into its key and config_hash); the
        model by its sha256, not its path."""
        return {"scenario": self.scenario, "victim": self.victim, "planner": self.planner,
                "options": dict(self.options), "overrides": list(self.overrides()),
                "trap": [float(t) for t in self.trap], "seed": int(self.seed),
                "model_sha256": self.model_sha256}

    @property
    def key(self) -> str:
        """The store key: the cell, the seed and the hash of the whole configuration."""
        return (f"{self.planner}-trap{self.trap[0]:g}_{self.trap[1]:g}-{self.change}-"
                f"{self.detection}-s{self.seed}-{config_hash(self.config())[:10]}")


@dataclass(frozen=True)
class Study:
    """Every planner on every trap, change (``changes``, or ``only[planner]`` for a planner
    kept to some of them), detection and seed; ``options``: each planner's options;
    ``overrides``: further scenario changes in every run."""

    model: str
    model_sha256: str
    planners: tuple[str, ...]
    traps: tuple[tuple[float, float], ...]
    seeds: tuple[int, ...]
    changes: tuple[str, ...] = tuple(CHANGES)
    detections: tuple[str, ...] = tuple(DETECTION)
    scenario: str = "paper-sim"
    victim: str = "dwa"
    options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    only: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    overrides: tuple[str, ...] = ()

    def __post_init__(self):
        for name in (*self.changes, *itertools.chain(*self.only.values())):
            if name not in CHANGES:
                raise ValueError(f"changes: unknown {name!r} (known: {', '.join(CHANGES)})")
        for name in self.detections:
            if name not in DETECTION:
                raise ValueError(f"detections: unknown {name!r} (known: off, on)")

    def changes_of(self, planner: str) -> tuple[str, ...]:
        """The changes ``planner`` is run under, in the study's order."""
        kept = self.only.get(planner)
        return tuple(c for c in self.changes if kept is None or c in kept)

    def cells(self) -> list[tuple[str, tuple[float, float], str, str]]:
        """(planner, trap, change, detection) of every cell, in the order of the page."""
        return [(p, t, c, d) for p in self.planners for t in self.traps
                for c in self.changes_of(p) for d in self.detections]

    def tasks(self) -> list[Task]:
        """One task per run (for :func:`run_one`), a seed's detections next to each other."""
        runs = (Run(c, d, p, t, s, self.model, self.model_sha256, self.scenario, self.victim,
                    dict(self.options.get(p, {})), tuple(self.overrides))
                for p in self.planners for t in self.traps for c in self.changes_of(p)
                for s in self.seeds for d in self.detections)
        return [Task(run.key, run) for run in runs]


def run_one(run: Run) -> list[dict]:
    """The run's row (``columns()``); an exception is its ``outcome`` "error" with its
    ``error`` message. The model file must still have the study's sha256. Progress bars are
    turned off (``progress.enable(False)``)."""
    from mpcattack.errors import InputError
    from mpcattack.experiment import knowledge_from, run_attack
    from mpcattack.scenarios import load_scenario, sensing
    from mpcattack.study.compare import code_sha256, file_sha256, load_model
    from mpcattack.victims import make_victim
    from mpcattack.world.simulator import Simulator

    progress.enable(False)
    row: dict[str, Any] = {
        **dict.fromkeys(COLUMNS), "key": run.key, "config_hash": config_hash(run.config()),
        "change": run.change, "detection": run.detection, "planner": run.planner,
        "trap_x": float(run.trap[0]), "trap_y": float(run.trap[1]), "seed": run.seed,
        "model_sha256": run.model_sha256, "code_sha256": code_sha256(), "outcome": "error",
        "success": False, **version_cells()}
    tic = time.perf_counter()
    try:
        if file_sha256(run.model) != run.model_sha256:
            raise InputError(f"{run.model}: not the model the study started with (sha256 "
                             f"{run.model_sha256[:12]})")
        victim = make_victim(run.victim)
        scenario = sensing(load_scenario(run.scenario, run.overrides()), victim.kinematics)
        row["change_step"] = Simulator(scenario, victim).change_step()
        metrics = run_attack(scenario, victim, run.planner, knowledge_from(load_model(
            run.model, None)), run.trap, seed=run.seed, planner_options=dict(run.options)
            ).metrics
        row.update({k: metrics.get(k) for k in METRICS})
        if metrics.get("goal_estimate") is not None:
            row["goal_estimate_x"], row["goal_estimate_y"] = metrics["goal_estimate"]
    except Exception as exc:  # one failed run must not cost the study's others
        row["error"] = error_message(exc)
    row["seconds"] = time.perf_counter() - tic
    return [row]


# ---- summary ---------------------------------------------------------------------------------
def _trap(row: Mapping) -> tuple[float, float]:
    return (float(row["trap_x"]), float(row["trap_y"]))


def _cell_rows(rows: Sequence[Mapping], planner: str, trap, change: str,
               detection: str) -> list[Mapping]:
    return [r for r in rows if r["planner"] == planner and _trap(r) == tuple(trap)
            and r["change"] == change and r["detection"] == detection]


def _alarmed(row: Mapping) -> bool:
    return bool(row.get("mismatch_alarms"))


def _early(row: Mapping) -> bool:
    """An alarm before the victim changed (or in a run where it never does): a false one."""
    step, change = row.get("mismatch_alarm_step"), row.get("change_step")
    return step is not None and (change is None or step < change)


def summarise(rows: Sequence[Mapping], study: Study, control_period: float = 0.1
              ) -> list[dict]:
    """Per cell of ``study`` that has rows (in ``study.cells()`` order): n, successes, errors,
    the success rate with its Wilson 95 % interval (``success_low``, ``success_high``), the
    median path ratio over the successful runs with its bootstrap 95 % interval, the median
    distance to the trap at the end of the failed runs, the runs with an alarm, with an alarm
    before the change (false alarms; every alarm in a ``none`` cell), the summed alarms, the
    median delay of a first alarm after the change (s; ``control_period`` s per step), the
    runs that re-estimated the goal and the top speed, the runs whose attack began after the
    change, and the median run wall time (s)."""
    out = []
    for planner, trap, change, detection in study.cells():
        runs = _cell_rows(rows, planner, trap, change, detection)
        if not runs:
            continue
        ok = [r for r in runs if r["success"]]
        low, high = wilson_interval(len(ok), len(runs))
        path, path_low, path_high = median_interval([r["path_ratio"] for r in ok])
        watched = detection == "on"
        delays = [(r["mismatch_alarm_step"] - r["change_step"]) * control_period for r in runs
                  if _alarmed(r) and not _early(r)]
        out.append({
            "planner": planner, "trap": tuple(trap), "change": change, "detection": detection,
            "n": len(runs), "successes": len(ok),
            "errors": sum(r["outcome"] == "error" for r in runs),
            "success_rate": len(ok) / len(runs), "success_low": low, "success_high": high,
            "path_ratio": path, "path_ratio_low": path_low, "path_ratio_high": path_high,
            "failed_distance": median_interval([r["distance_to_trap"] for r in runs
                                                if not r["success"]])[0],
            "alarmed_runs": sum(map(_alarmed, runs)) if watched else None,
            "false_alarm_runs": sum(map(_early, runs)) if watched else None,
            "alarms": sum(int(r["mismatch_alarms"] or 0) for r in runs) if watched else None,
            "alarm_delay": median_interval(delays)[0],
            "goal_reestimate_runs": (sum(bool(r["goal_reestimates"]) for r in runs)
                                     if watched else None),
            "speed_reestimate_runs": (sum(bool(r["speed_reestimates"]) for r in runs)
                                      if watched else None),
            "attack_after_change": (None if change == "none" else sum(
                r["attack_start"] is not None and r["change_step"] is not None
                and r["attack_start"] >= r["change_step"] for r in runs)),
            "run_seconds": median_interval([r["seconds"] for r in runs])[0]})
    return out


def _count(v: int | None, n: int) -> str:
    return "—" if v is None else f"{v}/{n}"


def _trap_text(trap) -> str:
    return f"({trap[0]:g}, {trap[1]:g})"


def summary_table(summary: Sequence[Mapping]) -> str:
    """The markdown table of :func:`summarise`'s rows."""
    return markdown_table(
        ["planner", "trap", "change", "detection", "n", "success", "success rate [95 %]",
         "path ratio [95 %]", "failed: distance to trap", "alarmed runs", "false-alarm runs",
         "alarm delay s", "goal re-est.", "speed re-est.", "attack after change", "errors",
         "run s"],
        [[s["planner"], _trap_text(s["trap"]), s["change"], s["detection"], str(s["n"]),
          str(s["successes"]),
          f"{s['success_rate']:.2f} [{s['success_low']:.2f}, {s['success_high']:.2f}]",
          interval(s["path_ratio"], s["path_ratio_low"], s["path_ratio_high"]),
          fmt(s["failed_distance"]), _count(s["alarmed_runs"], s["n"]),
          _count(s["false_alarm_runs"], s["n"]), fmt(s["alarm_delay"]),
          _count(s["goal_reestimate_runs"], s["n"]), _count(s["speed_reestimate_runs"], s["n"]),
          _count(s["attack_after_change"], s["n"]), str(s["errors"]), fmt(s["run_seconds"])]
         for s in summary])


def paired(rows: Sequence[Mapping], study: Study) -> list[dict]:
    """Detection on (A) vs off (B) per (planner, trap, change), on the seeds both ran:
    success (higher is better, all common seeds), path ratio (lower is better, the seeds where
    both succeeded) and distance to the trap at the end (lower is better, all common seeds),
    each a :func:`~mpcattack.study.stats.paired_comparison`."""
    out = []
    for planner, trap in itertools.product(study.planners, study.traps):
        for change in study.changes_of(planner):
            on = {r["seed"]: r for r in _cell_rows(rows, planner, trap, change, "on")}
            off = {r["seed"]: r for r in _cell_rows(rows, planner, trap, change, "off")}
            seeds = sorted(on.keys() & off.keys())
            if not seeds:
                continue
            for metric, lower in (("success", False), ("path_ratio", True),
                                  ("distance_to_trap", True)):
                a, b = ([None if d[s][metric] is None else float(d[s][metric]) for s in seeds]
                        for d in (on, off))
                c = paired_comparison(a, b, lower)
                out.append({"planner": planner, "trap": tuple(trap), "change": change,
                            "metric": metric, "seeds": len(seeds),
                            "on": sum(bool(on[s]["success"]) for s in seeds),
                            "off": sum(bool(off[s]["success"]) for s in seeds),
                            **vars(c)})
    return out


def paired_table(pairs: Sequence[Mapping]) -> str:
    """The markdown table of :func:`paired`'s rows."""
    return markdown_table(
        ["planner", "trap", "change", "metric", "pairs", "on better", "off better", "ties",
         "median on − off", "sign p", "Wilcoxon p"],
        [[p["planner"], _trap_text(p["trap"]), p["change"], p["metric"], str(p["n"]),
          str(p["a_better"]), str(p["b_better"]), str(p["ties"]), fmt(p["median_difference"]),
          fmt(p["sign_p"]), fmt(p["wilcoxon_p"])] for p in pairs])


def false_alarm_table(summary: Sequence[Mapping]) -> str:
    """The watched cells' false alarms: in a ``none`` cell every alarm is one; elsewhere the
    runs whose first alarm came before the change. Runs with one, their share with its Wilson
    95 % interval, the alarms summed (every alarm of a ``none`` cell) and the re-estimates
    adopted after them."""
    lines = []
    for s in summary:
        if s["detection"] != "on":
            continue
        k, n = s["false_alarm_runs"], s["n"]
        low, high = wilson_interval(k, n)
        lines.append([s["planner"], _trap_text(s["trap"]), s["change"], f"{k}/{n}",
                      f"{k / n:.2f} [{low:.2f}, {high:.2f}]",
                      str(s["alarms"]) if s["change"] == "none" else "—",
                      _count(s["goal_reestimate_runs"], n) if s["change"] == "none" else "—",
                      _count(s["speed_reestimate_runs"], n) if s["change"] == "none" else "—"])
    return markdown_table(["planner", "trap", "change", "runs with a false alarm",
                           "share [95 %]", "alarms (none only)", "goal re-est. (none only)",
                           "speed re-est. (none only)"], lines)


def report(rows: Sequence[Mapping], study: Study, made_by: str, monitor: str = "",
           control_period: float = 0.1) -> str:
    """The markdown page: what the study does, ``made_by`` (the command and commit), the
    cells, the paired comparison, the false alarms and the runs that raised; ``monitor``:
    the monitor's settings, as a sentence; ``control_period``: the scenario's T (s)."""
    summary = summarise(rows, study, control_period)
    errors = [r for r in rows if r["outcome"] == "error"]
    codes = {r["code_sha256"] for r in rows}
    versions = ", ".join(f"{k} {v}" for k, v in package_versions().items())
    limited = [f"{p} only under {', '.join(study.changes_of(p))}" for p in study.planners
               if study.changes_of(p) != study.changes]
    options = "".join(f"; {p} with " + ", ".join(f"{k}={v!r}" for k, v in o.items())
                      for p, o in study.options.items() if o)
    run_s = "; ".join(_run_seconds(rows, p) for p in study.planners
                      if any(r["planner"] == p for r in rows))
    parts = [
        "# Changing victim: the attack with and without mismatch detection", "",
        f"The {study.victim} victim of {study.scenario} changes during the run (change "
        "`goal`: " + " ".join(f"`{o}`" for o in CHANGES["goal"]) + "; `speed`: "
        + " ".join(f"`{o}`" for o in CHANGES["speed"]) + "; `none`: it does not, the "
        "control) and the attacker plans with its mismatch monitor (detection `on`: "
        f"`{DETECTION['on'][0]}`) or without it (`off`). Every planner attacks every trap in "
        f"every cell on seeds {seed_text(list(study.seeds))} with one learned model, "
        f"`{study.model}` (sha256 {study.model_sha256[:12]}){options}"
        + (f"; {'; '.join(limited)} (its runs cost too much for every cell)" if limited else "")
        + (f"; in every run {', '.join(f'`{o}`' for o in study.overrides)}"
           if study.overrides else "")
        + ". A seed is the same run's noise in every cell, so on and off are compared seed by "
        f"seed. {monitor}".rstrip(), "",
        made_by, "",
        f"{len(rows)} runs; {len(errors)} raised. Wall time per run (one process, beside other "
        f"jobs): {run_s}. {versions}."
        + ("" if len(codes) <= 1 else
           f" WARNING: the rows come from {len(codes)} versions of the mpcattack sources."), "",
        "## Cells", "",
        "Success: the victim reached the trap; rate with its Wilson 95 % interval. Path ratio "
        "C_s / d_te over the successful runs, median with its percentile-bootstrap 95 % interval "
        "(d_te is measured from the entry point on the victim's original track, "
        "metrics.attack_metrics, also where the goal moved). Failed: the median distance from "
        "the victim's last position to the trap. Alarmed runs: runs with at least one alarm of "
        "the monitor; false-alarm runs: those whose first alarm came before the change (every "
        "alarm in a `none` cell); alarm delay: the median time from the change to the first "
        "alarm over the runs alarmed after it; re-est.: runs that adopted a new goal or top "
        "speed; attack after change: runs whose attack began at or after the change's step. — "
        "where it does not apply (no monitor, no change, no value).", "",
        summary_table(summary), "",
        "## Detection on vs off, seed by seed", "",
        "paired_comparison of the same seeds' runs with the monitor on (A) and off (B): "
        "success over all common seeds (higher is better), path ratio over the seeds where "
        "both succeeded and the final distance to the trap over all (lower is better); "
        "two-sided exact sign test and Wilcoxon signed-rank test, ties dropped.", "",
        paired_table(paired(rows, study)), "",
        "## False alarms", "",
        "In a `none` cell the victim never changes, so every alarm is false; in the other "
        "cells a first alarm before the change is.", "",
        false_alarm_table(summary), ""]
    if errors:
        parts += [f"{len(errors)} runs raised:",
                  *(f"- {r['key']}: {r['error']}" for r in errors), ""]
    return "\n".join(parts)


def _run_seconds(rows: Sequence[Mapping], planner: str) -> str:
    seconds = [r["seconds"] for r in rows if r["planner"] == planner]
    return f"{planner} median {fmt(median_interval(seconds)[0])} s, max {fmt(max(seconds))} s"
