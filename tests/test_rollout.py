"""The rollout-error metric: closed-loop drift of a predictor against the true victim."""

from __future__ import annotations

import numpy as np
import pytest

from mpcattack.geometry import in_detection_area
from mpcattack.model.prediction import BatchPredictor, VictimOracle
from mpcattack.rollout import (
    Episodes,
    error_table,
    position_errors,
    rollout_error,
    sample_episodes,
)
from mpcattack.scenarios import load_scenario
from mpcattack.victims import make_victim


class _Cruise(BatchPredictor):
    """Drives straight along its heading at ``speed`` per second, whatever the attacker does."""

    def __init__(self, speed: float, period: float) -> None:
        self.step_length = speed * period

    def step_many(self, poses, vels, p_a):
        poses = np.array(poses, dtype=float)
        poses[:, 0] += self.step_length * np.cos(poses[:, 2])
        poses[:, 1] += self.step_length * np.sin(poses[:, 2])
        return poses, np.asarray(vels, dtype=float)


def test_the_error_of_a_slow_model_of_a_straight_victim_is_the_speed_gap_times_the_time():
    # the true victim (a plug-in: drives at max_speed 0.6 m/s along its heading, no avoidance)
    # against a model that believes 0.5 m/s: the gap after h seconds is 0.1 h, in every episode
    sc = load_scenario("paper-sim")
    truth = VictimOracle(sc, make_victim("tests.plugin_victim:StraightVictim"))
    rng = np.random.default_rng(3)
    n, m = 12, 50
    heading = np.full(n, np.pi / 4)  # the straight victim drives along start -> goal
    poses = np.column_stack([rng.uniform(0, 3, n), rng.uniform(0, 3, n), heading])
    poses[:, 1] = poses[:, 0]
    vels = np.column_stack([np.full(n, 0.6), np.zeros(n), np.zeros(n)])
    attacker = rng.uniform(-5, 5, (n, m, 2))
    errors = position_errors(_Cruise(0.5, 0.1), truth, Episodes(poses, vels, attacker), 0.1)
    for h in ("1", "2", "3", "5"):
        expected = 0.1 * float(h)
        assert errors[h]["median"] == pytest.approx(expected, abs=1e-9)
        assert errors[h]["p90"] == pytest.approx(expected, abs=1e-9)


def test_a_predictor_against_itself_has_no_error():
    sc = load_scenario("paper-sim")
    episodes = sample_episodes(sc, make_victim("dwa"), "standing", 8, seed=1)
    oracle = VictimOracle(sc, make_victim("dwa"))
    errors = position_errors(oracle, oracle, episodes, sc.timing.sensor_period)
    assert all(e["median"] == 0.0 and e["p90"] == 0.0 for e in errors.values())


@pytest.mark.parametrize("kind", ["standing", "moving"])
def test_episodes_start_on_the_free_drive_with_the_attacker_in_the_sector(kind):
    sc = load_scenario("paper-sim")
    v = sc.victim
    ep = sample_episodes(sc, make_victim("dwa"), kind, 40, seed=2)
    assert ep.attacker.shape == (40, 50, 2)
    # the free drive runs from the start toward the goal: states lie on the start-goal line
    np.testing.assert_allclose(ep.poses[:, 0], ep.poses[:, 1], atol=1e-6)
    assert np.all(np.hypot(*(ep.poses[:, :2] - np.asarray(v.goal)).T) > 0.6 * 5)
    first = ep.attacker[:, 0]
    assert np.all([in_detection_area(a, p[:2], p[2], v.detection_radius, v.detection_angle)
                   for a, p in zip(first, ep.poses, strict=True)])
    steps = np.diff(ep.attacker, axis=1)
    if kind == "standing":
        assert np.all(steps == 0.0)
    else:  # a constant velocity, at most mu
        np.testing.assert_allclose(steps, steps[:, :1].repeat(49, axis=1), atol=1e-12)
        assert np.all(np.hypot(*steps.transpose(2, 0, 1)) <= sc.attacker.max_speed * 0.1 + 1e-12)


def test_learned_model_rollout_error_has_every_horizon_and_grows(dwa_learning):
    sc = load_scenario("paper-sim")
    r = rollout_error(dwa_learning.model, sc, make_victim("dwa"), n=20, seed=0)
    for kind in ("standing", "moving"):
        assert 0.0 < r[kind]["1"]["median"] < r[kind]["5"]["median"]  # drift accumulates
        assert all(r[kind][h]["median"] <= r[kind][h]["p90"] for h in ("1", "2", "3", "5"))
    # a standing attacker half a sector ahead pushes the true DWA victim sideways
    assert r["push"]["true_median"] > 0.05


def test_error_table_rows_hold_each_models_numbers_in_the_header_order():
    # two hand-made results: errors h/10 (median) and h/5 (p90) standing, h/20 and h/10 moving
    def result(scale):
        out = {"episodes": 60, "seed": 0, "unit": "m",
               "push": {"horizon_s": 3.0, "true_median": 0.35, "predicted_median": 0.05 * scale,
                        "same_side": 0.8}}
        for kind, k in (("standing", 10), ("moving", 20)):
            out[kind] = {h: {"median": scale * float(h) / k, "p90": scale * 2 * float(h) / k}
                         for h in ("1", "2", "3", "5")}
        return out

    lines = error_table(["a.npz", "b.npz"], [result(1), result(2)]).splitlines()
    head = [c.strip() for c in lines[2].strip("|").split("|")]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in lines[4:]]
    assert head[1] == "standing 1 s" and head[8] == "moving 5 s"
    assert rows[0][:4] == ["a.npz", "0.1 (0.2)", "0.2 (0.4)", "0.3 (0.6)"]
    assert rows[1][8] == "0.5 (1)"  # moving 5 s: 2 * 5 / 20, p90 twice that
    assert rows[1][9:] == ["0.1 (0.35)", "80 %"]
