"""MPC planners: constraints of the executed move, warm start, and the fallback on failure."""

from __future__ import annotations

import numpy as np
import pytest

from mpcattack.experiment import knowledge_from
from mpcattack.planners import make_planner
from mpcattack.planners.attack import Decision
from mpcattack.scenarios import load_scenario
from mpcattack.tracking import VictimEstimate

pytestmark = pytest.mark.slow
SC = load_scenario("paper-sim")
TRAP = (5.0, 12.0)


def planner(dwa_learning, name="mpc-p1", **options):
    p = make_planner(name, TRAP, seed=0, **options)
    p.reset(SC, knowledge_from(dwa_learning.model))
    return p


def decision(p, attacker_offset=(1.0, -0.6), heading=np.pi / 4, step=0):
    """A victim at the entry point heading along T_g, the attacker at a body-frame offset."""
    pose = np.array([8.5, 8.5, heading])
    vel = np.array([0.6, 0.0, 0.0])
    c, s = np.cos(heading), np.sin(heading)
    off = np.array([c * attacker_offset[0] - s * attacker_offset[1],
                    s * attacker_offset[0] + c * attacker_offset[1]])
    nxt, nvel = p.predictor.step(pose, vel, pose[:2] + off)
    return Decision(step, VictimEstimate(pose, vel), nxt[0], nvel[0], pose[:2] + off)


@pytest.mark.parametrize("name", ["mpc-p1", "mpc-p2", "scp-p1"])
def test_first_move_respects_mu_and_eta(dwa_learning, name):
    p = planner(dwa_learning, name)
    T = SC.timing.sensor_period
    for k, offset in enumerate([(1.0, -0.6), (0.7, -0.3), (1.6, -1.2), (0.6, 0.0)]):
        d = decision(p, offset, step=k)
        u = p.attack_move(d)
        assert np.hypot(*u) <= SC.attacker.max_speed * (1 + 1e-9)
        landed = d.attacker + u * T
        # the move lands at least eta from where the victim will be when it lands
        assert np.hypot(*(landed - d.next_pose[:2])) >= SC.attacker.safety_distance - 1e-6


def test_warm_start_cuts_iterations(dwa_learning):
    """The same decisions solved with and without the shifted previous solution: warm starts
    need fewer IPOPT iterations in total (counted, not timed)."""
    totals = {}
    for warm in (True, False):
        p = planner(dwa_learning, max_iter=100, warm_start=warm)
        d = decision(p)
        for k in range(8):
            u = p.attack_move(d)
            pose, vel = p.predictor.step(d.next_pose, d.next_vel, d.attacker + u * 0.1)
            d = Decision(k + 1, VictimEstimate(d.next_pose, d.next_vel), pose[0], vel[0],
                         d.attacker + u * 0.1)
        totals[warm] = sum(p.iterations[1:])  # the first solve is cold in both
    assert totals[True] < totals[False]


def test_infeasible_step_falls_back_and_is_counted(dwa_learning):
    """An attacker inside a static obstacle's exclusion disc cannot meet the hard obstacle
    constraint in one move: the solve fails, the sampling move is used, and it is counted."""
    p = planner(dwa_learning)
    d = decision(p)
    p.statics = np.array([[*d.attacker, 1.0]])  # the attacker stands in a 1 m obstacle
    p._build()
    u = p.attack_move(d)
    assert p.solver_failures == 1
    assert np.all(np.isfinite(u)) and np.hypot(*u) <= SC.attacker.max_speed * (1 + 1e-9)
