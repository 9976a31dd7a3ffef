"""Sensor faults (``[sensor]``: dropout in bursts, outliers, occlusion, period jitter), the
trackers predicting through gaps and gating outliers, and the counts in the record and the
metrics; the expectations are computed independently (binomial and renewal tolerances, closed
forms, hand-placed geometry, hashes of runs recorded before the faults existed)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mpcattack.errors import InputError
from mpcattack.learning.excitation import ExcitationPlanner
from mpcattack.metrics import attack_metrics
from mpcattack.scenarios import load_scenario
from mpcattack.scenarios.model import SensorConfig
from mpcattack.tracking import VictimTracker
from mpcattack.victims import make_victim
from mpcattack.world.sensor import PositionSensor, occluded
from mpcattack.world.simulator import Simulator

FAR = (1e9, 1e9)



def readings(faults: SensorConfig, n: int, every: int = 1, seed: int = 0, sigma: float = 0.02,
             victim=lambda s: (0.0, 0.0), attacker=lambda s: FAR):
    """The readings of ``n`` sensor instants of a sensor with ``faults``."""
    sensor = PositionSensor(sigma, every, np.random.default_rng(seed), faults=faults, seed=seed)
    return [sensor.read(k, victim, attacker) for k in range(0, n * every, every)]


def runs_of(lost: np.ndarray) -> list[int]:
    """Lengths of the runs of True in ``lost`` that end before its last element."""
    edges = np.diff(np.r_[0, lost.astype(int), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [int(e - s) for s, e in zip(starts, ends, strict=True) if e < len(lost)]


# ---- defaults: the world as before ----------------------------------------------------------
# sha256 of the records of these runs, made at 3c34386 (before the sensor had faults): a
# default scenario must draw the same numbers and give the same trajectory, bit for bit
BEFORE = {
    ("idle", "paper-sim", "dwa", 3):
        "eda293a39da4e28a349c021ba1499646331c94645d048a603e76e638832d02b3",
    ("idle", "paper-lab-shortest", "apf", 5):
        "75acdfd34df55aa01ac8b10bd43afdeeb1913a8b3ff0374dc31c7d761b1143b4",
    ("excite", "paper-sim", "dwa", 3):
        "ebdadf7bf2c2f4df88e80f1840d9a88c588b0f2b7fb168e851a84056fe1a2a2f",
}


@pytest.mark.parametrize("key", sorted(BEFORE))
def test_default_scenarios_give_the_trajectories_of_before(key):
    kind, preset, victim_name, seed = key
    victim = make_victim(victim_name)
    if kind == "idle":
        traj = Simulator(load_scenario(preset), victim, seed=seed).run(max_steps=400)
    else:  # Algorithm 1's attacker, whose tracker decides where it goes
        planner = ExcitationPlanner(victim.kinematics, 20, seed=seed)
        traj = Simulator(load_scenario(preset), victim, planner, seed=seed,
                         restart_at_goal=True).run(max_steps=1500)
    assert traj.sha256() == BEFORE[key]
    assert traj.meta["observations_missing"] == 0 and traj.meta["observations_rejected"] == 0
    assert traj.meta["sensor_faults"] == {"dropout": 0, "occlusion": 0, "outlier": 0}


def test_faults_draw_from_their_own_streams():
    """With dropout and outliers on, the noise of every arriving sample is the fault-free
    sensor's (same seed) and an outlier differs from it by exactly outlier_scale sigma."""
    sc = load_scenario("paper-sim")
    clean = Simulator(sc, make_victim("dwa"), seed=4).run(max_steps=3000)
    faulty_sc = load_scenario("paper-sim", ["sensor.dropout=0.2", "sensor.dropout_burst=3",
                                            "sensor.outlier_probability=0.05"])
    faulty = Simulator(faulty_sc, make_victim("dwa"), seed=4).run(max_steps=3000)
    np.testing.assert_array_equal(faulty.victim_pose, clean.victim_pose)  # idle attacker
    np.testing.assert_array_equal(faulty.observation_step, clean.observation_step)
    lost = np.isnan(faulty.observation[:, 0])
    shift = np.hypot(*(faulty.observation[~lost] - clean.observation[~lost]).T)
    outlier = shift > 0
    np.testing.assert_allclose(shift[outlier], 20 * 0.02, rtol=1e-9)
    assert outlier.sum() == faulty.meta["sensor_faults"]["outlier"]
    assert lost.sum() == faulty.meta["observations_missing"] == faulty.meta["sensor_faults"][
        "dropout"]


# ---- dropout ---------------------------------------------------------------------------------
def test_independent_dropout_rate_is_binomial():
    d, n = 0.1, 40_000
    got = readings(SensorConfig(0.02, dropout=d), n)
    lost = np.array([r.z is None for r in got])
    assert abs(lost.mean() - d) <= 4 * math.sqrt(d * (1 - d) / n)
    assert {r.fault for r in got if r.z is None} == {"dropout"}
    # independent losses: a loss after a loss is as likely as any
    after = lost[1:][lost[:-1]]
    assert abs(after.mean() - d) <= 4 * math.sqrt(d * (1 - d) / len(after))


def test_burst_dropout_rate_and_lengths():
    """Fixed bursts of b: each free instant starts one with probability s = d / (b(1-d) + d).
    The lost share is a renewal-reward ratio: sd = d sqrt(Var(G) / (n E[C])) with G the
    geometric gap (mean (1-s)/s, variance (1-s)/s^2) and E[C] = b + (1-s)/s. Runs of lost
    samples are m b long with probability s^(m-1) (1-s)."""
    d, b, n = 0.3, 4, 60_000
    s = d / (b * (1 - d) + d)
    got = readings(SensorConfig(0.02, dropout=d, dropout_burst=b), n, seed=2)
    lost = np.array([r.z is None for r in got])
    sd = d * math.sqrt((1 - s) / s**2 / (n * (b + (1 - s) / s)))
    assert abs(lost.mean() - d) <= 4 * sd
    runs = np.array(runs_of(lost))
    assert np.all(runs % b == 0) and runs.min() == b
    single = np.mean(runs == b)
    assert abs(single - (1 - s)) <= 4 * math.sqrt(s * (1 - s) / len(runs))


# ---- outliers --------------------------------------------------------------------------------
def test_outlier_rate_and_size():
    p, n, sigma = 0.02, 30_000, 0.05
    got = readings(SensorConfig(sigma, outlier_probability=p, outlier_scale=20.0), n,
                   sigma=sigma)
    flagged = np.array([r.fault == "outlier" for r in got])
    assert abs(flagged.mean() - p) <= 4 * math.sqrt(p * (1 - p) / n)
    err = np.hypot(*np.array([r.z for r in got]).T)  # the victim stands at the origin
    # an outlier is 20 sigma off plus its noise (|noise| < 5 sigma practically always)
    assert err[flagged].min() > 15 * sigma and err[~flagged].max() < 6 * sigma


def test_the_trackers_gate_rejects_the_outliers():
    """Algorithm 1's attacker gates what its tracker is fed: every 20-sigma outlier after the
    tracker has started is rejected, and about 1 - 0.999 of the good samples too."""
    sc = load_scenario("paper-sim", ["sensor.outlier_probability=0.03"])
    assert sc.sensor.gate_probability == 0.999  # on by default where there are outliers
    victim = make_victim("dwa")
    planner = ExcitationPlanner(victim.kinematics, 20, seed=1)
    traj = Simulator(sc, victim, planner, seed=1, restart_at_goal=True).run(max_steps=3000)
    outliers = traj.meta["sensor_faults"]["outlier"]
    rejected = traj.meta["observations_rejected"]
    good = len(traj.observation) - outliers
    assert outliers >= 20
    assert outliers - 3 * traj.meta["trials"] <= rejected  # (a tracker starts ungated)
    assert rejected <= outliers + 0.001 * good + 4 * math.sqrt(0.001 * good) + 1
    assert rejected == planner.observations_rejected


# ---- gaps ------------------------------------------------------------------------------------
def test_tracker_predicts_a_gap_on_the_constant_velocity_line():
    """The holonomic tracker fed exact samples of a straight run, then k missing ones (None
    and NaN alike): its position is the last estimate carried at its velocity, k T v."""
    sc = load_scenario("paper-sim", ["sensor.dropout=0.5"])
    tracker = VictimTracker("holonomic", sc)
    T, v = sc.timing.sensor_period, np.array([0.3, -0.4])
    for k in range(40):
        last = tracker.update(np.array([1.0, 2.0]) + k * T * v)
    speed = float(np.hypot(*v))
    assert last.vel[0] == pytest.approx(speed, rel=1e-9)
    for j in range(1, 11):
        est = tracker.update(None if j % 2 else np.full(2, np.nan))
        np.testing.assert_allclose(est.position, last.position + j * T * v, rtol=0, atol=1e-9)
        assert est.vel[0] == pytest.approx(speed, rel=1e-9)


# ---- occlusion -------------------------------------------------------------------------------
def test_occlusion_geometry_by_hand():
    disc = [[5.0, 0.0, 1.0]]
    assert occluded((0.0, 0.0), (10.0, 0.0), disc)  # straight through the centre
    assert occluded((0.0, 0.9), (10.0, 0.9), disc)  # 0.9 from the centre, inside
    assert not occluded((0.0, 1.1), (10.0, 1.1), disc)  # beside it
    assert not occluded((0.0, 0.0), (3.9, 0.0), disc)  # stops short of it
    assert not occluded((0.0, 0.0), (10.0, 0.0), np.empty((0, 3)))
    assert occluded((0.0, 0.0), (10.0, 0.0), [[5.0, 3.0, 1.0], [7.0, -0.5, 1.0]])


@pytest.mark.parametrize(("obstacle", "hidden"), [((6.0, 0.0), True), ((6.0, 2.0), False)])
def test_occlusion_in_the_world(obstacle, hidden):
    """paper-sim's victim starts at (0, 0), the attacker at (12, 0): a disc of radius 1 at
    (6, 0) hides the victim's first sample, one at (6, 2) does not."""
    over = [f"obstacles=[{{position=[{obstacle[0]}, {obstacle[1]}], radius=1.0}}]"]
    for occlusion in (True, False):
        sc = load_scenario("paper-sim", [*over, f"sensor.occlusion={str(occlusion).lower()}"])
        traj = Simulator(sc, make_victim("dwa"), seed=0).run(max_steps=1)
        assert bool(np.isnan(traj.observation[0, 0])) == (hidden and occlusion)
        assert traj.meta["sensor_faults"]["occlusion"] == int(hidden and occlusion)


# ---- period jitter ---------------------------------------------------------------------------
def test_jitter_keeps_steps_truthful_and_in_the_window():
    """N = 3, J = 2: the sample of instant k is the victim's position at a step in
    [k - 2, k] (the victim's x is its step here), every offset occurs about a third of the
    time, and the record of a run holds the steps the samples were taken at."""
    n, every, jitter = 3000, 3, 2
    got = readings(SensorConfig(0.0, period_jitter=jitter), n, every=every, sigma=0.0,
                   victim=lambda s: (float(s), 0.0))
    nominal = np.arange(n) * every
    steps = np.array([r.step for r in got])
    assert np.all((steps <= nominal) & (steps >= np.maximum(nominal - jitter, 0)))
    np.testing.assert_array_equal([r.z[0] for r in got], steps)  # measured where it says
    share = np.bincount(nominal[1:] - steps[1:], minlength=jitter + 1) / (n - 1)
    assert np.all(np.abs(share - 1 / 3) <= 4 * math.sqrt(2 / 9 / (n - 1)))

    sc = load_scenario("paper-lab-shortest", ["sensor.period_jitter=3"])  # N = 2
    traj = Simulator(sc, make_victim("apf"), seed=3).run(max_steps=600)
    k = np.arange(len(traj.observation_step)) * 2
    lag = k - traj.observation_step
    assert lag.min() == 0 and lag.max() == 3
    err = traj.observation - traj.victim_pose[traj.observation_step, :2]
    assert np.abs(err).max() < 5 * sc.sensor.noise_sigma  # the step is the one measured


# ---- validation ------------------------------------------------------------------------------
@pytest.mark.parametrize(("override", "message"), [
    ("sensor.dropout=1.0", "sensor.dropout: must be a finite number >= 0 and < 1 (got 1.0)"),
    ("sensor.dropout=-0.1", "sensor.dropout: must be a finite number >= 0 and < 1"),
    ("sensor.dropout_burst=0", "sensor.dropout_burst: must be an integer >= 1 and <= 10000"),
    ("sensor.outlier_probability=1", "sensor.outlier_probability: must be a finite number >= 0"
                                     " and < 1"),
    ("sensor.outlier_scale=0", "sensor.outlier_scale: must be a finite number > 0"),
    ("sensor.occlusion=1", "sensor.occlusion: must be true or false (got 1)"),
    ("sensor.period_jitter=0.5", "sensor.period_jitter: must be an integer >= 0 and <= 10000"),
    ("sensor.gate_probability=1", "sensor.gate_probability: must be a finite number >= 0 and"
                                  " < 1"),
    ("sensor.gate_reinit=2", "sensor.gate_reinit: must be an integer >= 3 and <= 10000"),
    ("sensor.dropuot=0.1", "sensor.dropuot: unknown field"),
])
def test_bad_sensor_values_are_one_line_errors(override, message):
    with pytest.raises(InputError) as err:
        load_scenario("paper-sim", [override])
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


def test_outliers_need_noise():
    with pytest.raises(InputError, match=r"^sensor\.outlier_probability: must be 0 when "):
        load_scenario("paper-sim", ["sensor.noise_sigma=0", "sensor.outlier_probability=0.1"])


def test_cli_names_the_field():
    proc = subprocess.run([sys.executable, "-m", "mpcattack", "simulate", "paper-sim",
                           "--set", "sensor.dropout=1.5"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip() == ("mpcattack: error: sensor.dropout: must be a finite number "
                                   ">= 0 and < 1 (got 1.5)")


# ---- an attack and learning with faults ------------------------------------------------------
def test_attack_acts_through_gaps_and_counts_them(dwa_learning):
    """sampling-shortest on paper-sim (N = 1) with 30 % dropout and 2 % outliers: it decides
    at every sensor instant from a_s on, measured or not (as many plan times as steps from
    a_s), and the metrics count the lost and the gated samples."""
    from mpcattack.experiment import knowledge_from
    from mpcattack.registry import make_planner

    sc = load_scenario("paper-sim", ["sensor.dropout=0.3", "sensor.outlier_probability=0.02"])
    trap = sc.attack.traps[0]
    agent = make_planner("sampling-shortest", trap, seed=0)
    traj = Simulator(sc, make_victim("dwa"), agent, knowledge_from(dwa_learning.model), seed=0,
                     trap=trap).run(max_steps=600)
    a_s = agent.stats().attack_start
    assert a_s is not None and len(agent.stats().plan_ms) == traj.steps - a_s
    m = attack_metrics(traj, sc, trap, a_s)
    n = m["observations"]
    assert n == len(traj.observation) == traj.steps
    assert m["observations_missing"] == traj.meta["observations_missing"] == int(
        np.isnan(traj.observation[:, 0]).sum())
    assert abs(m["observations_missing"] / n - 0.3) <= 4 * math.sqrt(0.21 / n)
    outliers = traj.meta["sensor_faults"]["outlier"]
    rejected = m["observations_rejected"]
    assert rejected == traj.meta["observations_rejected"] == agent.tracker.rejected
    assert outliers - 3 <= rejected <= outliers + 5


def test_learning_works_with_faults():
    from mpcattack.learning.runner import learn

    sc = load_scenario("paper-sim", ["sensor.dropout=0.1", "sensor.outlier_probability=0.01"])
    result = learn(sc, make_victim("dwa"), n_samples=60, seed=0, progress=False, score=False)
    m = result.metrics
    assert m["observations_missing"] > 0.05 * m["observations"]
    assert m["observations_rejected"] >= result.trajectory.meta["sensor_faults"]["outlier"] - 6
    assert m["n_samples"] >= 50
    assert m["detection_radius_error"] < 0.3 and m["alpha_error"] < 20.0
    assert m["goal_error"] < 0.5


# ---- the study's cells and table -------------------------------------------------------------
def test_cells_are_sensor_overrides():
    from mpcattack.study.sensor_faults import cell_folder, cell_overrides

    assert cell_overrides("dropout=0.1") == ("sensor.dropout=0.1",)
    assert cell_overrides("dropout=0.1, outlier_probability=0.01,victim.obstacle_memory=1") == (
        "sensor.dropout=0.1", "sensor.outlier_probability=0.01", "victim.obstacle_memory=1")
    assert cell_folder(Path("out"), "dropout=0.1,occlusion=true") == Path(
        "out/dropout_0.1_occlusion_true")
    with pytest.raises(ValueError, match="^--cells: "):
        cell_overrides("dropout")


def test_study_table_counts_errors_and_faults():
    """Three runs of one cell: two successes (path ratios 1.2, 1.4; active 0.3, 0.5) and one
    that raised: 2/3 with Wilson's interval (0.208, 0.939) at 95 %, medians 1.3 and 0.4, and
    the sensor counts of the runs that ran."""
    from mpcattack.study.sensor_faults import errors_text, summarize, table

    over = ["sensor.dropout=0.1"]
    ok = {"planner": "mpc-p2", "scenario_overrides": over, "success": True,
          "observations": 500, "observations_missing": 50, "observations_rejected": 2}
    results = [{**ok, "seed": 0, "path_ratio": 1.2, "active_ratio": 0.3},
               {**ok, "seed": 1, "path_ratio": 1.4, "active_ratio": 0.5},
               {"planner": "mpc-p2", "scenario_overrides": over, "seed": 2, "success": False,
                "outcome": "error", "error": "RuntimeError: boom"},
               {**ok, "scenario_overrides": [], "seed": 0, "path_ratio": 9.0}]
    (row,) = summarize(results, ["dropout=0.1"], ["mpc-p2", "mpc-p1"])
    assert (row.runs, row.successes, row.errors) == (3, 2, 1)
    assert row.success_low == pytest.approx(0.2077, abs=1e-4)
    assert row.success_high == pytest.approx(0.9385, abs=1e-4)
    assert row.path_ratio == pytest.approx(1.3) and row.active_ratio == pytest.approx(0.4)
    assert (row.observations, row.missing, row.rejected) == (1000, 100, 4)
    text = table([row])
    assert "| `dropout=0.1` | mpc-p2 | 2/3 (67%) | 21-94% | 1 | 1.3 | 0.4 | 1000 | 100 (10.0%) " \
           "| 4 (0.4%) |" in text
    assert errors_text(results) == "- sensor.dropout=0.1 mpc-p2 seed 2: RuntimeError: boom"
