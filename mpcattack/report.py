"""``table.md`` of an attack run: what ran (planner, its options, victim, trap, model), then
the metrics in small tables whose column headers carry the units, the values rounded.

``metrics.json`` keeps every value unrounded; the table is for reading. A value that is not
defined (a failed run's path ratio, a planner that never planned) reads "—".
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable

from mpcattack.provenance import summary
from mpcattack.scenarios.model import Scenario

LENGTH = "length"  # stands for the scenario's length unit in UNITS
UNITS = {
    "distance_to_trap": LENGTH, "path_length": LENGTH, "ideal_path": LENGTH,
    "attacker_travel": LENGTH, "min_distance": LENGTH, "entry_point": LENGTH,
    "start_lead": LENGTH, "turn_radius": LENGTH, "trap": LENGTH,
    "theorem4.r_min": LENGTH, "theorem4.r_max": LENGTH, "theorem4.lower": LENGTH,
    "theorem4.upper": LENGTH, "theorem4.excess": LENGTH,
    "horizon": "steps", "attack_start": "step",
    "plan_ms_median": "ms", "plan_ms_p95": "ms",
}
GROUPS = (
    ("Result", ("outcome", "success", "distance_to_trap", "path_length", "ideal_path",
                "path_ratio", "horizon", "steps")),
    ("Attacker", ("attack_start", "active_steps", "active_ratio", "active_ratio_floor",
                  "attacker_travel", "min_distance", "eta_violations", "eta_clips",
                  "collisions")),
    ("Planning", ("plan_ms_median", "plan_ms_p95", "solver_failures", "entry_case",
                  "entry_point", "entry_rule", "start_lead", "reentries")),
    ("Sensor", ("observations", "observations_missing", "observations_rejected")),
)
# stated in the heading lines, not in a table
STATED = ("planner", "planner_options", "victim", "trap", "seed", "oracle",
          "scenario_overrides", "model", "trajectory", "figure", "provenance")
WIDTH = 8  # columns per table of the remaining metrics


def cell(value) -> str:
    """A value as the table shows it: 4 significant digits (whole numbers from 1000 on), "—"
    for None and non-finite numbers, yes/no for booleans, points as (x, y)."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return "—"
        return f"{value:.0f}" if abs(value) >= 1000 else f"{value:.4g}"
    if isinstance(value, list | tuple):
        return "(" + ", ".join(cell(v) for v in value) + ")"
    return str(value).replace("|", "\\|")


def header(key: str, length_unit: str) -> str:
    """``key [unit]``, or ``key`` for a dimensionless value."""
    unit = UNITS.get(key)
    return key if unit is None else f"{key} [{length_unit if unit == LENGTH else unit}]"


def option_text(options: dict) -> str:
    """``lead = 3, horizon = 20``; values other than text as JSON."""
    return ", ".join(f"{k} = {v if isinstance(v, str) else json.dumps(v)}"
                     for k, v in options.items())


def _table(keys: Iterable[str], values: dict, length_unit: str) -> list[str]:
    keys = list(keys)
    return ["| " + " | ".join(header(k, length_unit) for k in keys) + " |",
            "|" + " --- |" * len(keys),
            "| " + " | ".join(cell(values[k]) for k in keys) + " |", ""]


def attack_table(metrics: dict, scenario: Scenario) -> str:
    """The markdown of ``table.md`` for the metrics ``mpcattack attack`` prints."""
    unit = scenario.length_unit
    options = metrics.get("planner_options") or {}
    overrides = metrics.get("scenario_overrides") or []
    lines = [
        f"# {scenario.name}: {metrics.get('planner')} vs {metrics.get('victim')}, trap "
        f"{cell(metrics.get('trap'))} {unit}", "",
        f"- planner: {metrics.get('planner')}; options: "
        + (option_text(options) if options else "none given (the planner's defaults)"),
        f"- victim: {metrics.get('victim')}; seed {metrics.get('seed')}; scenario "
        f"{scenario.name}" + (f" with {', '.join(overrides)}" if overrides else ""),
        f"- model: `{metrics.get('model')}`",
        f"- lengths in {unit}; a step is one control period of "
        f"{scenario.timing.control_period:g} s; every value unrounded in `metrics.json`",
    ]
    if "provenance" in metrics:
        lines.append(f"- made with {summary(metrics['provenance'])}")
    if metrics.get("success"):
        lines += ["", f"Reached the trap: the victim ended {cell(metrics['distance_to_trap'])} "
                      f"{unit} from it.", ""]
    else:
        lines += ["", f"Failed ({metrics.get('outcome')}): the victim ended "
                      f"{cell(metrics.get('distance_to_trap'))} {unit} from the trap; a failed "
                      "run has no horizon, path ratio or active ratio (—).", ""]
    values = {k: v for k, v in metrics.items() if k not in STATED and not isinstance(v, dict)}
    for key, sub in metrics.items():  # a check's fields (Theorem 4) as their own columns
        if key not in STATED and isinstance(sub, dict):
            values.update({f"{key}.{k}": v for k, v in sub.items()})
    shown: set[str] = set()
    for title, keys in GROUPS:
        keys = [k for k in keys if k in values]
        if keys:
            lines += [f"## {title}", "", *_table(keys, values, unit)]
            shown.update(keys)
    rest = [k for k in values if k not in shown]
    if rest:
        lines += ["## Planner and checks", ""]
        for i in range(0, len(rest), WIDTH):
            lines += _table(rest[i:i + WIDTH], values, unit)
    return "\n".join(lines).rstrip() + "\n"
