"""The true-victim predictor (studies' oracle) reproduces the simulator step for step."""

from __future__ import annotations

import numpy as np
import pytest

from mpcattack.model.prediction import BatchPredictor, Predictor, VictimOracle
from mpcattack.scenarios import load_scenario
from mpcattack.victims import make_victim
from mpcattack.world.simulator import Simulator


class _Standing:
    """An attacker that stands just beside the victim's straight path, so the victim reacts."""

    name = "standing"

    def reset(self, scenario, knowledge):
        pass

    def step(self, observation):
        return np.zeros(2)


@pytest.mark.parametrize("victim", ["dwa", "apf"])
def test_victim_oracle_matches_the_simulated_victim(victim):
    sc = load_scenario("paper-sim")
    sc = type(sc)(**{**sc.__dict__, "attacker": type(sc.attacker)(
        **{**sc.attacker.__dict__, "start": (3.0, 3.6)})})
    traj = Simulator(sc, make_victim(victim), _Standing(), seed=0).run(max_steps=150)
    oracle = VictimOracle(sc, make_victim(victim))
    pose, control = traj.victim_pose, traj.victim_control
    reacted = 0
    for k in range(1, traj.steps - 1):
        if victim == "dwa":
            vel = np.array([*control[k - 1], 0.0])
        else:  # holonomic: speed along the motion direction, which is the recorded heading
            vel = np.array([np.hypot(*control[k - 1]), 0.0, 0.0])
            if not np.isclose(np.arctan2(control[k - 1][1], control[k - 1][0]), pose[k, 2]):
                continue  # the sensor heading still lags the motion: not the oracle's state
        nxt, _ = oracle.step(pose[k], vel, traj.attacker_position[k])
        np.testing.assert_allclose(nxt[0, :2], pose[k + 1, :2], atol=1e-12)
        reacted += int(abs(control[k, 1] if victim == "dwa" else
                           np.arctan2(control[k, 1], control[k, 0]) - np.pi / 4) > 0.05)
    assert reacted > 10  # the comparison covered steps where the victim swerved


class _Straight(BatchPredictor):
    """A victim that ignores the attacker: constant speed along its heading, 0.5 per period."""

    def step_many(self, poses, vels, p_a):
        poses = np.array(poses, dtype=float)
        poses[:, 0] += 0.5 * np.cos(poses[:, 2])
        poses[:, 1] += 0.5 * np.sin(poses[:, 2])
        return poses, np.asarray(vels, dtype=float)


def test_pursue_offsets_heads_for_the_offset_at_most_reach_per_period():
    pose, vel = np.array([0.0, 0.0, np.pi / 2]), np.zeros(3)  # driving up the y axis
    attacker = np.array([3.0, 0.0])
    # body offset (1, -1): one ahead, one to the right, i.e. world (1, y + 1) for a victim at y
    plans = _Straight().pursue_offsets(pose, vel, attacker, [[1.0, -1.0], [0.0, 2.0]], 4, 1.0)
    assert plans.shape == (2, 2, 4)
    steps = np.diff(np.concatenate([attacker[:, None], plans[0]], axis=1), axis=1)
    assert np.all(np.hypot(*steps) <= 1.0 + 1e-12)
    # j = 0: the target is (1, 1), sqrt(5) away, so one full unit along (-2, 1)/sqrt(5)
    np.testing.assert_allclose(plans[0][:, 0], attacker + np.array([-2.0, 1.0]) / np.sqrt(5))
    # with no speed limit the attacker sits on the offset of the victim at each instant
    free = _Straight().pursue_offsets(pose, vel, attacker, [[1.0, -1.0]], 4, np.inf)[0]
    np.testing.assert_allclose(free, [[1.0] * 4, [1.0, 1.5, 2.0, 2.5]])
    np.testing.assert_allclose(_Straight().hold_offset(pose, vel, [1.0, 1.0], 4), free)


def test_surrogate_pursuit_in_one_call_equals_the_stepwise_loop(dwa_learning):
    """Predictor's one-call pursuit is the generic period-by-period loop, to the last bit."""
    pr = Predictor.compressed(dwa_learning.model, 15)
    pose, vel, attacker = np.array([4.0, 4.5, 0.9]), np.array([0.6, 0.2, 0.0]), [5.0, 4.0]
    offsets = np.random.default_rng(3).normal(size=(7, 2))
    for reach in (0.12, np.inf):
        np.testing.assert_array_equal(
            pr.pursue_offsets(pose, vel, attacker, offsets, 6, reach),
            BatchPredictor.pursue_offsets(pr, pose, vel, attacker, offsets, 6, reach))
