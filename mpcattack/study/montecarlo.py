"""Monte Carlo planner comparison: cells of f^ learned once per (layout, learning seed), then
every planner attacking with it (and, if asked, with the true victim as its predictor) on the
cell's trap; the summary of their rows with its uncertainty, paired tests and figures.

A cell's rows are deterministic for its seeds but for TIMING_COLUMNS (wall-clock times).
``studies/monte_carlo.py`` is the command line.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mpcattack import progress
from mpcattack.experiment import knowledge_from, run_attack
from mpcattack.learning.runner import learn
from mpcattack.registry import make_victim
from mpcattack.study.execution import Task
from mpcattack.study.layouts import Layout
from mpcattack.study.stats import ecdf, median_interval, paired_comparison, wilson_interval
from mpcattack.study.store import VERSION_PREFIX, config_hash, package_versions, version_cells
from mpcattack.study.tables import error_message as _message
from mpcattack.study.tables import fmt as _fmt
from mpcattack.study.tables import interval as _interval
from mpcattack.study.tables import markdown_table as _table

PREDICTORS = ("learned", "oracle")  # f^, or a copy of the true victim (--predictor true)
TIMING_COLUMNS = ("plan_ms_median", "plan_ms_p95", "learn_seconds", "seconds")  # ms, s
METRICS = ("outcome", "success", "horizon", "path_length", "ideal_path", "path_ratio",
           "active_steps", "active_ratio", "plan_ms_median", "plan_ms_p95",
           "distance_to_trap", "solver_failures")  # as metrics.attack_metrics names them
CELL_COLUMNS = ("key", "config_hash", "layout", "kind", "label", "inside_region", "start_x",
                "start_y", "heading_deg", "goal_x", "goal_y", "trap_x", "trap_y", "sigma",
                "learn_seed", "attack_seed", "goal_error", "alpha_error_deg", "learn_seconds")
COLUMNS = (*CELL_COLUMNS, "planner", "predictor", *METRICS, "seconds", "error")
MEDIANS = ("path_ratio", "active_ratio", "plan_ms_median")  # summarised with intervals
FIGURES = ("ecdf-path-ratio.png", "box-active-ratio.png")


@dataclass(frozen=True)
class Cell:
    """One layout learned with ``learn_seed`` and attacked by each of ``planners`` with each
    of ``predictors`` (PREDICTORS); ``overrides``: further scenario ``KEY=VALUE`` changes;
    ``options``: each planner's options (``make_planner`` keywords), by planner name."""

    layout: Layout
    learn_seed: int
    planners: tuple[str, ...]
    predictors: tuple[str, ...] = ("learned",)
    overrides: tuple[str, ...] = ()
    options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    @property
    def attack_seed(self) -> int:
        """The seed of every attack run of the cell (so its planners meet the same noise)."""
        state = np.random.SeedSequence([self.layout.index, self.learn_seed]).generate_state(1)
        return int(state[0] & 0x7FFFFFFF)

    def config(self) -> dict[str, Any]:
        """Everything the cell's rows depend on (hashed into its key and config_hash)."""
        config = {"layout": asdict(self.layout), "learn_seed": self.learn_seed,
                  "planners": list(self.planners), "predictors": list(self.predictors),
                  "overrides": list(self.overrides)}
        options = {p: dict(o) for p, o in self.options.items() if o}
        return {**config, "planner_options": options} if options else config

    @property
    def key(self) -> str:
        """The cell's store key: its layout, seed and the hash of its whole configuration."""
        return f"L{self.layout.index:03d}-s{self.learn_seed}-{config_hash(self.config())[:10]}"


@dataclass(frozen=True)
class Study:
    """Every layout learned with every seed of ``learn_seeds``: one Cell each."""

    layouts: tuple[Layout, ...]
    learn_seeds: tuple[int, ...]
    planners: tuple[str, ...]
    predictors: tuple[str, ...] = ("learned",)
    overrides: tuple[str, ...] = ()
    options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    def tasks(self) -> list[Task]:
        """One task per cell, keyed by the cell's key, its payload the Cell (for run_cell)."""
        cells = (Cell(layout, seed, self.planners, self.predictors, self.overrides,
                      self.options) for layout in self.layouts for seed in self.learn_seeds)
        return [Task(cell.key, cell) for cell in cells]


def columns() -> list[str]:
    """Every column of a row: COLUMNS and a version column per package_versions() entry."""
    return [*COLUMNS, *(VERSION_PREFIX + name for name in package_versions())]


def run_cell(cell: Cell) -> list[dict]:
    """The cell's rows, one per planner x predictor (``columns()``); an exception of the
    learning or of one run is that row's ``outcome`` "error" with its ``error`` message.
    Progress bars of the runs are turned off (``progress.enable(False)``)."""
    progress.enable(False)
    layout = cell.layout
    scenario = layout.scenario(cell.overrides)
    base: dict[str, Any] = {
        "key": cell.key, "config_hash": config_hash(cell.config()), "layout": layout.index,
        "kind": layout.kind, "label": layout.label, "inside_region": layout.inside_region,
        "start_x": layout.start[0], "start_y": layout.start[1],
        "heading_deg": layout.heading_deg, "goal_x": layout.goal[0], "goal_y": layout.goal[1],
        "trap_x": layout.trap[0], "trap_y": layout.trap[1], "sigma": layout.sigma,
        "learn_seed": cell.learn_seed, "attack_seed": cell.attack_seed,
        **version_cells()}
    tic = time.perf_counter()
    model, failure = None, None
    try:
        result = learn(scenario, make_victim(layout.kind), seed=cell.learn_seed,
                       progress=False, score=False)
        model = result.model
        base.update(goal_error=result.metrics["goal_error"],
                    alpha_error_deg=result.metrics["alpha_error"])
    except Exception as exc:  # the cell's rows report it
        failure = "learn: " + _message(exc)
    base["learn_seconds"] = time.perf_counter() - tic
    rows = []
    for planner in cell.planners:
        for predictor in cell.predictors:
            row = {**dict.fromkeys(COLUMNS), **base, "planner": planner,
                   "predictor": predictor, "outcome": "error", "success": False,
                   "error": failure}
            tic = time.perf_counter()
            if model is not None:
                try:
                    knowledge = (knowledge_from(model) if predictor == "learned" else
                                 knowledge_from(model, scenario, oracle=True,
                                                victim=make_victim(layout.kind)))
                    metrics = run_attack(scenario, make_victim(layout.kind), planner,
                                         knowledge, layout.trap, seed=cell.attack_seed,
                                         planner_options=dict(cell.options.get(planner, {}))
                                         ).metrics
                    row.update({k: metrics[k] for k in METRICS})
                except Exception as exc:  # one failed run must not cost the cell's others
                    row["error"] = _message(exc)
            row["seconds"] = time.perf_counter() - tic
            rows.append(row)
    return rows


def same_rows(a: Sequence[Mapping], b: Sequence[Mapping],
              ignore: Sequence[str] = TIMING_COLUMNS) -> list[str]:
    """The differences between two studies' rows, matched by (key, planner, predictor), in
    every column but ``ignore``; empty when they agree. Floats compare exactly (NaN = NaN)."""

    def index(rows: Sequence[Mapping]) -> dict[tuple, Mapping]:
        return {(r["key"], r["planner"], r["predictor"]): r for r in rows}

    ia, ib = index(a), index(b)
    out = [f"{k}: only in the first" for k in sorted(ia.keys() - ib.keys())]
    out += [f"{k}: only in the second" for k in sorted(ib.keys() - ia.keys())]
    for k in sorted(ia.keys() & ib.keys()):
        ra, rb = ia[k], ib[k]
        for col in sorted((ra.keys() | rb.keys()) - set(ignore)):
            va, vb = ra.get(col), rb.get(col)
            if va != vb and not (isinstance(va, float) and isinstance(vb, float)
                                 and np.isnan(va) and np.isnan(vb)):
                out.append(f"{k} {col}: {va!r} != {vb!r}")
    return out


# ---- summary ---------------------------------------------------------------------------------
def _region(row: Mapping) -> str:
    return "inside" if row["inside_region"] else "outside"


def _variant(row: Mapping) -> str:
    return row["planner"] + (" (oracle)" if row["predictor"] == "oracle" else "")


def summarise(rows: Sequence[Mapping], planners: Sequence[str]) -> list[dict]:
    """Per (victim, Theorem 2 region, planner, predictor), planners in the order given: n,
    successes, errors, the success rate with its Wilson 95 % interval (``success_low``,
    ``success_high``), MEDIANS with bootstrap 95 % intervals (``<name>_low``, ``<name>_high``;
    path and active ratio exist for successful runs only) and the median run wall time (s)."""
    groups: dict[tuple, list[Mapping]] = {}
    for r in rows:
        groups.setdefault((r["kind"], _region(r), r["planner"], r["predictor"]), []).append(r)
    out = []
    for (kind, region, planner, predictor), runs in sorted(
            groups.items(), key=lambda g: (g[0][0], g[0][1], planners.index(g[0][2]),
                                           g[0][3])):
        ok = sum(bool(r["success"]) for r in runs)
        low, high = wilson_interval(ok, len(runs))
        s = {"victim": kind, "region": region, "planner": planner, "predictor": predictor,
             "n": len(runs), "successes": ok,
             "errors": sum(r["outcome"] == "error" for r in runs),
             "success_rate": ok / len(runs), "success_low": low, "success_high": high}
        for col in MEDIANS:
            m, lo, hi = median_interval([r[col] for r in runs])
            s.update({col: m, f"{col}_low": lo, f"{col}_high": hi})
        s["run_seconds"] = median_interval([r["seconds"] for r in runs])[0]
        out.append(s)
    return out


def summary_table(summary: Sequence[Mapping]) -> str:
    """The markdown table of :func:`summarise`'s rows."""
    return _table(
        ["victim", "region", "planner", "predictor", "n", "success", "success rate [95 %]",
         "path ratio [95 %]", "active ratio [95 %]", "plan ms [95 %]", "errors", "run s"],
        [[s["victim"], s["region"], s["planner"], s["predictor"], str(s["n"]),
          str(s["successes"]),
          f"{s['success_rate']:.2f} [{s['success_low']:.2f}, {s['success_high']:.2f}]",
          *(_interval(s[c], s[f"{c}_low"], s[f"{c}_high"]) for c in MEDIANS),
          str(s["errors"]), _fmt(s["run_seconds"])] for s in summary])


def paired_table(rows: Sequence[Mapping], planners: Sequence[str]) -> str:
    """Every two planners with the same predictor on the same cells, per victim and over all:
    path ratio (lower is better; the cells where both succeeded) and success (higher is
    better), with paired_comparison's counts, median A - B and two-sided p values."""
    by = {(r["key"], r["planner"], r["predictor"]): r for r in rows}
    cells = sorted({(r["key"], r["kind"]) for r in rows})
    kinds = sorted({kind for _, kind in cells})
    lines = []
    for kind, predictor, (a, b) in itertools.product(
            [*kinds, "all"], sorted({r["predictor"] for r in rows}),
            itertools.combinations(planners, 2)):
        keys = [k for k, kk in cells if kind in ("all", kk)
                and (k, a, predictor) in by and (k, b, predictor) in by]
        for metric, lower in (("path_ratio", True), ("success", False)) if keys else ():
            va, vb = ([None if by[k, p, predictor][metric] is None
                       else float(by[k, p, predictor][metric]) for k in keys] for p in (a, b))
            c = paired_comparison(va, vb, lower)
            lines.append([kind, predictor, a, b, metric, str(c.n), str(c.a_better),
                          str(c.b_better), str(c.ties), _fmt(c.median_difference),
                          _fmt(c.sign_p), _fmt(c.wilcoxon_p)])
    return _table(["victim", "predictor", "A", "B", "metric", "pairs", "A better", "B better",
                   "ties", "median A − B", "sign p", "Wilcoxon p"], lines)


def write_figures(rows: Sequence[Mapping], out: Path) -> list[Path]:
    """FIGURES in ``out``: the ECDF of the path ratio per planner and predictor (over all its
    runs, so a curve ends at its success rate) and boxes of the active ratio (successful
    runs), one panel per victim."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = sorted({r["kind"] for r in rows})
    names = sorted({_variant(r) for r in rows})
    paths = [out / name for name in FIGURES]
    for path, ecdf_figure in zip(paths, (True, False), strict=True):
        fig, axes = plt.subplots(1, len(kinds), figsize=(5.5 * len(kinds), 4), squeeze=False)
        for ax, kind in zip(axes[0], kinds, strict=True):
            runs = {name: [r for r in rows if r["kind"] == kind and _variant(r) == name]
                    for name in names}
            if ecdf_figure:
                for name, group in runs.items():
                    x, f = ecdf([r["path_ratio"] for r in group])
                    if len(x):
                        ax.step(x, f * len(x) / len(group), where="post", label=name)
                ax.set(xscale="log", xlabel="path ratio C_s / d_te", ylabel="share of runs",
                       title=f"{kind} victim", ylim=(0, 1))
                if ax.lines:
                    ax.legend(fontsize=8)
            else:
                ax.boxplot([[r["active_ratio"] for r in group if r["active_ratio"] is not None]
                            for group in runs.values()])
                ax.set_xticks(range(1, len(names) + 1), names, rotation=20, fontsize=8)
                ax.set(ylabel="active ratio ||u_a||_0 / H", ylim=(0, 1.05),
                       title=f"{kind} victim (successful runs)")
            ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return paths


def report(rows: Sequence[Mapping], study: Study, summary: Sequence[Mapping],
           made_by: str, figures: Sequence[Path]) -> str:
    """The markdown page: ``made_by`` (how and where it was made), the study, the summary
    table, the paired comparisons, the figures and the runs that raised."""
    cells = {r["key"] for r in rows}
    outside = sum(not layout.inside_region for layout in study.layouts)
    kinds = sorted({layout.kind for layout in study.layouts})
    bases = sorted({layout.base for layout in study.layouts})
    errors = [r for r in rows if r["outcome"] == "error"]
    versions = ", ".join(f"{k} {v}" for k, v in package_versions().items())
    learn = median_interval([r["learn_seconds"] for r in rows])[0]
    parts = [
        "# Monte Carlo planner comparison", "", made_by, "",
        f"{len(study.layouts)} random layouts of {', '.join(bases)} (victims "
        f"{', '.join(kinds)}; {outside} DWA traps deliberately outside Theorem 2's region) x "
        f"learning seeds {', '.join(map(str, study.learn_seeds))} = {len(cells)} cells, "
        f"{len(rows)} runs" + (f"; scenario changes {', '.join(study.overrides)}"
                               if study.overrides else "")
        + "".join(f"; {p} with " + ", ".join(f"{k}={v!r}" for k, v in o.items())
                  for p, o in study.options.items() if o)
        + ". In each cell f^ is learned once (Algorithm 1, unscored; median "
        f"{_fmt(learn)} s), then every planner attacks the cell's trap with it, all with the "
        f"cell's seed. {versions}.", "",
        "Success rate with its Wilson 95 % interval; medians with percentile-bootstrap 95 % "
        "intervals: path ratio C_s / d_te and active ratio over the successful runs (a failed "
        "run has neither), plan ms (each run's median plan time) over the runs that planned; "
        "'run s' is the median wall time of one attack run. Region: the trap inside or outside "
        "Theorem 2's convergence region (a holonomic victim's is the whole plane).", "",
        summary_table(summary), "", "## Paired comparisons", "",
        "Two planners on the same cells: path ratio over the cells where both succeeded "
        "(lower is better), success over all common cells (higher is better); two-sided "
        "sign test and Wilcoxon signed-rank test, ties dropped.", "",
        paired_table(rows, study.planners), "",
        "Figures, in the study's folder beside runs.csv: " + ", ".join(f"`{p}`" for p in figures)
        + ": the path-ratio ECDF per planner, the active-ratio boxes.", ""]
    if errors:
        parts += [f"{len(errors)} runs raised:",
                  *(f"- {r['key']} {_variant(r)}: {r['error']}" for r in errors), ""]
    return "\n".join(parts)
