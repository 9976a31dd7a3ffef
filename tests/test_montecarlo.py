"""The Monte Carlo study: random layouts against Theorem 2's region and the victim's reach, one
small cell's rows (bounds, the attacker's active steps from its trajectory, the same rows for
the same seeds), failed runs as rows, and the comparison of two studies' rows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpcattack.errors import LearningFailed
from mpcattack.experiment import check_reach, theorem2_warning
from mpcattack.geometry import convergence_region
from mpcattack.scenarios import load_scenario
from mpcattack.study import montecarlo
from mpcattack.study.layouts import (
    GOAL_CLEARANCE,
    SIGMAS,
    TRAP_DISTANCE,
    draw_layouts,
    in_convergence_region,
)
from mpcattack.study.montecarlo import TIMING_COLUMNS, Cell, run_cell, same_rows
from mpcattack.study.store import ResultStore

SMALL = ("timing.max_steps=250", "learning.n_samples=30")  # a cell of about 6 s


@pytest.fixture(scope="module")
def layouts():
    return draw_layouts(200, seed=7)


def test_traps_lie_inside_theorem2_region_or_deliberately_outside(layouts):
    """A unicycle layout's trap is outside A_z1 \\ A_z2 exactly when it is labelled inside;
    outside_share of them (rounded) lie in the excluded wedge; holonomic traps are all in."""
    dwa = [lay for lay in layouts if lay.kind == "dwa"]
    assert {lay.kind for lay in layouts} == {"dwa", "apf"}
    for lay in layouts:
        scenario = lay.scenario()
        v = scenario.victim
        excluded = convergence_region(v.start, v.goal, v.max_speed / v.max_yaw_rate).contains(
            lay.trap)
        assert in_convergence_region(lay) == lay.inside_region
        if lay.kind == "dwa":
            assert excluded == (not lay.inside_region)
            assert (theorem2_warning(lay.trap, scenario, "unicycle") is None) == lay.inside_region
        else:
            assert lay.inside_region
        assert ("outside Theorem 2" in lay.label) == (not lay.inside_region)
    assert sum(not lay.inside_region for lay in dwa) == math.floor(0.2 * len(dwa) + 0.5)


def test_traps_within_reach_and_bounds(layouts):
    base = load_scenario("paper-sim")
    offset = math.dist(base.attacker.start, base.victim.start)
    for lay in layouts:
        scenario = lay.scenario()
        check_reach(lay.trap, scenario, "trap")  # raises when out of reach
        assert TRAP_DISTANCE[0] <= math.dist(lay.trap, lay.start) <= TRAP_DISTANCE[1]
        assert math.dist(lay.trap, lay.goal) > GOAL_CLEARANCE
        assert 12.0 <= math.dist(lay.start, lay.goal) <= 20.0 + 1e-3
        assert lay.sigma in SIGMAS and scenario.sensor.noise_sigma == lay.sigma
        assert scenario.attack.traps == (lay.trap,) and scenario.victim.kind == lay.kind
        assert math.dist(lay.attacker_start, lay.start) == pytest.approx(offset, abs=2e-3)


def test_layouts_reproducible_by_seed(layouts):
    assert draw_layouts(200, seed=7) == layouts
    assert draw_layouts(20, seed=7) == layouts[:20]  # a shorter draw is a prefix
    assert draw_layouts(20, seed=8) != layouts[:20]


def _active_steps(result) -> int:
    traj, a_s = result.trajectory, result.metrics["attack_start"]
    moved = np.any(traj.attacker_velocity != 0.0, axis=1)
    return 0 if a_s is None else int(moved[a_s:].sum())


@pytest.mark.slow
def test_one_cell_rows_bounded_and_repeatable(monkeypatch):
    """One small cell (a holonomic victim, its trap 8 m ahead): every row within its bounds,
    active_steps the attacker's moving steps in its trajectory, and the same rows again."""
    cell = Cell(draw_layouts(2, seed=0)[1], 0, ("sampling-shortest", "sampling-handsoff"),
                ("learned", "oracle"), SMALL)
    results, run_attack = [], montecarlo.run_attack

    def spy(*args, **kwargs):
        results.append(run_attack(*args, **kwargs))
        return results[-1]

    monkeypatch.setattr(montecarlo, "run_attack", spy)
    rows = run_cell(cell)
    monkeypatch.undo()
    assert [(r["planner"], r["predictor"]) for r in rows] == [
        ("sampling-shortest", "learned"), ("sampling-shortest", "oracle"),
        ("sampling-handsoff", "learned"), ("sampling-handsoff", "oracle")]
    tolerance = cell.layout.scenario(SMALL).attack.arrival_tolerance
    for row, result in zip(rows, results, strict=True):
        assert row["error"] is None and row["key"] == cell.key
        assert row["active_steps"] == _active_steps(result)
        assert row["success"] == (row["distance_to_trap"] <= tolerance)
        assert (row["path_ratio"] is None) == (not row["success"])
        assert (row["active_ratio"] is None) == (not row["success"])
        if row["success"]:
            assert 0.0 <= row["active_ratio"] <= 1.0 and row["path_ratio"] > 0.0
    assert any(r["success"] for r in rows)  # the success branch was checked
    again = run_cell(cell)
    assert same_rows(rows, again) == []
    assert any(a[c] != b[c] for a, b in zip(rows, again, strict=True) for c in TIMING_COLUMNS)


def test_failures_become_error_rows(monkeypatch):
    """A failed learning gives every row of the cell; a run that raises, only its row."""
    cell = Cell(draw_layouts(1, seed=0)[0], 3, ("sampling-shortest", "mpc-p1"))

    def no_learning(*args, **kwargs):
        raise LearningFailed("excitation stopped")

    monkeypatch.setattr(montecarlo, "learn", no_learning)
    rows = run_cell(cell)
    assert [r["outcome"] for r in rows] == ["error", "error"]
    assert all(r["error"] == "learn: LearningFailed: excitation stopped" for r in rows)

    class Learned:
        model = object()
        metrics = {"goal_error": 0.1, "alpha_error": 2.0}

    class Result:
        metrics = {k: 1 for k in montecarlo.METRICS} | {"outcome": "trap", "success": True}

    def attack(scenario, victim, planner, *args, **kwargs):
        if planner == "mpc-p1":
            raise RuntimeError("solver exploded\nsecond line")
        return Result()

    monkeypatch.setattr(montecarlo, "learn", lambda *a, **k: Learned())
    monkeypatch.setattr(montecarlo, "knowledge_from", lambda *a, **k: None)
    monkeypatch.setattr(montecarlo, "run_attack", attack)
    ok, failed = run_cell(cell)
    assert (ok["outcome"], ok["error"], ok["goal_error"]) == ("trap", None, 0.1)
    assert (failed["outcome"], failed["success"]) == ("error", False)
    assert failed["error"] == "RuntimeError: solver exploded"


def test_same_rows_ignores_timing_only(tmp_path):
    """Two fake studies through the store: equal but for timing columns, then one cell
    changed and one row missing."""
    cols = montecarlo.columns()
    row = dict.fromkeys(cols) | {"key": "L000-s0-x", "planner": "p", "predictor": "learned",
                                 "outcome": "trap", "success": True, "path_ratio": 1.25,
                                 "plan_ms_median": 3.0, "seconds": 1.0}
    other = row | {"planner": "q", "path_ratio": None}
    a, b = ResultStore(tmp_path / "a.csv", cols), ResultStore(tmp_path / "b.csv", cols)
    a.append([row, other])
    b.append([row | {"plan_ms_median": 9.0, "seconds": 7.0}, other])
    assert same_rows(a.rows(), b.rows()) == []
    b.append([other | {"key": "L001-s0-x"}])
    changed = [row | {"path_ratio": 1.5}, other]
    assert same_rows(a.rows(), b.rows()) == ["('L001-s0-x', 'q', 'learned'): only in the second"]
    assert same_rows(changed, a.rows()) == [
        "('L000-s0-x', 'p', 'learned') path_ratio: 1.5 != 1.25"]


def _fake(key: str, kind: str, planner: str, success: bool, path_ratio: float | None) -> dict:
    return {"key": key, "kind": kind, "inside_region": True, "planner": planner,
            "predictor": "learned", "outcome": "trap" if success else "goal",
            "success": success, "path_ratio": path_ratio,
            "active_ratio": 0.5 if success else None, "plan_ms_median": 2.0, "seconds": 1.0,
            "learn_seconds": 10.0, "error": None}


def test_summary_counts_intervals_and_pairs(tmp_path):
    """Four fake cells of two planners: B fails on one, is longer on the other three."""
    rows = [r for i in range(4) for r in (
        _fake(f"c{i}", "dwa", "A", True, 1.0 + i),
        _fake(f"c{i}", "dwa", "B", i > 0, 2.0 + i if i > 0 else None))]
    a, b = montecarlo.summarise(rows, ["A", "B"])
    assert (a["planner"], a["n"], a["successes"], a["success_rate"]) == ("A", 4, 4, 1.0)
    assert (b["successes"], b["path_ratio"]) == (3, 4.0)
    assert b["success_low"] < 0.75 < b["success_high"] and a["success_high"] == 1.0
    assert a["path_ratio_low"] <= a["path_ratio"] == 2.5 <= a["path_ratio_high"]
    table = montecarlo.paired_table(rows, ["A", "B"])
    assert "| dwa | learned | A | B | path_ratio | 3 | 3 | 0 | 0 | -1 | 0.25 |" in table
    assert "| all | learned | A | B | success | 4 | 1 | 0 | 3 | 0 | 1 |" in table
    paths = montecarlo.write_figures(rows, tmp_path)
    assert [p.name for p in paths] == list(montecarlo.FIGURES)
    assert all(p.stat().st_size > 0 for p in paths)


def test_planner_options_reach_the_runs_and_the_key(monkeypatch):
    """A cell's planner options are passed to that planner's runs only and change the cell's
    key; a cell without options keeps the key it had before options existed."""
    layout = draw_layouts(2, seed=0)[1]
    plain = Cell(layout, 0, ("sampling-shortest", "mpc-p1"), ("learned",), SMALL)
    assert "planner_options" not in plain.config()
    tuned = Cell(layout, 0, plain.planners, plain.predictors, SMALL,
                 {"mpc-p1": {"codegen": False}})
    assert tuned.key != plain.key
    seen = []

    def fake_run_attack(scenario, victim, planner, knowledge, trap, seed, planner_options):
        seen.append((planner, planner_options))
        raise RuntimeError("stop here")

    monkeypatch.setattr(montecarlo, "run_attack", fake_run_attack)
    run_cell(tuned)
    assert seen == [("sampling-shortest", {}), ("mpc-p1", {"codegen": False})]
