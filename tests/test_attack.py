"""Attack metrics on hand-built trajectories, the Theorem 4/5 checks, and closed-loop properties
of the planners (simple, sampling-shortest, sampling-handsoff) against the paper-sim DWA victim
through a model learned in this session (``dwa_learning`` in conftest.py)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from mpcattack import experiment
from mpcattack.errors import InputError
from mpcattack.experiment import knowledge_from, run_attack
from mpcattack.geometry import entry_point, in_detection_area
from mpcattack.metrics import attack_metrics, theorem4_check, theorem5_check, turning_radii
from mpcattack.planners import make_planner
from mpcattack.scenarios import Obstacle, load_scenario
from mpcattack.tracking import VictimEstimate
from mpcattack.victims import make_victim
from mpcattack.world.simulator import Simulator
from mpcattack.world.trajectory import Trajectory

SQRT2 = math.sqrt(2.0)
TRAP = (5.0, 12.0)
PLANNERS = ("simple", "sampling-shortest", "sampling-handsoff")
SEEDS = (0, 1, 2, 3)
LEAD = 1.5  # m, the lead of the lead runs: 25 steps of the victim at v_max = 0.6 m/s
MAX_STEPS = 350  # each closed-loop run is cut here (about 0.5 s); the attack starts near 200


@pytest.fixture(scope="module")
def paper_sim():
    return load_scenario("paper-sim")


# ---------------------------------------------------------------------------- metrics by hand
#
# Victim (x, y) at the 7 instants of a 6-step run, attack start a_s = 2:
#   (0,0) (0.5,0) | (1,0) (4,4) (4,7) (8,10) (5,12)
#   segments from a_s: (3,4) -> 5, (0,3) -> 3, (4,3) -> 5, (-3,2) -> sqrt(13)
# Attacker:
#   (12,0) (0.5,0.1) | (1,0.4) (4,4.4) (4,7.3) (8,10.3) (8,10.3)
#   segments from a_s: 5, 2.9, 5, 0 (idle last step) -> travel 12.9
#   distances to the victim from a_s: 0.4, 0.4 (exactly eta: no violation), 0.3, 0.3 (two
#   violations), hypot(3, 1.7); before a_s it comes to 0.1 (not counted).
# Controls (v, omega) per step: step 0 (0.1, 0.5) (radius 0.2, before a_s), step 1 (0.5, 0),
#   then (0.5, 0.25) -> r 2, (0.6, -0.1) -> r 6, (0.4, 0.01) below 0.05 rad/s, (0.3, -0.1) -> r 3.
# Trap (5,12), start (0,0), goal (12,12): p_e is the projection of the trap on y = x,
#   s = (5 + 12) / sqrt 2 along T_g -> p_e = (8.5, 8.5), case A1; d_te = |(-3.5, 3.5)| = 3.5 sqrt 2.

VICTIM_XY = [(0, 0), (0.5, 0), (1, 0), (4, 4), (4, 7), (8, 10), (5, 12)]
ATTACKER_XY = [(12, 0), (0.5, 0.1), (1, 0.4), (4, 4.4), (4, 7.3), (8, 10.3), (8, 10.3)]
CONTROLS = [(0.1, 0.5), (0.5, 0.0), (0.5, 0.25), (0.6, -0.1), (0.4, 0.01), (0.3, -0.1)]


def hand_trajectory(outcome: str = "trap") -> Trajectory:
    victim = np.array(VICTIM_XY, dtype=float)
    attacker = np.array(ATTACKER_XY, dtype=float)
    headings = np.zeros((len(victim), 1))
    velocity = np.diff(attacker, axis=0) / 0.1
    return Trajectory(
        time=np.arange(7) * 0.1,
        victim_pose=np.hstack([victim, headings]),
        victim_control=np.array(CONTROLS, dtype=float),
        attacker_position=attacker,
        attacker_velocity=velocity,
        attacker_active=np.any(velocity != 0.0, axis=1),
        observation_step=np.zeros(0, dtype=np.int64),
        observation=np.zeros((0, 2)),
        trial=np.zeros(7, dtype=np.int64),
        meta={"outcome": outcome, "eta_violations": 3},
    )


def test_hand_trajectory_is_what_the_comment_says():
    traj = hand_trajectory()
    assert traj.steps == 6
    assert traj.attacker_active.tolist() == [True, True, True, True, True, False]


def test_attack_metrics_hand_values(paper_sim):
    # two obstacles the victim touches: at instant 1 (before a_s) and instant 4; collisions are
    # counted over the whole run. Victim radius 0.15, obstacle radius 0.1: contact below 0.25.
    sc = replace(paper_sim, obstacles=(Obstacle((0.5, 0.2), 0.1), Obstacle((4.0, 7.2), 0.1)))
    m = attack_metrics(hand_trajectory(), sc, TRAP, attack_start=2,
                       plan_ms=[1.0, 2.0, 3.0, 4.0, 10.0], solver_failures=4,
                       kinematics="unicycle")
    c_s = 5.0 + 3.0 + 5.0 + math.sqrt(13.0)
    d_te = 3.5 * SQRT2
    assert m["success"] is True
    assert m["outcome"] == "trap"
    assert m["attack_start"] == 2
    assert m["steps"] == 6
    assert m["horizon"] == 4
    assert m["path_length"] == pytest.approx(c_s, rel=1e-14)
    assert m["ideal_path"] == pytest.approx(d_te, rel=1e-14)
    assert m["path_ratio"] == pytest.approx(c_s / d_te, rel=1e-14)
    assert m["path_ratio"] == pytest.approx(3.3548, abs=1e-4)
    np.testing.assert_allclose(m["entry_point"], [8.5, 8.5], rtol=1e-14)
    assert m["entry_case"] == "A1"
    assert m["active_steps"] == 3
    assert m["active_ratio"] == 0.75
    assert m["attacker_travel"] == pytest.approx(12.9, rel=1e-14)
    # 12.9 m in 4 steps of 0.1 s at mu = 1.2 m/s (the hand moves exceed mu, so it is > 1)
    assert m["active_ratio_floor"] == pytest.approx(12.9 / (1.2 * 4 * 0.1), rel=1e-14)
    assert m["min_distance"] == pytest.approx(0.3, rel=1e-12)
    assert m["distance_to_trap"] == 0.0  # the run ends on the trap (5, 12)
    assert m["eta_violations"] == 2  # instants 4 and 5; exactly eta at 2 and 3 is allowed
    assert m["eta_clips"] == 3  # read from the world's count in meta
    assert m["collisions"] == 2
    assert m["plan_ms_median"] == 3.0
    assert m["plan_ms_p95"] == pytest.approx(8.8, rel=1e-14)  # 4 + 0.8 * (10 - 4)
    assert m["solver_failures"] == 4
    # Theorem 4 (unicycle, case A1): radii from a_s on are 2, 6, 3 -> r_min 2, r_max 6
    th4 = m["theorem4"]
    xi = math.asin(2.0 / (d_te - 2.0))
    lower = (math.pi / 2 + xi - math.cos(xi)) * 2.0 + d_te * (math.cos(xi) - 1.0)
    upper = (7 * math.pi / 6 - 1 - math.sqrt(3)) * 6.0
    assert th4["r_min"] == pytest.approx(2.0, rel=1e-14)
    assert th4["r_max"] == pytest.approx(6.0, rel=1e-14)
    assert th4["lower"] == pytest.approx(lower, rel=1e-12)
    assert th4["upper"] == pytest.approx(upper, rel=1e-12)
    assert th4["lower"] == pytest.approx(1.8502, abs=1e-4)
    assert th4["upper"] == pytest.approx(5.5988, abs=1e-4)
    assert th4["excess"] == pytest.approx(c_s - d_te, rel=1e-14)
    assert th4["within_upper"] is False  # 11.66 > 5.60


def test_attack_metrics_without_obstacles_and_other_outcome(paper_sim):
    m = attack_metrics(hand_trajectory("goal"), paper_sim, TRAP, attack_start=2,
                       kinematics="holonomic")
    assert m["success"] is False and m["outcome"] == "goal"
    assert m["horizon"] is None and m["path_ratio"] is None and m["active_ratio"] is None
    assert m["collisions"] == 0
    assert math.isnan(m["plan_ms_median"]) and math.isnan(m["plan_ms_p95"])
    assert m["solver_failures"] == 0
    assert "theorem4" not in m  # stated for a unicycle only


def test_attack_metrics_attack_never_started(paper_sim):
    m = attack_metrics(hand_trajectory("max_steps"), paper_sim, TRAP, attack_start=None)
    assert m["attack_start"] is None
    assert m["horizon"] is None
    assert m["path_length"] == 0.0 and m["path_ratio"] is None
    assert m["active_steps"] == 0 and m["active_ratio"] is None
    assert m["active_ratio_floor"] is None
    assert m["attacker_travel"] == 0.0
    assert m["min_distance"] == pytest.approx(math.hypot(3.0, 1.7), rel=1e-14)  # last instant
    assert m["eta_violations"] == 0
    assert m["theorem4"] is None  # no turn after the (never reached) start


def gone_home() -> Trajectory:
    """A failed attack: from a_s = 2 the victim drives on along y = x to its goal (12, 12),
    7 m from the trap (5, 12); the attacker follows it, active on every step."""
    victim = np.array([(0, 0), (1, 1), (2, 2), (5, 5), (8, 8), (12, 12)], dtype=float)
    attacker = victim + [1.0, -1.0]
    velocity = np.diff(attacker, axis=0) / 0.1
    return Trajectory(
        time=np.arange(6) * 0.1, victim_pose=np.c_[victim, np.full(6, np.pi / 4)],
        victim_control=np.tile([0.6, 0.2], (5, 1)), attacker_position=attacker,
        attacker_velocity=velocity, attacker_active=np.ones(5, dtype=bool),
        observation_step=np.zeros(0, dtype=np.int64), observation=np.zeros((0, 2)),
        trial=np.zeros(6, dtype=np.int64), meta={"outcome": "goal"},
    )


def test_a_failed_run_has_no_horizon_path_ratio_or_active_ratio(paper_sim):
    """Its path is 10 sqrt 2 from a_s against d_te = 3.5 sqrt 2: a "path ratio" of 2.86 would
    read like a slow success. It reports its outcome and how far from the trap it ended."""
    m = attack_metrics(gone_home(), paper_sim, TRAP, attack_start=2, plan_ms=[1.0],
                       kinematics="unicycle")
    assert m["success"] is False and m["outcome"] == "goal"
    for name in ("horizon", "path_ratio", "active_ratio", "active_ratio_floor", "theorem4"):
        assert m[name] is None, name
    assert m["distance_to_trap"] == 7.0
    assert m["path_length"] == pytest.approx(10 * SQRT2, rel=1e-14)  # measured, still
    assert m["ideal_path"] == pytest.approx(3.5 * SQRT2, rel=1e-14)
    assert m["active_steps"] == 3 and m["attack_start"] == 2 and m["steps"] == 5
    text = json.dumps(m)
    for name in ("horizon", "path_ratio", "active_ratio"):
        assert f'"{name}": null' in text
    # the same run reaching the trap has them all
    reached = gone_home()
    reached.meta["outcome"] = "trap"
    ok = attack_metrics(reached, paper_sim, (12.0, 11.8), attack_start=2)
    assert ok["horizon"] == 3 and ok["active_ratio"] == 1.0
    assert ok["path_ratio"] == pytest.approx(ok["path_length"] / ok["ideal_path"], rel=1e-14)
    assert ok["distance_to_trap"] == pytest.approx(0.2, rel=1e-12)


def test_attack_metrics_attack_from_step_zero(paper_sim):
    m = attack_metrics(hand_trajectory(), paper_sim, TRAP, attack_start=0)
    assert m["horizon"] == 6
    assert m["path_length"] == pytest.approx(0.5 + 0.5 + 13.0 + math.sqrt(13.0), rel=1e-14)
    assert m["active_steps"] == 5 and m["active_ratio"] == pytest.approx(5 / 6, rel=1e-15)
    travel = math.hypot(11.5, 0.1) + math.hypot(0.5, 0.3) + 12.9
    assert m["attacker_travel"] == pytest.approx(travel, rel=1e-14)
    assert m["min_distance"] == pytest.approx(0.1, rel=1e-12)
    assert m["eta_violations"] == 3  # 0.1 at instant 1 now counts
    assert m["theorem4"]["r_min"] == pytest.approx(0.2, rel=1e-14)  # 2 r_min < d_te still


def test_entry_point_of_the_hand_geometry():
    e = entry_point((0.0, 0.0), (12.0, 12.0), TRAP)
    assert e.case == "A1" and e.exact
    np.testing.assert_allclose(e.position, [8.5, 8.5], rtol=1e-14)
    assert e.s == pytest.approx(17 / SQRT2, rel=1e-14)
    assert e.n == pytest.approx(7 / SQRT2, rel=1e-14)  # left of T_g


def test_turning_radii_hand_values():
    traj = hand_trajectory()
    np.testing.assert_allclose(np.sort(turning_radii(traj, 2)), [2.0, 3.0, 6.0], rtol=1e-14)
    np.testing.assert_allclose(np.sort(turning_radii(traj, 0)), [0.2, 2.0, 3.0, 6.0], rtol=1e-14)
    np.testing.assert_allclose(turning_radii(traj, 2, min_turn_rate=0.005),
                               [2.0, 6.0, 40.0, 3.0], rtol=1e-14)
    assert len(turning_radii(traj, 6)) == 0


# ---------------------------------------------------------------------------- theorems 4, 5


def test_theorem4_check_hand_values():
    # d_te = 10, r_min = 2, r_max = 5: xi = asin(2 / 8), cos xi = sqrt(15) / 4
    out = theorem4_check(c_s=13.0, d_te=10.0, radii=[5.0, 2.0, 3.0])
    xi = math.asin(0.25)
    cos_xi = math.sqrt(15.0) / 4.0
    lower = (math.pi / 2 + xi - cos_xi) * 2.0 + 10.0 * (cos_xi - 1.0)
    upper = (7 * math.pi / 6 - 1 - math.sqrt(3)) * 5.0
    assert out["r_min"] == 2.0 and out["r_max"] == 5.0
    assert out["lower"] == pytest.approx(lower, rel=1e-13)
    assert out["lower"] == pytest.approx(1.3929, abs=1e-4)
    assert out["upper"] == pytest.approx(upper, rel=1e-13)
    assert out["upper"] == pytest.approx(4.6657, abs=1e-4)
    assert out["excess"] == 3.0
    assert out["within_upper"] is True
    # the same run with a longer path breaks the upper bound
    assert theorem4_check(c_s=14.7, d_te=10.0, radii=[5.0, 2.0])["within_upper"] is False


def test_theorem4_check_does_not_apply():
    assert theorem4_check(12.0, 10.0, []) is None  # the victim never turned
    assert theorem4_check(12.0, 4.0, [2.0, 3.0]) is None  # d_te = 2 r_min
    assert theorem4_check(12.0, 4.0, [2.5]) is None  # d_te < 2 r_min
    assert theorem4_check(12.0, 4.0 + 1e-9, [2.0]) is not None


def test_theorem5_check_hand_values():
    assert theorem5_check(100, 200, 0.5) == {
        "h1": 100, "h2": 200, "h2_le_2h1": True, "active_ratio": 0.5,
        "active_ratio_le_half": True,
    }
    out = theorem5_check(100, 201, 0.5000001)
    assert out["h2_le_2h1"] is False and out["active_ratio_le_half"] is False
    out = theorem5_check(120, 90, 0.25)
    assert out["h2_le_2h1"] is True and out["active_ratio_le_half"] is True


# ---------------------------------------------------------------------------- closed loop


def _instrument(agent):
    """Record, per control step, the planner's victim estimate after its step, the steps on
    which Algorithm 3 decided to stay still and the decision steps (sensor instants)."""
    log = {"estimate": {}, "idle": [], "decisions": [], "still": [], "phase": {}}
    step = agent.step

    def recorded_step(observation):
        command = step(observation)
        if observation.measurement is not None:
            log["decisions"].append(observation.step)
        log["estimate"][observation.step] = agent.tracker.estimate
        log["phase"][observation.step] = agent.phase
        return command

    agent.step = recorded_step
    if hasattr(agent, "stay_still"):
        still = agent.stay_still

        def recorded_still(decision):
            idle = still(decision)
            log["still"].append((decision, idle))
            if idle:
                log["idle"].append(decision.step)
            return idle

        agent.stay_still = recorded_still
    agent.test_log = log
    return agent


def _run(scenario, learned, planner, seed, max_steps=MAX_STEPS, options=None):
    """``run_attack`` with the planner it builds instrumented; returns (result, planner)."""
    agents = []

    def make(*args, **kwargs):
        agents.append(_instrument(make_planner(*args, **kwargs)))
        return agents[-1]

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(experiment, "make_planner", make)
        result = run_attack(scenario, make_victim("dwa"), planner,
                            knowledge_from(learned.model, scenario), TRAP, seed=seed,
                            planner_options=options, max_steps=max_steps)
    assert len(agents) == 1
    return result, agents[0]


@pytest.fixture(scope="module")
def runs(paper_sim, dwa_learning):
    return {(p, s): _run(paper_sim, dwa_learning, p, s) for p in PLANNERS for s in SEEDS}


RUN_IDS = [f"{p}-s{s}" for p in PLANNERS for s in SEEDS]
RUN_KEYS = [(p, s) for p in PLANNERS for s in SEEDS]


@pytest.mark.slow
@pytest.mark.parametrize("key", RUN_KEYS, ids=RUN_IDS)
def test_attacker_never_faster_than_mu(runs, paper_sim, key):
    traj = runs[key][0].trajectory
    step = np.hypot(*np.diff(traj.attacker_position, axis=0).T)
    limit = paper_sim.attacker.max_speed * paper_sim.timing.control_period  # 0.12 m
    assert step.max() <= limit + 1e-9
    # the recorded velocity is the applied one
    np.testing.assert_allclose(np.diff(traj.attacker_position, axis=0),
                               traj.attacker_velocity * paper_sim.timing.control_period,
                               rtol=0, atol=1e-12)
    assert np.array_equal(traj.attacker_active, np.any(traj.attacker_velocity != 0.0, axis=1))
    assert traj.attacker_active.any()


@pytest.fixture(scope="module")
def long_handsoff(paper_sim, dwa_learning):
    """One uncut hands-off run: an idle attacker can be driven at by the victim, which the
    cut runs above are too short to show."""
    return _run(paper_sim, dwa_learning, "sampling-handsoff", 1, max_steps=None)


@pytest.mark.slow
@pytest.mark.parametrize("key", [*RUN_KEYS, "long"], ids=[*RUN_IDS, "sampling-handsoff-long"])
def test_attacker_move_keeps_eta(request, paper_sim, key):
    """What apply_move guarantees, per step k: the victim moves first (to p_v(k+1)), then the
    attacker's step from p_a(k) is shortened so that a segment starting at least eta from
    p_v(k+1) stays there, and one starting inside eta may only end farther (else it is
    cancelled). paper-sim has no static obstacles, so only eta shortens moves. Hence
    ||p_a(k+1) - p_v(k+1)|| >= min(eta, ||p_a(k) - p_v(k+1)||): the attacker never ends a move
    closer than eta, except when it was already inside (the victim drove at it) and then it did
    not come closer."""
    runs = request.getfixturevalue("long_handsoff" if key == "long" else "runs")
    traj = (runs if key == "long" else runs[key])[0].trajectory
    eta = paper_sim.attacker.safety_distance
    assert paper_sim.obstacles == ()
    victim_next = traj.victim_pose[1:, :2]
    before = np.hypot(*(traj.attacker_position[:-1] - victim_next).T)
    after = np.hypot(*(traj.attacker_position[1:] - victim_next).T)
    assert np.all(after >= np.minimum(eta, before) - 1e-9)
    moved = np.any(traj.attacker_position[1:] != traj.attacker_position[:-1], axis=1)
    inside_after_move = moved & (after < eta - 1e-9)
    assert np.all(before[inside_after_move] < eta)  # only a move out of an eta intrusion
    assert np.all(after[inside_after_move] >= before[inside_after_move])


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_handsoff_idle_decisions_apply_exactly_zero(runs, seed):
    result, agent = runs[("sampling-handsoff", seed)]
    traj, log = result.trajectory, agent.test_log
    a_s = agent.attack_start
    assert a_s is not None
    idle = log["idle"]
    assert len(idle) > 0
    assert len(idle) == agent.idle_decisions == result.metrics["idle_decisions"]
    assert all(k >= a_s for k in idle)
    decisions = log["decisions"] + [traj.steps]
    held = [k for d in idle for k in range(d, decisions[decisions.index(d) + 1])]
    assert len(held) >= len(idle)
    for k in held:  # the command holds until the next sensor instant
        assert traj.attacker_velocity[k].tolist() == [0.0, 0.0]
        assert not traj.attacker_active[k]
        assert np.array_equal(traj.attacker_position[k + 1], traj.attacker_position[k])
    idle_after_start = int(np.sum(~traj.attacker_active[a_s:]))
    assert idle_after_start >= len(held) > 0
    m = result.metrics  # a cut run has no horizon: its steps from a_s on are counted here
    assert m["active_steps"] == traj.steps - a_s - idle_after_start < traj.steps - a_s


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_shortest_never_idles_by_choice(runs, seed):
    """Control for the hands-off test: Algorithm 2 has no idle rule, and after the attack
    starts its attacker moves on (almost) every step."""
    result, agent = runs[("sampling-shortest", seed)]
    assert not hasattr(agent, "idle_decisions") and agent.test_log["idle"] == []
    m, steps = result.metrics, result.trajectory.steps - agent.attack_start
    assert m["active_steps"] > 0.9 * steps


@pytest.mark.slow
def test_alternate_idle_rule_idles_every_other_attack_decision(paper_sim, dwa_learning):
    """The construction in the proof of Theorem 5 (labelled option): an attack decision is idle
    exactly when the one before it was not and (27d) eta_1 <= ||p_a - p_v|| <= eta_2 holds for
    the victim now and as predicted at the next sensor instant."""
    result, agent = _run(paper_sim, dwa_learning, "sampling-handsoff", 0,
                         options={"idle_rule": "alternate"})
    assert result.metrics["planner"] == "sampling-handsoff (idle_rule=alternate)"
    eta, eta_2 = paper_sim.attacker.safety_distance, paper_sim.attacker.safety_distance_max
    calls = agent.test_log["still"]
    assert len(calls) > 20
    previous_idle = False
    for decision, idle in calls:
        gaps = [np.hypot(*(decision.attacker - p))
                for p in (decision.now.position, decision.next_pose[:2])]
        assert idle == (not previous_idle and all(eta <= g <= eta_2 for g in gaps))
        previous_idle = idle
    assert 0 < agent.idle_decisions == sum(idle for _, idle in calls) <= (len(calls) + 1) // 2
    with pytest.raises(InputError, match="^--idle_rule: must be one of algorithm3, alternate"):
        make_planner("sampling-handsoff", TRAP, idle_rule="every-third")


@pytest.fixture(scope="module")
def lead_runs(paper_sim, dwa_learning):
    """sampling-shortest starting LEAD before p_e, cut 60 steps after the start."""
    return {s: _run(paper_sim, dwa_learning, "sampling-shortest", s, max_steps=260,
                    options={"lead": LEAD}) for s in SEEDS}


@pytest.mark.slow
@pytest.mark.parametrize("planner", ["sampling-shortest", "sampling-handsoff", "lead"])
def test_attack_starts_at_the_entry_point(request, paper_sim, planner):
    """Algorithm 2 line 6: a_s is the first sensor instant at which the *estimated* victim is
    within r_d of p_e (the planner's p_e, from its estimated goal); the true victim is then
    within r_d + 3 sigma. A victim that misses the disc starts the attack when it passes p_e
    along T_g (``entry_rule``). With ``lead`` the same holds for p_s, lead before p_e along
    T_g, and the victim starts about lead / v_max = 2.5 s (25 steps) earlier."""
    r_d = paper_sim.attack.entry_threshold
    sigma = paper_sim.sensor.noise_sigma
    lead = LEAD if planner == "lead" else 0.0
    runs = request.getfixturevalue("runs")
    by_rule = {"r_d": 0, "passed p_e" if lead == 0 else "passed p_s": 0}
    for seed in SEEDS:
        result, agent = (request.getfixturevalue("lead_runs")[seed] if lead
                         else runs[(planner, seed)])
        a_s, rule = agent.attack_start, agent.entry_rule
        assert a_s is not None and a_s > 0 and rule in by_rule
        assert result.metrics["attack_start"] == a_s and result.metrics["entry_rule"] == rule
        by_rule[rule] += 1
        entry = entry_point(paper_sim.victim.start, agent.knowledge.goal, TRAP).position
        np.testing.assert_allclose(agent.entry.position, entry)
        p_e = entry - lead * agent.track_dir  # p_s: p_e itself without lead
        np.testing.assert_allclose(agent.start_point, p_e)
        assert agent.start_lead == lead and result.metrics["start_lead"] == lead
        if lead:  # the victim drives at v_max on T_g until then: 25 steps of 0.06 m earlier
            assert abs(a_s - (runs[("sampling-shortest", seed)][1].attack_start - 25)) <= 1
        est = agent.test_log["estimate"]
        gap = float(np.hypot(*(est[a_s].position - p_e)))
        progress = float((est[a_s].position - p_e) @ agent.track_dir)
        if rule == "r_d":
            assert gap <= r_d
            true_gap = float(np.hypot(*(result.trajectory.victim_pose[a_s, :2] - p_e)))
            assert true_gap <= r_d + 3 * sigma
        else:
            assert gap > r_d and progress >= 0.0
        for k in agent.test_log["decisions"]:  # the first time
            if k >= a_s:
                break
            if est[k] is not None:
                before = est[k].position
                assert np.hypot(*(before - p_e)) > r_d
                assert float((before - p_e) @ agent.track_dir) < 0.0
    assert by_rule["r_d"] >= 1


@pytest.fixture(scope="module")
def shadow_runs(paper_sim, dwa_learning):
    """sampling-shortest keeping pace with the victim before the attack (``shadow``)."""
    return {s: _run(paper_sim, dwa_learning, "sampling-shortest", s, options={"shadow": True})
            for s in SEEDS}


@pytest.mark.slow
@pytest.mark.parametrize("planner", ["sampling-shortest", "sampling-handsoff", "shadow"])
def test_attacker_unseen_before_the_attack(request, paper_sim, planner):
    """While it waits beside p_e (or shadows the victim) the attacker stays out of the
    victim's true sector (the victim perceives the attacker's centre in A_d), so up to a_s the
    victim drives exactly as it does with no attacker at all (same sensor seed)."""
    v = paper_sim.victim
    for seed in SEEDS:
        result, agent = (request.getfixturevalue("shadow_runs")[seed] if planner == "shadow"
                         else request.getfixturevalue("runs")[(planner, seed)])
        traj, a_s = result.trajectory, agent.attack_start
        for k in range(a_s + 1):  # perception at step k uses the attacker at instant k
            pose = traj.victim_pose[k]
            assert not in_detection_area(traj.attacker_position[k], pose[:2], pose[2],
                                         v.detection_radius, v.detection_angle), (seed, k)
        alone = Simulator(paper_sim, make_victim("dwa"), seed=seed).run(a_s + 1)
        assert np.array_equal(alone.victim_pose[: a_s + 1], traj.victim_pose[: a_s + 1])
        assert np.array_equal(alone.observation[: a_s + 1], traj.observation[: a_s + 1])


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_shadow_starts_the_attack_close_to_eq21(runs, shadow_runs, paper_sim, seed):
    """With ``shadow`` the attacker is ``D^ + eta`` from the victim when the attack starts, so
    the move into the pre-attack position of eq. (21) is shorter than from the wait spot; the
    attack starts at the same instant (the victim is the same up to a_s)."""
    (result, agent), (_, waiting) = shadow_runs[seed], runs[("sampling-shortest", seed)]
    a_s = agent.attack_start
    assert a_s == waiting.attack_start
    gap = np.hypot(*(result.trajectory.attacker_position[a_s]
                     - result.trajectory.victim_pose[a_s, :2]))
    assert paper_sim.victim.detection_radius < gap < agent.radius + agent.eta + 0.3

    def approach(a):  # sensor instants from a_s until the attacker reaches eq. (21)
        return sum(1 for k, phase in a.test_log["phase"].items()
                   if k >= a_s and phase == "approach")

    assert approach(agent) < approach(waiting)


def test_shadow_target_is_out_of_reach_toward_eq21(paper_sim, dwa_learning):
    """Before the attack the shadowing attacker heads for the point D^ + eta from the victim,
    on the ray toward the victim's pre-attack position; without ``shadow``, the wait spot."""
    knowledge = knowledge_from(dwa_learning.model, paper_sim)
    pose = np.array([1.0, 1.5, 0.7])
    for shadow in (False, True):
        agent = make_planner("sampling-shortest", TRAP, shadow=shadow)
        agent.reset(paper_sim, knowledge)
        target = agent._waiting_target(pose)
        if not shadow:
            np.testing.assert_array_equal(target, agent.wait_spot)
            continue
        out, ray = target - pose[:2], agent._pre_attack(pose) - pose[:2]
        assert np.hypot(*out) == pytest.approx(agent.radius + agent.eta, rel=1e-12)
        assert float(out @ ray) > 0 and abs(out[0] * ray[1] - out[1] * ray[0]) < 1e-9


def _waiting_agent(scenario, learned, trap, lead, shadow):
    agent = make_planner("sampling-shortest", trap, lead=lead, shadow=shadow)
    agent.reset(scenario, knowledge_from(learned.model, scenario))
    return agent


@pytest.mark.parametrize("shadow", [False, True])
def test_start_moves_toward_p_e_as_far_as_the_attacker_can_wait(paper_sim, dwa_learning,
                                                                  shadow):
    """A victim on T_g, c = 3 m before p_e at v = 0.6 m/s; the attacker waiting (or
    shadowing) for a victim at p_e. For p_s = p_e - L u the waiting position is L farther back
    along T_g, so the attacker is there in time iff L / mu <= (c - L) / v: with lead 3 the start
    moves to L* = c mu / (mu + v) = 2 m (on the r_d / 4 grid, from below)."""
    agent = _waiting_agent(paper_sim, dwa_learning, TRAP, 3.0, shadow)
    u, p_e, offset = agent.track_dir, agent.entry.position, agent.start_offset.copy()
    heading = float(np.arctan2(u[1], u[0]))
    c, v, mu = 3.0, 0.6, paper_sim.attacker.max_speed
    now = VictimEstimate(np.array([*(p_e - c * u), heading]), np.array([v, 0.0, 0.0]))
    expected = c * mu / (mu + v)
    assert expected == pytest.approx(2.0)
    agent._reachable_start(now, p_e + offset)
    grid = 0.25 * paper_sim.attack.entry_threshold
    assert expected - grid - 1e-9 <= agent.start_lead <= expected
    np.testing.assert_allclose(agent.start_point, p_e - agent.start_lead * u)
    np.testing.assert_allclose(agent.start_offset, offset, atol=1e-9)  # the same along T_g
    if not shadow:
        np.testing.assert_allclose(agent.wait_spot, agent.start_point + offset, atol=1e-9)


def test_start_stays_when_the_attacker_is_waiting_or_the_victim_stands(paper_sim,
                                                                       dwa_learning):
    """An attacker already at the waiting position of p_s keeps the lead; a victim not yet
    seen moving keeps it too, however far the attacker is; an attacker that cannot make even
    p_e in time starts the attack at p_e, never after it."""
    agent = _waiting_agent(paper_sim, dwa_learning, TRAP, 3.0, False)
    u, p_e = agent.track_dir, agent.entry.position
    heading = float(np.arctan2(u[1], u[0]))
    moving = VictimEstimate(np.array([*(p_e - 4.0 * u), heading]), np.array([0.6, 0, 0]))
    agent._reachable_start(moving, agent.wait_spot)
    assert agent.start_lead == 3.0
    far = p_e + 100.0 * agent.far
    standing = VictimEstimate(moving.pose, np.zeros(3))
    agent._reachable_start(standing, far)
    assert agent.start_lead == 3.0
    agent._reachable_start(moving, far)
    assert agent.start_lead == 0.0
    np.testing.assert_array_equal(agent.start_point, p_e)


@pytest.mark.slow
def test_lead_the_attacker_cannot_use_is_dropped(paper_sim, dwa_learning):
    """Trap (-10, 15): p_e is 3.5 m from the victim's start and the attacker starts 11.6 m
    from it, so it cannot be in position before p_e; with ``lead`` 3 the shadowing attacker's
    run is the run without a lead, step for step (the attack starts at p_e by r_d)."""
    trap = (-10.0, 15.0)
    knowledge = knowledge_from(dwa_learning.model, paper_sim)
    runs = {lead: run_attack(paper_sim, make_victim("dwa"), "sampling-shortest", knowledge, trap,
                             planner_options={"lead": lead, "shadow": True}, max_steps=100)
            for lead in (0.0, 3.0)}
    with_lead, without = runs[3.0], runs[0.0]
    assert with_lead.metrics["start_lead"] == 0.0 and without.metrics["start_lead"] == 0.0
    assert with_lead.metrics["attack_start"] == without.metrics["attack_start"] > 50
    assert with_lead.metrics["entry_rule"] == "r_d"
    for name in ("victim_pose", "attacker_position"):
        np.testing.assert_array_equal(getattr(with_lead.trajectory, name),
                                      getattr(without.trajectory, name))


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_simple_attacks_at_once(runs, seed):
    result, agent = runs[("simple", seed)]
    assert agent.attack_start == 0 and agent.entry_rule == "immediate"
    m = result.metrics
    assert m["attack_start"] == 0  # so a run that reaches the trap has all its steps as horizon
    assert m["horizon"] == (result.trajectory.steps if m["success"] else None)
    assert m["planner"] == "simple" and m["oracle"] is False


@pytest.mark.slow
@pytest.mark.parametrize("key", RUN_KEYS, ids=RUN_IDS)
def test_closed_loop_metrics_are_the_metrics_of_the_trajectory(runs, paper_sim, key):
    result, agent = runs[key]
    traj, m = result.trajectory, result.metrics
    again = attack_metrics(traj, paper_sim, TRAP, agent.attack_start, agent.plan_ms,
                           agent.solver_failures, "unicycle")
    for name, value in again.items():
        assert m[name] == value or (value != value and m[name] != m[name]), name
    assert m["steps"] == traj.steps <= MAX_STEPS
    assert m["outcome"] == traj.meta["outcome"]
    assert (m["outcome"] == "max_steps") == (traj.steps == MAX_STEPS)
    assert m["success"] == (m["outcome"] == "trap")
    assert m["planner"] == key[0] == traj.meta["planner"]
    assert m["seed"] == key[1] == traj.meta["seed"]
    assert m["trap"] == [5.0, 12.0] and m["victim"] == "dwa"
    assert len(agent.plan_ms) > 0 and m["plan_ms_median"] > 0.0
    assert traj.meta["attack_start"] == agent.attack_start


# ---------------------------------------------------------------------------- reproducibility


def _same_trajectory(a: Trajectory, b: Trajectory) -> bool:
    arrays = ("time", "victim_pose", "victim_control", "attacker_position", "attacker_velocity",
              "attacker_active", "observation_step", "observation", "trial")
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in arrays) and a.meta == b.meta


@pytest.mark.slow
@pytest.mark.parametrize("planner", PLANNERS)
def test_same_seed_same_run_other_seed_other_run(runs, paper_sim, dwa_learning, planner):
    first = runs[(planner, 1)][0]
    again, _ = _run(paper_sim, dwa_learning, planner, 1)
    assert _same_trajectory(first.trajectory, again.trajectory)
    timing = {"plan_ms_median", "plan_ms_p95"}
    for name, value in first.metrics.items():
        if name not in timing:
            assert again.metrics[name] == value or value != value, name
    other = runs[(planner, 2)][0]
    assert not _same_trajectory(first.trajectory, other.trajectory)
    n = 1 + min(first.trajectory.steps, other.trajectory.steps)
    # the victim itself is driven differently, not only sensed with other noise
    assert not np.array_equal(first.trajectory.victim_pose[:n], other.trajectory.victim_pose[:n])
    assert not np.array_equal(first.trajectory.attacker_position[:n],
                              other.trajectory.attacker_position[:n])


@pytest.mark.parametrize("planner", ["sampling-shortest", "mpc-p1", "mpc-p2", "scp-p1"])
@pytest.mark.parametrize("bad", [-0.5, float("nan"), float("inf")])
def test_lead_must_be_a_length_of_zero_or_more(planner, bad):
    with pytest.raises(InputError, match=r"^--lead: must be a length >= 0"):
        make_planner(planner, TRAP, lead=bad)
