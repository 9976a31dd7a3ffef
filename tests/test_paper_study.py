"""The paper reproduction's table, from hand-made runs: what each row counts and summarises."""

from __future__ import annotations

import math

import pytest

from mpcattack.study import paper
from mpcattack.study.paper_numbers import PAPER_LAB_LEARNING


def _run(seed, success, horizon=None, active_ratio=None, path_length=None, outcome=None,
         **more):
    return {"seed": seed, "success": success, "horizon": horizon, "active_ratio": active_ratio,
            "path_length": path_length, "outcome": outcome or ("trap" if success else "goal"),
            **more}


def _case(key):
    return next(c for c in paper.CASES if c.key == key)


def _by_metric(table, case_label):
    return {r.metric: r for r in table if r.case == case_label}


def test_every_paper_row_has_a_case():
    """The paper's attack rows (Sections V and VI) are each one case of the reproduction."""
    from mpcattack.study.paper_numbers import PAPER

    covered = {(c.recipe.scenario, c.recipe.victim, c.planner, c.trap) for c in paper.CASES
               if not c.beyond}
    assert covered == set(PAPER)
    for case in paper.CASES:  # every metric the paper gives for a case is reported
        assert set(case.paper) <= set(case.metrics)


def test_success_and_medians_over_the_successful_runs():
    case = _case("sim-dwa-alg2-5_12")
    runs = {c.key: [] for c in paper.CASES}
    runs[case.key] = [_run(0, True, 80, path_length=5.0), _run(1, True, 90, path_length=6.0),
                      _run(2, True, 100, path_length=7.0), _run(3, False, None),
                      _run(4, False, None, outcome="timeout")]
    rows = _by_metric(paper.rows(runs, [], []), case.label)
    success = rows["success"]
    assert (success.ours, success.n) == ("3/5", 5)
    # Wilson's interval for 3 of 5 by its closed form
    z, p, n = 1.959963984540054, 0.6, 5
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    assert success.interval == f"{centre - half:.2f}-{centre + half:.2f}"
    assert success.note == "failed: goal 1, timeout 1"
    assert rows["horizon"].ours == "90" and rows["horizon"].n == 3  # failed runs not counted
    assert rows["horizon"].paper == "89"
    assert rows["path_length"].ours == "6" and rows["path_length"].paper == "5.52"
    lo, hi = (float(x) for x in rows["horizon"].interval.split("-"))
    assert 80 <= lo <= 90 <= hi <= 100


def test_beyond_rows_name_the_paper_algorithm_they_stand_beside():
    case = _case("sim-dwa-mpcp2-5_12")
    runs = {c.key: [] for c in paper.CASES}
    runs[case.key] = [_run(0, True, 100, 0.3, 6.0, active_steps=30)]
    rows = _by_metric(paper.rows(runs, [], []), case.label + " (beyond the paper)")
    assert rows["active_steps"].paper == "20 (Alg. 3)"
    assert rows["active_steps"].ours == "30"
    assert "learn + refine" in rows["active_steps"].how


def test_theorem5_counts_the_seeds_where_both_succeeded():
    a, b = _case("sim-dwa-alg2-5_12"), _case("sim-dwa-alg3-5_12")
    runs = {c.key: [] for c in paper.CASES}
    runs[a.key] = [_run(0, True, 100), _run(1, True, 100), _run(2, True, 100), _run(3, False)]
    runs[b.key] = [_run(0, True, 150, 0.2),  # both hold
                   _run(1, True, 250, 0.4),  # H2 > 2 H1
                   _run(2, True, 180, 0.6),  # ratio > 0.5
                   _run(3, True, 120, 0.1)]  # left out: Alg. 2 failed
    table = paper.rows(runs, [], [])
    t5 = {r.metric: r for r in table if r.case.startswith("Theorem 5, sim-dwa, sampling-shortest")
          and "(5,12)" in r.case}
    assert t5["H2 <= 2 H1"].ours == "2/3" and t5["H2 <= 2 H1"].n == 3
    assert t5["active ratio <= 0.5"].ours == "2/3"


def test_learning_rows_beside_the_paper():
    learning = [{"detection_radius_hat": 650.0 + 10 * k, "detection_radius_error": 50.0 + 10 * k,
                 "goal_error": 20.0, "mda": 0.7, "rmse_position": 3.0} for k in range(5)]
    rows = _by_metric(paper.rows({c.key: [] for c in paper.CASES}, learning, list(range(5))),
                      "lab learning")
    assert rows["detection_radius_hat"].ours == "670" and rows["detection_radius_hat"].n == 5
    assert rows["detection_radius_hat"].paper == f"{PAPER_LAB_LEARNING['detection_radius_hat']:.0f}"
    assert rows["mda"].ours == "0.7" and rows["mda"].interval == "0.7-0.7"


def test_embed_replaces_only_the_block():
    text = f"intro\n{paper.BEGIN}\nold\n{paper.END}\nrest\n"
    assert paper.embed(text, "| a |") == f"intro\n{paper.BEGIN}\n| a |\n{paper.END}\nrest\n"
    with pytest.raises(ValueError, match="paper-table"):
        paper.embed("no block", "| a |")
