"""The changing-victim study (mpcattack.study.changing_victim): its cells and runs, the summary's
numbers against hand computation on made-up rows (Wilson's closed form, medians, alarm delays,
false alarms, the paired on/off counts and the sign test's binomial), a resumed study that
runs only what is missing, and two short real runs whose rows carry the monitor's counters."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mpcattack.scenarios import load_scenario
from mpcattack.study import changing_victim as cv
from mpcattack.study.execution import run_tasks
from mpcattack.study.store import ResultStore
from mpcattack.victims import make_victim
from mpcattack.world.simulator import Simulator

Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile
TRAP = (5.0, 12.0)


def wilson(k: int, n: int) -> tuple[float, float]:
    p = k / n
    centre = (p + Z95**2 / (2 * n)) / (1 + Z95**2 / n)
    half = Z95 / (1 + Z95**2 / n) * math.sqrt(p * (1 - p) / n + Z95**2 / (4 * n * n))
    return centre - half, centre + half


def study(**kw) -> cv.Study:
    base = {"model": "m.npz", "model_sha256": "ab" * 32,
            "planners": ("sampling-shortest", "mpc-p1"), "traps": (TRAP,), "seeds": (0, 1, 2),
            "options": {"mpc-p1": {"codegen": False}}, "only": {"mpc-p1": ("goal", "speed")}}
    return cv.Study(**{**base, **kw})


# ---- cells and runs ----------------------------------------------------------------------
def test_the_cells_and_their_runs():
    s = study()
    assert s.cells() == [
        ("sampling-shortest", TRAP, c, d) for c in ("none", "goal", "speed") for d in ("off", "on")
    ] + [("mpc-p1", TRAP, c, d) for c in ("goal", "speed") for d in ("off", "on")]
    tasks = s.tasks()
    assert len(tasks) == (3 + 2) * 2 * 3 == len({t.key for t in tasks})
    goal_on = next(t.payload for t in tasks if t.payload.planner == "mpc-p1"
                   and t.payload.change == "goal" and t.payload.detection == "on")
    assert goal_on.overrides() == ("victim.change_time=8.0", "victim.changed_goal=[14.0, 8.0]",
                                   "attack.detect_mismatch=true")
    assert goal_on.options == {"codegen": False}
    assert all(t.payload.options == {} for t in tasks if t.payload.planner == "sampling-shortest")
    # on and off of a seed differ in the monitor's override only; the key follows the config
    off = replace(goal_on, detection="off")
    assert off.config() == {**goal_on.config(), "overrides": list(cv.CHANGES["goal"])}
    assert off.key != goal_on.key
    assert replace(goal_on, model="elsewhere.npz").key == goal_on.key  # the file, by its hash
    assert replace(goal_on, model_sha256="cd" * 32).key != goal_on.key
    assert replace(goal_on, options={"codegen": True}).key != goal_on.key
    with pytest.raises(ValueError, match="unknown 'wind'"):
        study(changes=("none", "wind"))


@pytest.mark.parametrize("change", ["goal", "speed"])
def test_each_change_applies_at_8_s_on_paper_sim(change):
    sc = load_scenario("paper-sim", cv.CHANGES[change])
    assert Simulator(sc, make_victim("dwa")).change_step() == 80  # 8.0 s / T = 0.1 s
    assert Simulator(load_scenario("paper-sim"), make_victim("dwa")).change_step() is None
    assert sc.victim.change.time == cv.CHANGE_TIME


# ---- the summary ----------------------------------------------------------------------------
def row(planner, change, detection, seed, success, path_ratio=None, alarms=None,
        alarm_step=None, goal=None, speed=None, distance=0.2, attack_start=150,
        outcome=None) -> dict:
    return {"key": f"{planner}-{change}-{detection}-{seed}", "planner": planner,
            "trap_x": TRAP[0], "trap_y": TRAP[1], "change": change, "detection": detection,
            "seed": seed, "success": success, "path_ratio": path_ratio,
            "outcome": outcome or ("trap" if success else "goal"),
            "distance_to_trap": distance if success else 5.0 + seed,
            "change_step": None if change == "none" else 80, "attack_start": attack_start,
            "mismatch_alarms": alarms, "mismatch_alarm_step": alarm_step,
            "goal_reestimates": goal, "speed_reestimates": speed, "seconds": 2.0 + seed,
            "code_sha256": "c0de"}


# goal change, 10 seeds: with the monitor 7 successes (path ratios 1.1-1.7), alarms at steps
# 110, 120, ... after the change at 80 except seed 9's at 50 (a false alarm); without it 3
ON_SUCCESS = [True, True, True, True, True, True, True, False, False, False]
OFF_SUCCESS = [True, False, True, False, True, False, False, False, False, False]


def made_up_rows() -> list[dict]:
    rows = []
    for s in range(10):
        step = 50 if s == 9 else 110 + 10 * s
        rows.append(row("sampling-shortest", "goal", "on", s, ON_SUCCESS[s],
                        1.1 + 0.1 * s if ON_SUCCESS[s] else None, alarms=1 + (s == 0),
                        alarm_step=step, goal=1, speed=0))
        rows.append(row("sampling-shortest", "goal", "off", s, OFF_SUCCESS[s],
                        1.3 if OFF_SUCCESS[s] else None))
    for s in range(4):  # the control: alarms in seeds 1 and 3 (three in all), one re-estimate
        rows.append(row("sampling-shortest", "none", "on", s, True, 1.2,
                        alarms={1: 1, 3: 2}.get(s, 0), alarm_step={1: 200, 3: 300}.get(s),
                        goal=int(s == 3), speed=0))
    return rows


def test_summary_against_hand_computation():
    s = study(planners=("sampling-shortest",), seeds=tuple(range(10)), only={}, options={})
    by = {(x["change"], x["detection"]): x for x in cv.summarise(made_up_rows(), s)}
    assert list(by) == [("none", "on"), ("goal", "off"), ("goal", "on")]  # cells with rows
    on = by["goal", "on"]
    assert (on["n"], on["successes"], on["errors"]) == (10, 7, 0)
    assert (on["success_low"], on["success_high"]) == pytest.approx(wilson(7, 10), abs=1e-12)
    assert on["path_ratio"] == pytest.approx(1.4)  # median of 1.1 ... 1.7
    assert on["path_ratio_low"] <= 1.4 <= on["path_ratio_high"]
    assert on["failed_distance"] == 13.0  # 5 + seed over seeds 7, 8, 9
    assert (on["alarmed_runs"], on["false_alarm_runs"], on["alarms"]) == (10, 1, 11)
    # delays (110 + 10 s - 80) * 0.1 s for seeds 0-8: 3.0 ... 11.0, median 7.0
    assert on["alarm_delay"] == pytest.approx(7.0)
    assert on["goal_reestimate_runs"] == 10 and on["speed_reestimate_runs"] == 0
    assert on["attack_after_change"] == 10 and on["run_seconds"] == pytest.approx(6.5)
    off = by["goal", "off"]
    assert (off["successes"], off["alarmed_runs"], off["goal_reestimate_runs"]) == (3, None, None)
    assert (off["success_low"], off["success_high"]) == pytest.approx(wilson(3, 10), abs=1e-12)
    assert off["path_ratio"] == off["path_ratio_low"] == off["path_ratio_high"] == 1.3
    assert math.isnan(off["alarm_delay"])
    none = by["none", "on"]
    assert (none["false_alarm_runs"], none["alarms"], none["goal_reestimate_runs"]) == (2, 3, 1)
    assert none["attack_after_change"] is None

    table = cv.summary_table(cv.summarise(made_up_rows(), s)).splitlines()
    cells = [c.strip() for c in table[4].strip("|").split("|")]  # goal, on
    low, high = wilson(7, 10)
    assert cells[:7] == ["sampling-shortest", "(5, 12)", "goal", "on", "10", "7",
                         f"0.70 [{low:.2f}, {high:.2f}]"]
    assert cells[7].startswith("1.4 [") and cells[9:12] == ["10/10", "1/10", "7"]

    alarms = cv.false_alarm_table(cv.summarise(made_up_rows(), s)).splitlines()
    none_line = [c.strip() for c in alarms[2].strip("|").split("|")]
    low, high = wilson(2, 4)
    assert none_line == ["sampling-shortest", "(5, 12)", "none", "2/4",
                         f"0.50 [{low:.2f}, {high:.2f}]", "3", "1/4", "0/4"]


def test_paired_on_off_against_hand_counts():
    s = study(planners=("sampling-shortest",), seeds=tuple(range(10)), only={}, options={})
    pairs = {(p["change"], p["metric"]): p for p in cv.paired(made_up_rows(), s)}
    assert set(pairs) == {("goal", m) for m in ("success", "path_ratio", "distance_to_trap")}
    success = pairs["goal", "success"]
    # on succeeded and off failed on seeds 1, 3, 5, 6; never the other way; 6 ties
    assert (success["n"], success["a_better"], success["b_better"], success["ties"]) == (
        10, 4, 0, 6)
    assert success["sign_p"] == pytest.approx(2 * 0.5**4)  # two-sided binomial, 4 of 4
    assert (success["on"], success["off"]) == (7, 3)
    path = pairs["goal", "path_ratio"]  # seeds 0, 2, 4 both succeeded: 1.1, 1.3, 1.5 vs 1.3
    assert (path["n"], path["a_better"], path["b_better"], path["ties"]) == (3, 1, 1, 1)
    assert path["median_difference"] == pytest.approx(0.0)
    distance = pairs["goal", "distance_to_trap"]  # on 0.2 vs off 5 + s on seeds 1, 3, 5, 6
    assert (distance["a_better"], distance["b_better"], distance["ties"]) == (4, 0, 6)


# ---- resuming -------------------------------------------------------------------------------
def fake_run(run: cv.Run) -> list[dict]:
    return [{**dict.fromkeys(cv.COLUMNS), "key": run.key, "planner": run.planner,
             "change": run.change, "detection": run.detection, "seed": run.seed,
             "trap_x": run.trap[0], "trap_y": run.trap[1], "outcome": "trap", "success": True,
             "path_ratio": 1.0 + run.seed / 10}]


def test_a_resumed_study_runs_only_what_is_missing(tmp_path):
    store = ResultStore(tmp_path / "runs.csv", cv.columns())
    calls = []

    def counted(run):
        calls.append(run.key)
        if (run.planner, run.seed, run.change, run.detection) == ("sampling-shortest", 1,
                                                                 "speed", "on"):
            raise RuntimeError("killed")
        return fake_run(run)

    small = study(seeds=(0, 1))
    with pytest.raises(RuntimeError, match="1 of 20 tasks failed"):
        run_tasks(counted, small.tasks(), store, progress=False)
    assert len(calls) == 20 and len(store.keys()) == 19
    calls.clear()
    rows = run_tasks(counted, study(seeds=(0,)).tasks(), store, progress=False)
    assert calls == [] and len(rows) == 10  # all stored already
    more = study(seeds=(0, 1, 2))
    with pytest.raises(RuntimeError):  # the one that failed is tried again, and fails again
        run_tasks(counted, more.tasks(), store, progress=False)
    assert len(calls) == 1 + 10 and len(set(calls)) == 11
    calls.clear()
    rows = run_tasks(fake_run, more.tasks(), store, progress=False)
    keys = [r["key"] for r in store.rows()]
    assert len(keys) == len(set(keys)) == 30 == len(rows)
    assert [r["key"] for r in rows] == [t.key for t in more.tasks()]
    assert {r["path_ratio"] for r in rows} == {1.0, 1.1, 1.2}


# ---- real runs ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def small_model(tmp_path_factory):
    """f^ of 30 samples (a few seconds), saved."""
    from mpcattack.learning.runner import learn

    result = learn(load_scenario("paper-sim"), make_victim("dwa"), n_samples=30, seed=0,
                   progress=False, score=False)
    return str(result.model.save(tmp_path_factory.mktemp("model") / "model.npz"))


def test_short_real_runs_carry_the_monitors_counters(small_model):
    """The goal moves to (14, 8) at step 80; runs cut at 200 control steps. Without the
    monitor the row's counters are empty and the attacker is still waiting for the victim on
    the old track (no attack start); with it the row counts one alarm after the change and
    within 6 s of it, one goal re-estimate near (14, 8) (the point of the new track closest to
    the old goal, about (13.8, 7.9) by hand: within 1 m) and no speed re-estimate, and the
    attack has begun."""
    from mpcattack.study.compare import file_sha256

    s = cv.Study(small_model, file_sha256(small_model), ("sampling-shortest",), (TRAP,), (0,),
                 changes=("goal",), overrides=("timing.max_steps=200",))
    rows = {r["detection"]: r for t in s.tasks() for r in cv.run_one(t.payload)}
    on, off = rows["on"], rows["off"]
    assert on["error"] is None and off["error"] is None
    assert set(on) == set(off) == set(cv.columns())
    for r in (on, off):
        assert (r["change_step"], r["steps"], r["outcome"], r["success"]) == (
            80, 200, "max_steps", False)
        assert r["path_ratio"] is None and r["distance_to_trap"] > 0
    assert off["attack_start"] is None
    assert off["mismatch_alarms"] is off["goal_reestimates"] is off["goal_estimate_x"] is None
    assert on["mismatch_alarms"] == 1 and 80 < on["mismatch_alarm_step"] <= 140
    assert (on["goal_reestimates"], on["speed_reestimates"]) == (1, 0)
    assert np.hypot(on["goal_estimate_x"] - 14.0, on["goal_estimate_y"] - 8.0) < 1.0
    assert on["mismatch_alarm_step"] < on["attack_start"] < 200
    bad = cv.run_one(replace(s.tasks()[0].payload, model_sha256="0" * 64))[0]
    assert bad["outcome"] == "error" and "not the model the study started with" in bad["error"]
