"""Named ablations: one setting of the pipeline varied over values, everything else fixed.

Each value is a variant of the scenario (a ``--set`` override) or of the planners (a planner
option). A scenario variant is learned on its own (``learn``, seed ``learn_seed``; a change of
the sensor, the victim or the learning changes f^), a planner variant attacks with the base
model; then every planner attacks every trap of the scenario on every seed
(:func:`mpcattack.study.compare.run_cases`, one JSON per run, resumable). The summary gives per
value and planner the success rate with its Wilson interval and the medians of path ratio and
active ratio with bootstrap intervals. ``studies/ablation.py`` is the command line.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mpcattack.errors import InputError
from mpcattack.study.compare import file_sha256, run_cases, run_file, trap_label
from mpcattack.study.stats import median_interval, wilson_interval


@dataclass(frozen=True)
class Ablation:
    """``key`` varied over ``values``: a scenario field (``kind="scenario"``) or a planner
    option (``kind="planner"``, given to the planners that take it)."""

    name: str
    kind: str  # "scenario" or "planner"
    key: str
    values: tuple[Any, ...]
    unit: str = ""


ABLATIONS = {
    "noise": Ablation("noise", "scenario", "sensor.noise_sigma", (0.01, 0.02, 0.05, 0.1),
                      "length"),
    "samples": Ablation("samples", "scenario", "learning.n_samples", (50, 100, 200, 400)),
    "sensor-period": Ablation("sensor-period", "scenario", "timing.sensor_period",
                              (0.1, 0.2, 0.3), "s"),
    "detection-radius": Ablation("detection-radius", "scenario", "victim.detection_radius",
                                 (1.5, 2.5, 3.5), "length"),
    "horizon": Ablation("horizon", "planner", "horizon", (5, 10, 20), "sensor periods"),
}


def _slug(value: Any) -> str:
    return str(value).replace("-", "m").replace(".", "p")


def learn_variant(scenario: str, victim: str, overrides: tuple[str, ...], seed: int,
                  folder: Path) -> Path:
    """f^ of the scenario with ``overrides`` (kept in ``folder``, reused when there)."""
    path = folder / "model.npz"
    if path.is_file():
        return path
    from mpcattack.learning.runner import learn
    from mpcattack.scenarios import load_scenario
    from mpcattack.victims import make_victim

    folder.mkdir(parents=True, exist_ok=True)
    result = learn(load_scenario(scenario, overrides), make_victim(victim), seed=seed,
                   progress=False, score=False, checkpoint=folder / "excitation.npz")
    (folder / "learning.json").write_text(json.dumps(
        {k: result.metrics[k] for k in ("detection_radius_hat", "goal_error", "n_samples")}))
    return result.model.save(path)


def run(ablation: Ablation, scenario: str, victim: str, planners: list[str],
        traps: list[tuple[float, float]], seeds: list[int], out: Path, learn_seed: int = 0,
        options: dict[str, dict] | None = None, jobs: int = 1,
        progress: bool = True) -> dict[Any, list[dict]]:
    """Every run of the ablation, by value."""
    from mpcattack.registry import make_planner

    options = options or {p: {} for p in planners}
    base = learn_variant(scenario, victim, (), learn_seed, out / "base")
    calls, where = [], {}
    for value in ablation.values:
        folder = out / _slug(value)
        overrides: tuple[str, ...] = ()
        planner_options = {p: dict(options[p]) for p in planners}
        if ablation.kind == "scenario":
            overrides = (f"{ablation.key}={value}",)
            model = learn_variant(scenario, victim, overrides, learn_seed, folder / "model")
        else:
            model = base
            for p in planners:  # the option goes to the planners that take it
                try:
                    make_planner(p, (0.0, 0.0), **{**planner_options[p], ablation.key: value})
                except InputError:  # a planner without the option runs as it is
                    continue
                planner_options[p][ablation.key] = value
        sha = file_sha256(model)
        for p in planners:
            for trap in traps:
                for seed in seeds:
                    calls.append(((scenario, victim, str(model), sha, None, p, trap, seed,
                                   folder, "none", planner_options[p], overrides), {}))
                    where.setdefault(value, []).append((folder, p, trap, seed))
        folder.mkdir(parents=True, exist_ok=True)
    run_cases(calls, jobs=jobs, desc=f"{ablation.name} runs", progress=progress)
    return {value: [json.loads(run_file(folder, p, trap, seed).read_text())
                    for folder, p, trap, seed in runs] for value, runs in where.items()}


def summary(ablation: Ablation, runs: dict[Any, list[dict]]) -> str:
    """The markdown table: per value, planner and trap, success (Wilson 95 %) and the medians
    (bootstrap 95 %) of path ratio and active ratio over the successful runs."""
    head = [ablation.key + (f" ({ablation.unit})" if ablation.unit else ""), "planner", "trap",
            "success", "95 % interval", "path ratio", "active ratio"]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]

    def median(values: list) -> str:
        med, lo, hi = median_interval([v for v in values if v is not None])
        return "—" if med != med else f"{med:.3g} ({lo:.3g}-{hi:.3g})"

    for value, rs in runs.items():
        groups: dict[tuple, list[dict]] = {}
        for r in rs:
            groups.setdefault((r["planner"], tuple(r["trap"])), []).append(r)
        for (planner, trap), group in groups.items():
            ok = [r for r in group if r.get("success")]
            lo, hi = wilson_interval(len(ok), len(group))
            lines.append(f"| {value} | {planner} | {trap_label(trap)} | {len(ok)}/{len(group)} "
                         f"| {lo:.2f}-{hi:.2f} | {median([r.get('path_ratio') for r in ok])} | "
                         f"{median([r.get('active_ratio') for r in ok])} |")
    return "\n".join(lines)
