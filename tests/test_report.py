"""``table.md`` (``mpcattack.report``): units from the scenario in the column headers, values
rounded, the planner and the options it was given stated, "—" for what is not defined."""

from __future__ import annotations

import re

import pytest
from cli_checks import table_row

from mpcattack.report import attack_table, cell, header
from mpcattack.scenarios import load_scenario

# the metrics of a successful run as ``mpcattack attack`` returns them (lab preset: pixels)
METRICS = {
    "success": True, "attack_start": 490, "horizon": 1164, "path_length": 1366.4213562373095,
    "ideal_path": 1130.0000000000002, "path_ratio": 1.2092224391480614, "active_steps": 507,
    "active_ratio": 0.43556701030927836, "attacker_travel": 2103.3333333333335,
    "active_ratio_floor": 0.30116959064327486, "distance_to_trap": 143.81966011250105,
    "min_distance": 250.12345678901234, "eta_violations": 0, "eta_clips": 2, "collisions": 0,
    "plan_ms_median": 0.19553650054149330, "plan_ms_p95": float("nan"), "solver_failures": 0,
    "entry_point": [2121.3203435596424, 1590.9902576697318], "entry_case": "A1",
    "outcome": "trap", "steps": 1654,
    "theorem4": {"r_min": 80.5, "r_max": 300.25, "lower": 1.5, "upper": 9.75, "excess": 236.42,
                 "within_upper": False},
    "planner": "mpc-p2", "victim": "apf", "trap": [1900.0, 2200.0], "seed": 3, "oracle": False,
    "entry_rule": "r_d", "start_lead": 3.0, "reentries": 1, "turn_radius": None,
    "scenario_overrides": ["victim.obstacle_memory=1.0"],
    "planner_options": {"lead": 3.0, "horizon": 20, "solver_options": {"max_iter": 5}},
    "model": "runs/lab/model.npz", "trajectory": "runs/lab/trajectory.npz",
    "figure": "runs/lab/attack.png",
}


def test_cells_are_rounded():
    assert cell(1.2092224391480614) == "1.209"
    assert cell(0.19553650054149330) == "0.1955"
    assert cell(1366.4213562373095) == "1366"
    assert cell(143.81966011250105) == "143.8"
    assert cell(1164) == "1164"
    assert cell(None) == cell(float("nan")) == cell(float("inf")) == "—"
    assert cell(True) == "yes" and cell(False) == "no"
    assert cell([2121.3203435596424, 1590.9902576697318]) == "(2121, 1591)"
    assert cell("a|b") == "a\\|b"


def test_headers_carry_the_scenario_unit():
    assert header("path_length", "px") == "path_length [px]"
    assert header("horizon", "px") == "horizon [steps]"
    assert header("plan_ms_p95", "m") == "plan_ms_p95 [ms]"
    assert header("path_ratio", "m") == "path_ratio"  # dimensionless


def test_table_of_a_successful_run():
    table = attack_table(METRICS, load_scenario("paper-lab-shortest"))
    lines = table.splitlines()
    assert lines[0] == "# paper-lab-shortest: mpc-p2 vs apf, trap (1900, 2200) px"
    assert ('- planner: mpc-p2; options: lead = 3.0, horizon = 20, '
            'solver_options = {"max_iter": 5}') in lines
    assert ("- victim: apf; seed 3; scenario paper-lab-shortest with "
            "victim.obstacle_memory=1.0") in lines
    assert "- model: `runs/lab/model.npz`" in lines
    assert "Reached the trap: the victim ended 143.8 px from it." in lines
    result = table_row(table, "outcome")
    assert result == {"outcome": "trap", "success": "yes", "distance_to_trap [px]": "143.8",
                      "path_length [px]": "1366", "ideal_path [px]": "1130",
                      "path_ratio": "1.209", "horizon [steps]": "1164", "steps": "1654"}
    attacker = table_row(table, "attack_start [step]")
    assert attacker["active_ratio"] == "0.4356" and attacker["attacker_travel [px]"] == "2103"
    assert attacker["min_distance [px]"] == "250.1"
    planning = table_row(table, "plan_ms_median [ms]")
    assert planning["plan_ms_p95 [ms]"] == "—" and planning["entry_point [px]"] == "(2121, 1591)"
    assert planning["start_lead [px]"] == "3"
    checks = table_row(table, "turn_radius [px]")
    assert checks["theorem4.excess [px]"] == "236.4" and checks["theorem4.within_upper"] == "no"
    assert checks["turn_radius [px]"] == "—"
    # every metric is in a table once; what the heading states is not repeated
    headers = [re.sub(r" \[[a-z]+\]$", "", c.strip())
               for i, line in enumerate(lines[:-1]) if lines[i + 1].startswith("| --- |")
               for c in line.strip("|").split("|")]
    for key in METRICS:
        columns = [k for k in headers if k.split(".")[0] == key]
        if key in ("planner", "planner_options", "victim", "trap", "seed", "oracle",
                   "scenario_overrides", "model", "trajectory", "figure"):
            assert columns == [], key
        else:
            assert len(columns) == (6 if key == "theorem4" else 1), key
    assert not re.search(r"\d\.\d{5,}", table)


@pytest.mark.parametrize("options", [{}, None])
def test_table_says_when_no_option_was_given(options):
    metrics = {**METRICS, "planner_options": options}
    table = attack_table(metrics, load_scenario("paper-sim"))
    assert "- planner: mpc-p2; options: none given (the planner's defaults)" in table
    assert "| path_length [m] |" in table
