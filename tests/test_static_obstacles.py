"""Every planner keeps the attacker out of the static obstacles: where it would go with none,
an obstacle is put, and its next move and whole plan must now keep clear of it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mpcattack.experiment import knowledge_from
from mpcattack.planners import make_planner
from mpcattack.planners.attack import Decision
from mpcattack.scenarios import Obstacle, load_scenario
from mpcattack.tracking import VictimEstimate

pytestmark = pytest.mark.slow
SC = load_scenario("paper-sim")
TRAP = (5.0, 12.0)
PLANNERS = ["sampling-shortest", "sampling-handsoff", "mpc-p1", "mpc-p2", "scp-p1", "macro-p2"]
OBSTACLE_RADIUS = 0.2


def _decide(dwa_learning, name, scenario):
    """The planner's move (2,) and planned attacker positions (n, 2) for a victim at the entry
    point heading along T_g, the attacker 1 m ahead and 0.6 m to its right."""
    options = {"codegen": False} if name in ("mpc-p1", "mpc-p2", "macro-p2") else {}  # no gcc
    p = make_planner(name, TRAP, seed=0, **options)
    p.reset(scenario, knowledge_from(dwa_learning.model))
    pose, vel = np.array([8.5, 8.5, np.pi / 4]), np.array([0.6, 0.0, 0.0])
    c, s = np.cos(pose[2]), np.sin(pose[2])
    attacker = pose[:2] + np.array([c * 1.0 + s * 0.6, s * 1.0 - c * 0.6])
    nxt, nvel = p.predictor.step(pose, vel, attacker)
    d = Decision(0, VictimEstimate(pose, vel), nxt[0], nvel[0], attacker)
    u = np.asarray(p.attack_move(d), dtype=float)
    landed = attacker + u * scenario.timing.sensor_period
    plan = [landed[None]]
    if getattr(p, "_plan", None) is not None:  # the MPC planners' horizon
        plan.append(np.asarray(p._plan).T)
    macro = getattr(p, "plan", None)
    if macro and macro.get("kind") == "macro":  # straight to the waypoint, reach per period
        gap = np.hypot(*(macro["waypoint"] - attacker))
        t = np.linspace(0.0, 1.0, int(np.ceil(gap / p.reach)) + 1)[:, None]
        plan.append(attacker + t * (macro["waypoint"] - attacker))
    return u, np.vstack(plan)


@pytest.mark.parametrize("predicted", [False, True], ids=["attacker-only", "composite"])
@pytest.mark.parametrize("name", PLANNERS)
def test_plan_never_enters_a_static_obstacle(dwa_learning, name, predicted):
    """With the victim's reaction to the obstacle predicted or not."""
    u_free, plan_free = _decide(dwa_learning, name, SC)
    step = u_free * SC.timing.sensor_period
    assert np.hypot(*step) > 0.05  # the planner moves: there is somewhere to put the obstacle
    # the obstacle's exclusion disc (its radius plus the attacker's) reaches half a move past
    # where the move lands, and leaves the attacker where it stands clear
    exclusion = OBSTACLE_RADIUS + SC.attacker.radius
    centre = plan_free[0] + step / np.hypot(*step) * (exclusion - 0.5 * np.hypot(*step))
    sc = replace(SC, obstacles=(Obstacle(tuple(centre), OBSTACLE_RADIUS),),
                 attack=replace(SC.attack, predict_static_obstacles=predicted))
    _, plan = _decide(dwa_learning, name, sc)
    assert np.hypot(*(plan_free[0] - centre)) < exclusion  # the old landing is now blocked
    clearance = np.hypot(*(plan - centre).T) - exclusion
    assert clearance.min() >= -1e-6, f"{name} plans {-clearance.min():.3f} m into the obstacle"
