"""A victim that changes during the attack (``victim.change_time``, ``changed_goal``,
``changed_max_speed``) and the attacker's mismatch monitor (``attack.detect_mismatch``):
the world applies the change at the step it names (read off the trajectory, against the same
run without it), a victim that cannot change is refused, the defaults give the runs of before
bit for bit (hashes recorded before the options existed), and the monitor finds a moved goal
and a changed top speed and re-estimates them."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mpcattack.errors import InputError
from mpcattack.experiment import knowledge_from
from mpcattack.geometry import entry_point
from mpcattack.model.prediction import Predictor
from mpcattack.registry import make_planner
from mpcattack.scenarios import load_scenario
from mpcattack.victims import make_victim
from mpcattack.world.simulator import Simulator

ROOT = Path(__file__).resolve().parents[1]
GOAL_CHANGE = ["victim.change_time=8.0", "victim.changed_goal=[14.0, 8.0]"]
CHANGE_STEP = 80  # 8.0 s / T = 0.1 s



def speeds(traj) -> np.ndarray:
    """The victim's speed over each control period (length/s), from its recorded poses."""
    return np.hypot(*np.diff(traj.victim_pose[:, :2], axis=0).T) / 0.1


# ---- the world ---------------------------------------------------------------------------------
@pytest.mark.parametrize("victim", ["dwa", "apf"])
def test_the_goal_moves_at_its_step(victim):
    """Idle attacker: the changed run's controls are the unchanged run's, bit for bit, up to
    step 79 and differ from step 80 (8.0 s) on; it then ends at the changed goal."""
    before = Simulator(load_scenario("paper-sim"), make_victim(victim), seed=1).run()
    sc = load_scenario("paper-sim", GOAL_CHANGE)
    after = Simulator(sc, make_victim(victim), seed=1).run()
    n = min(before.steps, after.steps)
    differ = np.flatnonzero(np.any(before.victim_control[:n] != after.victim_control[:n], axis=1))
    assert differ[0] == CHANGE_STEP and after.meta["victim_change_step"] == CHANGE_STEP
    assert "victim_change_step" not in before.meta
    assert before.meta["outcome"] == after.meta["outcome"] == "goal"
    assert np.hypot(*(after.victim_pose[-1, :2] - (14.0, 8.0))) <= sc.victim.goal_tolerance
    assert np.hypot(*(before.victim_pose[-1, :2] - (12.0, 12.0))) <= sc.victim.goal_tolerance


@pytest.mark.parametrize("victim", ["dwa", "apf"])
def test_the_top_speed_changes_at_its_step(victim):
    """0.6 m/s until 8.0 s, then 0.3 m/s: the speeds over steps 0-79 reach 0.6 and never
    pass it, the victim slows from step 80 on (both victims' acceleration limits make it
    within 1 s), and from 9 s on it cruises at 0.3 and never faster."""
    sc = load_scenario("paper-sim", ["victim.change_time=8.0", "victim.changed_max_speed=0.3"])
    traj = Simulator(sc, make_victim(victim), seed=1).run()
    v = speeds(traj)
    assert v[:CHANGE_STEP].max() == pytest.approx(0.6, abs=1e-9)
    assert v[CHANGE_STEP] < v[CHANGE_STEP - 1] - 1e-6  # the control of step 80 slows
    assert v[CHANGE_STEP + 10:].max() <= 0.3 + 1e-9
    assert np.median(v[CHANGE_STEP + 10:-20]) == pytest.approx(0.3, abs=1e-9)
    assert traj.meta["outcome"] == "goal"


def test_a_change_between_steps_applies_at_the_next():
    sc = load_scenario("paper-sim", ["victim.change_time=8.05", "victim.changed_goal=[14, 8]"])
    assert Simulator(sc, make_victim("dwa")).change_step() == 81
    sc = load_scenario("paper-sim", ["victim.change_time=8.0", "victim.changed_goal=[14, 8]"])
    assert Simulator(sc, make_victim("dwa")).change_step() == 80


def test_a_victim_that_cannot_change_is_refused_only_when_asked(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    spec = "tests.plugin_victim:StraightVictim"  # no change(config) method
    traj = Simulator(load_scenario("paper-sim"), make_victim(spec), seed=0).run(max_steps=20)
    assert traj.steps == 20
    with pytest.raises(InputError, match=r"^victim\.change_time: the victim 'straight' cannot "
                                         r"change its goal or top speed during a run"):
        Simulator(load_scenario("paper-sim", GOAL_CHANGE), make_victim(spec)).run(max_steps=20)


@pytest.mark.parametrize("overrides, message", [
    (["victim.change_time=8.0"], "victim.change_time: needs victim.changed_goal [x, y] or "
                                 "victim.changed_max_speed, what changes (got 8 s alone)"),
    (["victim.changed_goal=[14, 8]"], "victim.changed_goal: needs victim.change_time (s), when "
                                      "the victim changes (got [14.0, 8.0] without it)"),
    (["victim.changed_max_speed=0.3"], "victim.changed_max_speed: needs victim.change_time (s)"),
    (["victim.change_time=0", "victim.changed_max_speed=0.3"],
     "victim.change_time: must be a finite number > 0 (got 0)"),
    (["victim.change_time=8", "victim.changed_max_speed=-1"],
     "victim.changed_max_speed: must be a finite number > 0 (got -1)"),
    (["victim.change_time=8", "victim.changed_goal=[12.1, 12]"],
     "victim.changed_goal: must be farther than victim.goal_tolerance (0.3) from victim.goal"),
    (["attack.mismatch_false_alarm=1"], "attack.mismatch_false_alarm: must be a finite number "
                                        "> 0 and < 1 (got 1)"),
    (["attack.mismatch_horizon=0"], "attack.mismatch_horizon: must be an integer >= 1"),
    (["attack.mismatch_shift=0"], "attack.mismatch_shift: must be a finite number > 0"),
])
def test_bad_change_and_monitor_options_are_one_line_errors(overrides, message):
    with pytest.raises(InputError) as err:
        load_scenario("paper-sim", overrides)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


# ---- the defaults: the runs of before ------------------------------------------------------
# sha256 of these runs' records, made at ec0ff80 (before the victim could change and before the
# mismatch monitor): learn(paper-sim, dwa, 60 samples, seed 0), then the planner, seed 0, trap
# (5, 12), for the number of control steps given
BEFORE = {
    ("sampling-shortest", 600): "ae76fd751be8bdb547e870d7f5b502989dec2e88b8346b7ea4d60cb54a6671e8",
    ("mpc-p1", 400): "6e685787cf556a858f941f7fe1f26e2306c4a3509ab788bb279897fa189ae92f",
}
OPTIONS = {"sampling-shortest": {}, "mpc-p1": {"codegen": False}}


@pytest.mark.parametrize("planner, steps", sorted(BEFORE))
def test_default_runs_are_the_runs_of_before(dwa_learning, planner, steps):
    sc = load_scenario("paper-sim")
    agent = make_planner(planner, (5.0, 12.0), seed=0, **OPTIONS[planner])
    traj = Simulator(sc, make_victim("dwa"), agent, knowledge_from(dwa_learning.model), seed=0,
                     trap=(5.0, 12.0)).run(max_steps=steps)
    assert traj.sha256() == BEFORE[(planner, steps)]
    assert agent.stats().counters().keys().isdisjoint({"mismatch_alarms", "goal_reestimates"})


def test_a_monitor_that_changes_nothing_leaves_the_run_as_it_was(dwa_learning):
    """With ``attack.detect_mismatch`` on an unchanged victim: the monitor only watches (it
    draws nothing), so a run whose monitor adopted nothing is the run of before."""
    sc = load_scenario("paper-sim", ["attack.detect_mismatch=true"])
    agent = make_planner("sampling-shortest", (5.0, 12.0), seed=0)
    traj = Simulator(sc, make_victim("dwa"), agent, knowledge_from(dwa_learning.model), seed=0,
                     trap=(5.0, 12.0)).run(max_steps=600)
    stats = agent.stats()
    assert stats.goal_reestimates == 0 and stats.speed_reestimates == 0
    assert traj.sha256() == BEFORE[("sampling-shortest", 600)]
    assert stats.counters()["mismatch_alarm_step"] == stats.mismatch_alarm_step


# ---- the monitor ----------------------------------------------------------------------------
def _watched_run(model, overrides, planner="sampling-shortest", steps=400):
    sc = load_scenario("paper-sim", overrides)
    agent = make_planner(planner, (5.0, 12.0), seed=0)
    traj = Simulator(sc, make_victim("dwa"), agent, knowledge_from(model), seed=0,
                     trap=(5.0, 12.0)).run(max_steps=steps)
    return agent, traj


def test_a_moved_goal_is_found_and_re_estimated(dwa_learning):
    """The goal moves from (12, 12) to (14, 8) at 8 s. The first alarm comes after the change
    and within 6 s of it; the goal is re-estimated once, to the point of the victim's new
    track closest to the learned goal (one straight track fixes the direction, the old goal
    the distance: by hand, the foot of p^_g on the line from the victim's position at 8 s
    to (14, 8)), and the planner's entry point moves onto that track. Tolerances: the track's
    direction, fitted to 10 samples over ~0.6 m with sigma 0.02 m, has std
    sigma sqrt(12 / 10) / 0.6 = 0.037 rad, ~0.3 m at the ~8 m to the goal and the ~7 m from
    the trap to the track; 0.6 m is two of them."""
    model = dwa_learning.model
    agent, traj = _watched_run(model, [*GOAL_CHANGE, "attack.detect_mismatch=true"])
    stats = agent.stats()
    assert CHANGE_STEP < stats.mismatch_alarm_step <= CHANGE_STEP + 60
    assert stats.goal_reestimates == 1 and stats.speed_reestimates == 0
    at_change = traj.victim_pose[CHANGE_STEP, :2]
    u = (np.array([14.0, 8.0]) - at_change) / np.hypot(*(np.array([14.0, 8.0]) - at_change))
    foot = at_change + float((np.asarray(model.goal) - at_change) @ u) * u
    assert np.hypot(*(np.asarray(stats.goal_estimate) - foot)) < 0.6
    expected_entry = entry_point(at_change, (14.0, 8.0), (5.0, 12.0)).position
    assert np.hypot(*(agent.entry.position - expected_entry)) < 0.6
    _, unwatched = _watched_run(model, GOAL_CHANGE)
    assert "mismatch_alarms" not in unwatched.meta  # the world records no planner counters


def test_a_changed_top_speed_is_re_estimated_and_caps_the_prediction(dwa_learning):
    """0.6 -> 0.4 m/s at 8 s: an alarm after the change, the top speed re-estimated once to
    within 0.03 m/s of 0.4, the goal left; the planner's predictor then caps the victim's
    step at 0.4 T~ (0.04 m) where the learned one lets it drive on at 0.6 m/s."""
    model = dwa_learning.model
    agent, _ = _watched_run(model, ["victim.change_time=8.0", "victim.changed_max_speed=0.4",
                                    "attack.detect_mismatch=true"])
    stats = agent.stats()
    assert stats.mismatch_alarm_step > CHANGE_STEP
    assert stats.speed_reestimates == 1 and stats.goal_reestimates == 0
    assert agent.knowledge.max_speed == pytest.approx(0.4, abs=0.03)
    pose, vel, far = np.array([0.0, 0.0, 0.0]), np.array([0.6, 0.0, 0.0]), [[50.0, 50.0]]
    capped, _ = agent.predictor.step(pose, vel, far)
    free, _ = Predictor(agent.model).step(pose, vel, far)
    assert math.hypot(*capped[0, :2]) == pytest.approx(0.1 * agent.knowledge.max_speed, rel=1e-9)
    assert math.hypot(*free[0, :2]) == pytest.approx(0.06, rel=1e-6)
