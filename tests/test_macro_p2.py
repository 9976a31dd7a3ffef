"""macro-p2: the exact L0 count, P2's constraints on every step, and the Dubins cost-to-go."""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest
from parallel import in_processes

from mpcattack.errors import InputError
from mpcattack.experiment import knowledge_from, run_attack
from mpcattack.geometry import dubins_length
from mpcattack.registry import make_planner
from mpcattack.scenarios import load_scenario
from mpcattack.tracking import VictimEstimate
from mpcattack.victims import make_victim


@pytest.mark.parametrize(("target", "expected"), [
    ((3.0, 0.0), 3.0),  # straight ahead
    ((0.0, 2.0), np.pi),  # directly left at twice the radius: a half circle
    ((0.0, -2.0), np.pi),  # the same on the right
    ((1.0, 1.0), np.pi / 2),  # a quarter circle to the left
    ((1.0, 3.0), np.pi / 2 + 2.0),  # a quarter circle, then 2 straight on
])
def test_dubins_length_closed_forms_at_radius_one(target, expected):
    assert dubins_length(np.array([[0.0, 0.0, 0.0]]), np.array(target), 1.0)[0] == (
        pytest.approx(expected, abs=1e-9))


def test_dubins_length_is_frame_independent_and_takes_the_other_turn_inside_the_circle():
    # rotated and shifted: the same geometry as a quarter circle to the left
    th = 0.7
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    start = np.array([2.0, -1.0])
    target = start + rot @ np.array([1.0, 1.0])
    assert dubins_length(np.array([[*start, th]]), target, 1.0)[0] == pytest.approx(np.pi / 2)
    # a target just left of the start, inside the left circle: the left turn cannot reach it;
    # the right turn goes round (3/2 circle and a little): longer than pi
    inside = dubins_length(np.array([[0.0, 0.0, 0.0]]), np.array([0.0, 0.5]), 1.0)[0]
    assert np.isfinite(inside) and inside > np.pi


def _run(model, seed):
    """One closed-loop macro-p2 run against the DWA victim (a worker process's job), planned
    through CasADi's interpreter (``codegen=False``): the counts and constraints checked below
    do not depend on the compiled path, which test_codegen.py shows plans exactly as the
    interpreted one."""
    result = run_attack(load_scenario("paper-sim"), make_victim("dwa"), "macro-p2",
                        knowledge_from(model), (5.0, 12.0), seed=seed,
                        planner_options={"codegen": False})
    return result.metrics, result.trajectory


@pytest.mark.slow
def test_macro_p2_counts_its_active_steps_exactly_and_keeps_p2s_constraints(dwa_learning):
    """20 seeded closed-loop runs (so slow), one per core at a time (``parallel.in_processes``:
    the runs are independent)."""
    sc = load_scenario("paper-sim")
    mu, eta1, eta2 = (sc.attacker.max_speed, sc.attacker.safety_distance,
                      sc.attacker.safety_distance_max)
    outcomes = []
    for m, traj in in_processes(partial(_run, dwa_learning.model), range(20)):
        a_s = m["attack_start"]
        assert a_s is not None
        moves = traj.attacker_velocity[a_s:]
        moving = np.any(moves != 0.0, axis=1)
        # ||u_a||_0: the metric is the trajectory's count; the planner's own count of non-zero
        # commands is the same but for moves the world cut to nothing (eta, a victim driving
        # at the attacker): an idle decision is an exact zero, never a small move
        assert m["active_steps"] == int(moving.sum())
        assert m["active_steps"] <= m["active_decisions"] <= m["active_steps"] + m["eta_clips"]
        # (27b) every step within mu
        assert np.all(np.hypot(*moves.T) <= mu + 1e-9)
        # (27d) on every step of the attack: eta_1 <= ||p_a - p_v|| <= eta_2
        gap = np.hypot(*(traj.attacker_position[a_s:] - traj.victim_pose[a_s:, :2]).T)
        assert gap.min() >= eta1 - 1e-9
        assert gap.max() <= eta2 + 1e-9
        outcomes.append(m["outcome"])
    assert outcomes.count("trap") >= 1


@pytest.mark.parametrize("radius", [2.5, 1.25])
def test_macro_p2s_waypoints_and_tolerance_scale_with_the_learned_radius(dwa_learning, radius):
    """The waypoint grid and the stray tolerance are in units of D^, so they span the sector
    alike in metres and in pixels: from 0.2 D^ ahead to 1.2 D^ ahead and 0.6 D^ beside (the
    far corner sqrt(1.2^2 + 0.6^2) D^ away), and a stray is 0.06 D^."""
    from dataclasses import replace

    from mpcattack.registry import make_planner

    sc = load_scenario("paper-sim")
    knowledge = replace(knowledge_from(dwa_learning.model, sc), detection_radius=radius)
    planner = make_planner("macro-p2", (5.0, 12.0))
    planner.reset(sc, knowledge)
    reach = np.hypot(*planner.grid.T)
    assert reach.min() == pytest.approx(0.2 * radius)
    assert reach.max() == pytest.approx(np.hypot(1.2, 0.6) * radius)
    assert planner.tolerance == pytest.approx(0.06 * radius)


@pytest.mark.parametrize(("option", "value", "message"), [
    ("escort_every", 0, r"^--escort_every: must be an integer >= 1 \(got 0\)"),
    ("replan_every", -3, r"^--replan_every: must be an integer >= 1 \(got -3\)"),
    ("togo_weight", 0.0, r"^--togo_weight: must be in \(0, 1\] \(got 0.0\)"),
    ("togo_weight", 1.5, r"^--togo_weight: must be in \(0, 1\] \(got 1.5\)"),
])
def test_macro_p2_refuses_bad_cadences_and_cost_to_go_weights(option, value, message):
    with pytest.raises(InputError, match=message):
        make_planner("macro-p2", (5.0, 12.0), **{option: value})


def _planner(model, oracle: bool = False):
    sc = load_scenario("paper-sim")
    planner = make_planner("macro-p2", (5.0, 12.0))
    planner.reset(sc, knowledge_from(model, sc, oracle=oracle,
                                     victim=make_victim("dwa") if oracle else None))
    return planner


def test_macro_p2s_score_counts_moves_time_and_27d_only_from_the_attacks_start(dwa_learning):
    """One hand-made rollout of four instants: the victim stands 3 m from the trap, then at
    it; the attacker moves every period, 6 m off (beyond eta_2 = 5 m) at the first instant and
    1 m off after. With the first instant outside the attack, its move and its (27d) breach
    are free: ending at the trap (instant 2) costs the two moves and two periods counted,
    nothing to go, and after the trap nothing is scored."""
    planner = _planner(dwa_learning.model)
    planner.turn_radius = 1.0
    trap = planner.trap
    victim = np.array([[[*(trap + (3.0, 0.0)), 0.0], [*(trap + (3.0, 0.0)), 0.0],
                        [*trap, 0.0], [*trap, 0.0]]])
    attacker = victim[:, :, :2] + np.array([[[0.0, 6.0], [0.0, 1.0], [0.0, 1.0], [0.0, 1.0]]])
    attacker[0, 2:, 0] += [0.5, 1.0]  # it keeps moving along
    origin = attacker[0, 0] - (0.5, 0.0)
    counted = np.array([[False, True, True, True]])
    cost = planner.score(victim, attacker, origin, 0.6, counted)[0]
    tw = planner.time_weight
    assert cost[0] == np.inf and cost[3] == np.inf
    assert cost[2] == pytest.approx(2 + 2 * tw)
    togo = planner.cost_to_go(victim[0, 1:2], attacker[0, 1:2], 0.6)[0]
    assert cost[1] == pytest.approx(1 + tw + togo)
    # counted from the first instant, the breach of eta_2 there rules the rollout out
    assert np.all(planner.score(victim, attacker, origin, 0.6) == np.inf)


def test_macro_p2_waits_for_a_victim_on_its_far_side_from_the_trap(dwa_learning):
    """Planning with the true victim, seen at (2, 2) on its way to (12, 12): the wait spot is
    on the wait grid (on T_g's normal at a multiple of D / 4, within 0.6 D of T_g, between
    D + eta ahead of the victim and D / 2 past p_e), and on T_g's right: the trap (5, 12) is
    on its left, and a DWA victim turns away from what it senses."""
    planner = _planner(dwa_learning.model, oracle=True)
    now = VictimEstimate(np.array([2.0, 2.0, np.pi / 4]), np.array([0.6, 0.0, 0.0]))
    planner.before_attack(now, np.array([12.0, 0.0]))  # the grid's first half scored
    assert planner.wait_target is None
    spot = planner.before_attack(now, np.array([12.0, 0.0]))  # and the second: chosen
    assert planner.wait_target is not None and np.array_equal(spot, planner.wait_target)
    u = np.array([1.0, 1.0]) / np.sqrt(2.0)
    along, beside = float(spot @ u), float(spot @ (-u[1], u[0]))
    radius, eta = planner.radius, planner.eta
    ahead = (along - 2.0 * np.sqrt(2.0) - radius - eta) / (0.25 * radius)
    assert ahead == pytest.approx(round(ahead), abs=1e-9) and ahead > -1e-9
    assert along <= 8.5 * np.sqrt(2.0) + 0.5 * radius + 1e-9
    assert -0.6 * radius - 1e-9 <= beside < 0.0
    assert beside / (0.2 * radius) == pytest.approx(round(beside / (0.2 * radius)), abs=1e-9)
    assert len(planner.plan_ms) == 2  # one decision per half of the grid
    # the attack starts once the victim comes within D + eta of the waiting attacker
    close = VictimEstimate(np.array([*(spot - (radius + eta - 0.05) * u), np.pi / 4]),
                           np.array([0.6, 0.0, 0.0]))
    assert planner.before_attack(close, spot) is None
    assert planner.entry_rule == "wait spot"


def test_macro_p2s_escort_pushes_from_beside_the_victim_away_from_the_trap(dwa_learning):
    """A victim at the origin heading along x with the trap on its left (and one with the trap
    on its right): the escort's spot is 0.6 D^ out at half the learned half-angle to its
    right (left); the catch-up from the spot itself is nothing."""
    planner = _planner(dwa_learning.model)
    half = 0.5 * max(abs(a) for a in planner.alpha)
    r = 0.6 * planner.radius
    for trap, side in (((0.0, 5.0), -1.0), ((0.0, -5.0), 1.0)):
        planner.trap = np.array(trap)
        spot = planner.pushing_spot(np.array([[0.0, 0.0, 0.0]]))[0]
        assert spot == pytest.approx([r * np.cos(half), side * r * np.sin(half)])
    # rotated and shifted alike
    th = 1.1
    pose = np.array([[3.0, -2.0, th]])
    planner.trap = pose[0, :2] + 5.0 * np.array([np.cos(th + 1.0), np.sin(th + 1.0)])  # left
    spot = planner.pushing_spot(pose)[0]
    assert spot == pytest.approx(pose[0, :2] + r * np.array([np.cos(th - half),
                                                            np.sin(th - half)]))
    planner.turn_radius = 1.0
    at_spot = planner.cost_to_go(pose, spot[None], 0.6)[0]
    beyond = planner.cost_to_go(pose, spot[None] + (0.0, 1.2), 0.6)[0]
    assert beyond - at_spot == pytest.approx(1.2 / ((planner.mu - 0.6) * planner.period))
