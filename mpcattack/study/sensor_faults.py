"""Attack planners under sensor faults: cells of ``[sensor]`` overrides, each attacked by the
given planners on the given seeds (``compare.run_case``, one JSON per run, so a study resumes),
and the markdown table of success (Wilson interval), median path ratio, median active ratio
(hands-off planners) and the lost and gated observations per (cell, planner).
``studies/sensor_faults.py`` is its command line.

A cell is a comma-joined list of ``KEY=VALUE`` scenario overrides (``--set``); a KEY without a
dot is a field of ``[sensor]``: ``dropout=0.1,dropout_burst=4`` is
``sensor.dropout=0.1`` and ``sensor.dropout_burst=4``.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mpcattack.study.stats import wilson_interval

HANDS_OFF = ("sampling-handsoff", "mpc-p2", "macro-p2")  # planners that idle: active ratio
_SPLIT = re.compile(r",(?=\s*[A-Za-z_][\w.]*\s*=)")  # a comma that starts the next KEY=


def cell_overrides(cell: str) -> tuple[str, ...]:
    """The ``--set`` overrides of a cell, e.g. ``"dropout=0.1,occlusion=true"`` ->
    ``("sensor.dropout=0.1", "sensor.occlusion=true")``; KEY without a dot is in ``sensor``."""
    out = []
    for part in _SPLIT.split(cell.strip()):
        key, sep, value = (p.strip() for p in part.partition("="))
        if not sep or not key or not value:
            raise ValueError(f"--cells: each cell must be KEY=VALUE[,KEY=VALUE...] "
                             f"(got {cell!r})")
        out.append(f"{key if '.' in key else 'sensor.' + key}={value}")
    return tuple(out)


def cell_folder(out: Path, cell: str) -> Path:
    """Where a cell's runs are kept: a folder of ``out`` named after the cell's text."""
    return Path(out) / re.sub(r"[^A-Za-z0-9._-]+", "_", cell.strip())


def cell_calls(cells: Sequence[str], planners: Sequence[str], seeds: Sequence[int],
               trap: tuple[float, float], out: Path, scenario: str, victim: str,
               model: str, model_sha: str) -> list[tuple[tuple, dict]]:
    """The ``compare.run_case`` calls of the study, as ``run_cases`` takes them: every
    (cell, planner, seed), kept in the cell's folder; each result is labelled with its cell
    (its ``scenario_overrides``)."""
    calls = []
    for cell in cells:
        folder = cell_folder(out, cell)
        for planner in planners:
            for seed in seeds:
                calls.append(((), {
                    "scenario_name": scenario, "victim_name": victim, "model_path": model,
                    "model_sha": model_sha, "max_sector_deg": None, "planner": planner,
                    "trap": tuple(trap), "seed": int(seed), "out": folder,
                    "overrides": cell_overrides(cell)}))
    return calls


@dataclass(frozen=True)
class CellSummary:
    """One (cell, planner): ``runs`` (errors included, as failures), ``successes``, ``errors``,
    the Wilson 95 % interval of the success rate, the medians of the path ratio and the active
    ratio over the successful runs (None: none), and the sensor instants, lost samples and
    gated-out samples summed over the runs that ran."""

    cell: str
    planner: str
    runs: int
    successes: int
    errors: int
    success_low: float
    success_high: float
    path_ratio: float | None
    active_ratio: float | None
    observations: int
    missing: int
    rejected: int


def _median(values: list) -> float | None:
    v = np.array([x for x in values if x is not None], dtype=float)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if len(v) else None


def summarize(results: list[dict], cells: Sequence[str],
              planners: Sequence[str]) -> list[CellSummary]:
    """A :class:`CellSummary` per (cell, planner) that has results, in the given order; a
    result belongs to the cell whose overrides it was run with."""
    rows = []
    for cell in cells:
        over = list(cell_overrides(cell))
        for planner in planners:
            runs = [r for r in results if r.get("planner") == planner
                    and list(r.get("scenario_overrides", [])) == over]
            if not runs:
                continue
            ok = [r for r in runs if r.get("success")]
            low, high = wilson_interval(len(ok), len(runs))
            ran = [r for r in runs if "error" not in r]
            rows.append(CellSummary(
                cell, planner, len(runs), len(ok), len(runs) - len(ran), low, high,
                _median([r.get("path_ratio") for r in ok]),
                _median([r.get("active_ratio") for r in ok]) if planner in HANDS_OFF else None,
                sum(int(r.get("observations", 0)) for r in ran),
                sum(int(r.get("observations_missing", 0)) for r in ran),
                sum(int(r.get("observations_rejected", 0)) for r in ran)))
    return rows


def _share(count: int, total: int) -> str:
    return f"{count} ({100 * count / total:.1f}%)" if total else str(count)


def _num(v: float | None) -> str:
    return "—" if v is None else f"{v:.3g}"


def table(rows: list[CellSummary]) -> str:
    """The markdown table of ``rows``: success k/n (rate, Wilson 95 %), runs that raised,
    median path ratio and active ratio (hands-off planners; "n/a" for the others), and the lost
    and gated samples over the cell's runs (count, share of its sensor instants)."""
    head = ["cell", "planner", "success", "95% CI", "errors", "median path ratio",
            "median active ratio", "sensor instants", "missing", "rejected"]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for r in rows:
        active = _num(r.active_ratio) if r.planner in HANDS_OFF else "n/a"
        lines.append(
            f"| `{r.cell}` | {r.planner} | {r.successes}/{r.runs} "
            f"({100 * r.successes / r.runs:.0f}%) | {100 * r.success_low:.0f}-"
            f"{100 * r.success_high:.0f}% | {r.errors} | {_num(r.path_ratio)} | {active} | "
            f"{r.observations} | {_share(r.missing, r.observations)} | "
            f"{_share(r.rejected, r.observations)} |")
    return "\n".join(lines)


def errors_text(results: list[dict], limit: int = 20) -> str:
    """The runs that raised, one line each (at most ``limit``, then how many more)."""
    bad = sorted((r for r in results if "error" in r),
                 key=lambda r: (r.get("planner", ""), r.get("seed", 0)))
    lines = [f"- {' '.join(r.get('scenario_overrides', []))} {r.get('planner')} seed "
             f"{r.get('seed')}: {r['error']}" for r in bad[:limit]]
    if len(bad) > limit:
        lines.append(f"- ... and {len(bad) - limit} more")
    return "\n".join(lines)
