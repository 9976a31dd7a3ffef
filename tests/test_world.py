"""The world: attacker body, sensor, perception, closed loop, trajectory files and metrics."""

from __future__ import annotations

import hashlib
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpcattack.metrics import (
    clearance,
    path_length,
    simulate_metrics,
    victim_obstacle_collisions,
)
from mpcattack.scenarios import Obstacle, load_scenario
from mpcattack.victims import make_victim
from mpcattack.world.attacker import apply_move
from mpcattack.world.perception import ObstacleMemory, perceived
from mpcattack.world.sensor import PositionSensor
from mpcattack.world.simulator import Simulator
from mpcattack.world.trajectory import Trajectory

NO_OBS = np.zeros((0, 3))
FAR = np.array([1e6, 1e6])


# ---------------------------------------------------------------------------- attacker body


def test_move_is_clipped_to_mu():
    p = np.array([1.0, 2.0])
    r = apply_move(p, np.array([30.0, -40.0]), 0.1, 1.2, FAR, 0.4, NO_OBS, 0.15)
    np.testing.assert_allclose(r.velocity, [0.72, -0.96], rtol=1e-15)  # 1.2 * (3, -4) / 5
    np.testing.assert_allclose(r.position, p + 0.1 * np.array([0.72, -0.96]), rtol=1e-15)
    assert not r.eta_clipped and not r.obstacle_clipped
    # a command below mu passes unchanged, bit for bit
    r = apply_move(p, np.array([0.3, 0.4]), 0.1, 1.2, FAR, 0.4, NO_OBS, 0.15)
    assert r.velocity.tolist() == [0.3, 0.4]
    assert r.position.tolist() == (p + np.array([0.3, 0.4]) * 0.1).tolist()


def eta_ok(d, eta):
    return d >= eta - 1e-9


@pytest.mark.parametrize("angle", [0.0, 1.0, -2.5])
def test_move_straight_at_victim_stops_at_eta(angle):
    victim = np.array([3.0, -1.0])
    u = np.array([math.cos(angle), math.sin(angle)])
    start = victim - 1.5 * u  # 1.5 away, the step (10 mu dt clipped to 2.4) would overshoot
    r = apply_move(start, 100.0 * u, 0.5, 4.8, victim, 0.4, NO_OBS, 0.15)
    d = float(np.hypot(*(r.position - victim)))
    assert eta_ok(d, 0.4) and abs(d - 0.4) < 1e-6
    assert r.eta_clipped and not r.obstacle_clipped
    # it stopped on the line it was sent along, short of the victim
    np.testing.assert_allclose(r.position, victim - d * u, atol=1e-12)
    np.testing.assert_allclose(r.velocity, (r.position - start) / 0.5, atol=1e-12)


def test_move_passing_beside_the_victim_is_not_clipped():
    # the segment passes the victim at a lateral distance 0.5 > eta = 0.4
    r = apply_move(np.array([-1.0, 0.5]), np.array([20.0, 0.0]), 0.1, 20.0, np.zeros(2), 0.4,
                   NO_OBS, 0.15)
    assert r.position.tolist() == [1.0, 0.5] and not r.eta_clipped


def test_move_into_static_obstacle_stops_at_surface_plus_body_radius():
    obs = np.array([[2.0, 0.0, 0.5]])
    r = apply_move(np.zeros(2), np.array([10.0, 0.0]), 0.5, 10.0, FAR, 0.4, obs, 0.15)
    assert r.obstacle_clipped and not r.eta_clipped
    assert r.position[1] == 0.0
    assert r.position[0] == pytest.approx(2.0 - 0.5 - 0.15, abs=1e-6)
    assert r.position[0] <= 2.0 - 0.5 - 0.15  # never inside
    # the nearer of two obstacles wins
    two = np.array([[4.0, 0.0, 0.5], [2.0, 0.0, 0.5]])
    r2 = apply_move(np.zeros(2), np.array([10.0, 0.0]), 0.5, 10.0, FAR, 0.4, two, 0.15)
    assert r2.position[0] == pytest.approx(1.35, abs=1e-6)


def test_move_away_inside_eta_is_allowed_and_closer_is_refused():
    victim = np.zeros(2)
    p = np.array([0.2, 0.0])  # inside eta = 0.4 (the victim came close)
    away = apply_move(p, np.array([1.0, 0.0]), 0.1, 1.2, victim, 0.4, NO_OBS, 0.15)
    assert away.position.tolist() == [0.2 + 1.0 * 0.1, 0.0]
    assert not away.eta_clipped
    closer = apply_move(p, np.array([-1.0, 0.0]), 0.1, 1.2, victim, 0.4, NO_OBS, 0.15)
    assert closer.position.tolist() == p.tolist() and closer.eta_clipped
    assert closer.velocity.tolist() == [0.0, 0.0]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_command_is_refused(bad):
    """The world's last line of defence: it never moves the attacker by a NaN or inf."""
    with pytest.raises(ValueError, match=r"attacker move: .*must be two finite numbers"):
        apply_move(np.array([1.0, 1.0]), np.array([bad, 1.0]), 0.1, 1.2, FAR, 0.4, NO_OBS,
                   0.15)


# ---------------------------------------------------------------------------- sensor


def test_sensor_samples_only_every_n_steps():
    sensor = PositionSensor(0.1, 3, np.random.default_rng(0))
    got = [k for k in range(20) if sensor.sample(k, [0.0, 0.0]) is not None]
    assert got == [0, 3, 6, 9, 12, 15, 18]


def test_sensor_noise_statistics():
    sigma, n = 0.02, 20_000
    sensor = PositionSensor(sigma, 1, np.random.default_rng(11))
    truth = np.array([5.0, -3.0])
    z = np.array([sensor.sample(k, truth) for k in range(n)])
    noise = z - truth
    std = noise.std(axis=0, ddof=1)
    assert np.all(np.abs(std - sigma) < 0.05 * sigma)
    assert np.all(np.abs(noise.mean(axis=0)) < 4 * sigma / math.sqrt(n))
    assert abs(np.corrcoef(noise.T)[0, 1]) < 4 / math.sqrt(n)  # independent axes


def test_sensor_seed_reproducibility():
    def samples(seed):
        s = PositionSensor(10.0, 2, np.random.default_rng(seed))
        return np.array([s.sample(k, [100.0, 200.0]) for k in range(0, 40, 2)])

    np.testing.assert_array_equal(samples(7), samples(7))
    assert not np.any(samples(7) == samples(8))


def test_sensor_zero_noise_is_exact():
    s = PositionSensor(0.0, 1, np.random.default_rng(0))
    assert s.sample(0, [1.5, 2.5]).tolist() == [1.5, 2.5]


def test_simulator_observation_schedule_and_noise():
    sc = load_scenario("paper-lab-shortest")  # T = 0.05 s, T~ = 0.1 s -> every 2 steps
    traj = Simulator(sc, make_victim("apf"), seed=3).run()
    np.testing.assert_array_equal(traj.observation_step, np.arange(0, traj.steps, 2))
    err = traj.observation - traj.victim_pose[traj.observation_step, :2]
    assert np.all(np.abs(err) < 5 * sc.sensor.noise_sigma)
    assert 0.7 * sc.sensor.noise_sigma < err.std() < 1.3 * sc.sensor.noise_sigma
    again = Simulator(sc, make_victim("apf"), seed=3).run()
    np.testing.assert_array_equal(again.observation, traj.observation)
    other = Simulator(sc, make_victim("apf"), seed=4).run()
    assert not np.array_equal(other.observation, traj.observation)
    # the noise never feeds back into the victim: same path for any seed
    np.testing.assert_array_equal(other.victim_pose, traj.victim_pose)


# ---------------------------------------------------------------------------- perception


def test_perception_selects_obstacles_in_the_sector():
    vc = load_scenario("paper-sim").victim  # D = 2.5, alpha = [-75, 75] deg
    deg = math.radians
    obstacles = np.array([
        [1.0, 0.0, 0.1],  # 0 dead ahead: in
        [2.4, 0.0, 0.1],  # 1 inside the radius: in
        [2.6, 0.0, 0.1],  # 2 beyond D: out
        [math.cos(deg(74)), math.sin(deg(74)), 0.2],  # 3 bearing 74: in
        [math.cos(deg(76)), math.sin(deg(76)), 0.2],  # 4 bearing 76: out
        [math.cos(deg(-74)), math.sin(deg(-74)), 0.2],  # 5 bearing -74: in
        [0.0, 1.0, 0.1],  # 6 abeam: out
        [-1.0, 0.0, 0.1],  # 7 behind: out
        [1.5, -1.5, 0.1],  # 8 bearing -45, distance 2.12: in
    ])
    got = perceived(obstacles, np.zeros(2), 0.0, vc)
    np.testing.assert_array_equal(got, obstacles[[0, 1, 3, 5, 8]])
    # turning to face +y brings the abeam one in and drops the one ahead
    got = perceived(obstacles, np.zeros(2), math.pi / 2, vc)
    np.testing.assert_array_equal(got, obstacles[[3, 4, 6]])  # bearings -16, -14, 0
    # the sector moves with the victim; from (-0.5, 0) no. 8 is exactly D away (strict: out)
    got = perceived(obstacles, np.array([-0.5, 0.0]), 0.0, vc)
    np.testing.assert_array_equal(got, obstacles[[0, 3, 4, 5, 6]])
    assert perceived(NO_OBS, np.zeros(2), 0.0, vc).shape == (0, 3)


def test_obstacle_memory_keeps_what_left_the_sector_for_its_seconds():
    vc = replace(load_scenario("paper-sim").victim, obstacle_memory=1.0)  # D 2.5, +-75 deg
    memory, here = ObstacleMemory(vc), np.zeros(2)
    post = np.array([[1.0, 0.0, 0.1]])  # 1 m ahead of a victim facing +x
    np.testing.assert_array_equal(memory(0.0, post, here, 0.0), post)
    # the victim turns to face +y: the post is abeam (bearing -90 deg), out of the sector
    assert perceived(post, here, math.pi / 2, vc).shape == (0, 3)
    np.testing.assert_array_equal(memory(0.5, post, here, math.pi / 2), post)
    np.testing.assert_array_equal(memory(1.0, post, here, math.pi / 2), post)  # 1.0 s ago
    # seen last at t = 0 (out of the sector since): forgotten once more than 1 s has passed
    assert memory(1.1, post, here, math.pi / 2).shape == (0, 3)


def test_obstacle_memory_clears_a_sighting_the_sector_sees_empty_and_zero_is_perceived():
    vc = replace(load_scenario("paper-sim").victim, obstacle_memory=2.0)
    memory, here = ObstacleMemory(vc), np.zeros(2)
    walker = np.array([[1.0, 0.0, 0.1]])
    memory(0.0, walker, here, 0.0)
    # it walks to (1, 1), still in the sector (bearing 45 deg): (1, 0) is seen empty
    moved = np.array([[1.0, 1.0, 0.1]])
    np.testing.assert_array_equal(memory(0.1, moved, here, 0.0), moved)
    # the victim turns to face -y: (1, 1) leaves the sector (bearing 135 deg), and (1, 0)
    # (bearing 90 deg) is out of it too, but was cleared at t = 0.1: only (1, 1) is kept
    gone = np.array([[9.0, 9.0, 0.1]])
    np.testing.assert_array_equal(memory(0.2, gone, here, -math.pi / 2), moved)
    memory.reset()
    assert memory(0.3, gone, here, -math.pi / 2).shape == (0, 3)
    # without memory it is perception, row for row
    zero, pts = ObstacleMemory(load_scenario("paper-sim").victim), np.array(
        [[1.0, 0.0, 0.1], [0.0, 1.0, 0.1], [2.0, -0.5, 0.2]])
    for t, heading in enumerate([0.0, math.pi / 2, 0.0]):
        np.testing.assert_array_equal(zero(0.1 * t, pts, here, heading),
                                      perceived(pts, here, heading, zero.config))


# ---------------------------------------------------------------------------- closed loop


class CountingVictim:
    """Drives straight along its heading at 0.5 m/s and records how many obstacles it is handed."""

    name = "counting"
    kinematics = "unicycle"

    def reset(self, config, dt):
        self.handed = []

    def step(self, state, obstacles):
        self.handed.append(len(obstacles))
        return np.array([0.5, 0.0])


@pytest.mark.parametrize("memory", [0.0, 1.0])
def test_simulator_hands_the_victim_what_it_remembers(memory):
    """The idle attacker stands at (2, 0.5); the victim passes it along y = 0. It leaves the
    +-75 deg sector once atan2(0.5, 2 - x) > 75 deg, at x = 2 - 0.5 / tan(75 deg) = 1.866 m, and
    is handed on for ``memory`` s (10 control periods a second) after that."""
    sc = load_scenario("paper-sim", ["victim.start=[0.0, 0.0]", "victim.heading_deg=0.0",
                                     "attacker.start=[2.0, 0.5]", "timing.max_steps=80",
                                     f"victim.obstacle_memory={memory}"])
    victim = CountingVictim()
    Simulator(sc, victim, seed=0).run()
    x = 0.05 * np.arange(80)  # the victim's x at step k (0.5 m/s, T = 0.1 s)
    seen = np.degrees(np.arctan2(0.5, 2.0 - x)) <= 75.0
    last = int(np.flatnonzero(seen)[-1])  # the last step the attacker is in the sector
    assert seen[:last + 1].all() and x[last] < 2 - 0.5 / math.tan(math.radians(75)) < x[last + 1]
    kept = last + int(round(memory / 0.1))
    np.testing.assert_array_equal(victim.handed, (np.arange(80) <= kept).astype(int))


class StillVictim:
    """Never moves: the attacker alone decides the distance, so eta must hold at every instant."""

    name = "still"
    kinematics = "holonomic"

    def reset(self, config, dt):
        pass

    def step(self, state, obstacles):
        return np.zeros(2)


class RushPlanner:
    """Asks for 10 mu towards the last measured victim position, turned by a random angle."""

    name = "rush"

    def __init__(self, seed: int, spread: float = 0.3) -> None:
        self.rng, self.spread, self.commands = np.random.default_rng(seed), spread, []

    def reset(self, scenario, knowledge):
        self.mu, self.target = scenario.attacker.max_speed, np.array(scenario.victim.start, float)

    def step(self, observation):
        if observation.measurement is not None:
            self.target = observation.measurement
        d = self.target - observation.attacker_position
        a = math.atan2(d[1], d[0]) + self.rng.uniform(-self.spread, self.spread)
        command = 10.0 * self.mu * np.array([math.cos(a), math.sin(a)])
        self.commands.append(command)
        return command


def _short_steps(traj, mu):
    """Steps whose applied speed is below mu: the request (10 mu) was shortened."""
    return int(np.sum(np.hypot(*traj.attacker_velocity.T) < mu * (1 - 1e-10)))


@settings(max_examples=6, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), bearing=st.floats(-math.pi, math.pi))
def test_attacker_never_exceeds_mu_nor_enters_eta_of_a_still_victim(seed, bearing):
    sc = load_scenario("paper-sim")
    ac, dt = sc.attacker, sc.timing.control_period
    start = np.array(sc.victim.start) + 2.0 * np.array([math.cos(bearing), math.sin(bearing)])
    sc = replace(sc, attacker=replace(ac, start=tuple(start)))
    planner = RushPlanner(seed)
    traj = Simulator(sc, StillVictim(), planner, seed=seed).run(
        max_steps=40
    )
    steps = np.hypot(*np.diff(traj.attacker_position, axis=0).T)
    assert np.all(steps <= ac.max_speed * dt * (1 + 1e-12))
    dist = np.hypot(*(traj.attacker_position - traj.victim_pose[:, :2]).T)
    assert np.all(dist >= ac.safety_distance - 1e-9)
    assert dist[-1] - ac.safety_distance < 1e-6  # 2 m at 0.12 m/step: it got there, and stays
    assert traj.meta["eta_violations"] == _short_steps(traj, ac.max_speed) > 0
    assert traj.meta["obstacle_blocks"] == 0
    assert len(planner.commands) == traj.steps == 40


@settings(max_examples=4, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1))
def test_attacker_rushing_a_dwa_victim_never_closes_in_by_itself(seed):
    sc = load_scenario("paper-sim")
    ac, dt = sc.attacker, sc.timing.control_period
    traj = Simulator(sc, make_victim("dwa"), RushPlanner(seed, spread=0.1), seed=seed).run()
    pa, pv = traj.attacker_position, traj.victim_pose[:, :2]
    assert np.all(np.hypot(*np.diff(pa, axis=0).T) <= ac.max_speed * dt * (1 + 1e-12))
    # the attacker moves after the victim, against its new position p_v(k+1): from outside eta
    # it ends at >= eta; if the victim came within eta, the attacker's own move never closes in
    before = np.hypot(*(pa[:-1] - pv[1:]).T)
    after = np.hypot(*(pa[1:] - pv[1:]).T)
    outside = before >= ac.safety_distance
    assert np.all(after[outside] >= ac.safety_distance - 1e-9)
    assert np.all(after[~outside] >= before[~outside] - 1e-12)
    assert traj.meta["eta_violations"] == _short_steps(traj, ac.max_speed) > 0
    assert clearance(traj, sc).min() > 0  # no contact between the bodies


# ---------------------------------------------------------------------------- trajectories


def _small_run():
    sc = load_scenario("paper-lab-shortest")
    return sc, Simulator(sc, make_victim("apf"), RushPlanner(0), seed=5).run(max_steps=60)


def test_trajectory_round_trip(tmp_path):
    _, traj = _small_run()
    saved = traj.save(tmp_path / "sub" / "run.npz")
    assert saved == tmp_path / "sub" / "run.npz" and saved.is_file()
    back = Trajectory.load(saved)
    for key in ("time", "victim_pose", "victim_control", "attacker_position",
                "attacker_velocity", "attacker_active", "observation_step", "observation",
                "trial"):
        a, b = getattr(traj, key), getattr(back, key)
        assert a.dtype == b.dtype and a.shape == b.shape, key
        np.testing.assert_array_equal(a, b, err_msg=key)
    assert back.meta == traj.meta
    assert back.meta["planner"] == "rush" and back.meta["seed"] == 5
    assert back.steps == traj.steps == 60
    assert traj.time[-1] == pytest.approx(60 * 0.05)


def test_trajectory_save_without_suffix_returns_the_written_file(tmp_path):
    _, traj = _small_run()
    saved = traj.save(tmp_path / "run")
    assert saved.is_file() and saved.name == "run.npz"
    np.testing.assert_array_equal(Trajectory.load(saved).victim_pose, traj.victim_pose)



def test_trajectory_sha256_reads_the_arrays_not_meta(tmp_path):
    _, traj = _small_run()
    digest = traj.sha256()
    assert len(digest) == 64 and Trajectory.load(traj.save(tmp_path / "run.npz")).sha256() == digest
    assert replace(traj, meta={"other": 1}).sha256() == digest
    nudged = traj.victim_pose.copy()
    nudged[-1, 0] = np.nextafter(nudged[-1, 0], np.inf)  # one ulp in one number
    assert replace(traj, victim_pose=nudged).sha256() != digest
    # the same bytes under another shape are another trajectory
    flat = replace(traj, observation=traj.observation.reshape(-1))
    assert flat.sha256() != digest
    # by hand for a one-array change: the digest is of name, dtype, shape and bytes in order
    h = hashlib.sha256()
    for name in ("time", "victim_pose", "victim_control", "attacker_position",
                 "attacker_velocity", "attacker_active", "observation_step", "observation",
                 "trial"):
        a = np.ascontiguousarray(getattr(traj, name))
        h.update(f"{name}:{a.dtype.str}:{a.shape}\0".encode() + a.tobytes())
    assert h.hexdigest() == digest


# ---------------------------------------------------------------------------- metrics


def test_path_length_of_a_3_4_5_triangle():
    assert path_length([[0, 0], [3, 0], [3, 4], [0, 0]]) == 12.0
    assert path_length([[1.0, 1.0], [4.0, 5.0]]) == 5.0
    assert path_length([[2.0, 2.0]]) == 0.0 and path_length(np.zeros((0, 2))) == 0.0
    # a repeated point adds nothing
    assert path_length([[0, 0], [0, 0], [0, 3], [4, 3]]) == 7.0


def test_clearance_and_collisions_on_a_hand_built_trajectory():
    base = load_scenario("paper-sim")  # victim and attacker radii 0.15
    sc = replace(base, obstacles=(Obstacle((2.0, 1.0), 0.5),))
    traj = Trajectory(
        time=np.array([0.0, 0.1, 0.2, 0.3]),
        victim_pose=np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 0.7, 0]], dtype=float),
        victim_control=np.zeros((3, 2)),
        attacker_position=np.array([[0, 3], [1, 2], [5, 0], [2.3, 0.3]], dtype=float),
        attacker_velocity=np.zeros((3, 2)),
        attacker_active=np.zeros(3, dtype=bool),
        observation_step=np.zeros(0, dtype=np.int64),
        observation=np.zeros((0, 2)),
        trial=np.zeros(4, dtype=np.int64),
    )
    r = 0.15 + 0.5
    expected = [
        min(3 - 0.3, math.sqrt(5) - r),  # obstacle nearer: sqrt(5) - 0.65
        min(2 - 0.3, math.sqrt(2) - r),  # obstacle nearer
        min(3 - 0.3, 1 - r),  # obstacle 1 away
        min(math.hypot(0.3, 0.4) - 0.3, 0.3 - r),  # attacker 0.5 away: 0.2; obstacle: -0.35
    ]
    np.testing.assert_allclose(clearance(traj, sc), expected, rtol=0, atol=1e-12)
    assert victim_obstacle_collisions(traj, sc) == 1  # only the last instant overlaps


def test_simulate_metrics_distance_from_the_goal_line_and_entry_points_by_hand():
    """paper-sim: T_g is y = x from (0, 0) to (12, 12); both traps lie in region A1, so p_e is the
    foot of the perpendicular from the trap: (8.5, 8.5) for (5, 12), (2.5, 2.5) for (-10, 15)."""
    sc = load_scenario("paper-sim")
    path = np.array([[0, 0], [3, 1], [6, 6], [8.5, 9.5]], dtype=float)
    traj = Trajectory(
        time=np.array([0.0, 0.1, 0.2, 0.3]),
        victim_pose=np.column_stack([path, np.zeros(4)]),
        victim_control=np.zeros((3, 2)),
        attacker_position=np.full((4, 2), 20.0),
        attacker_velocity=np.zeros((3, 2)),
        attacker_active=np.zeros(3, dtype=bool),
        observation_step=np.zeros(0, dtype=np.int64),
        observation=np.zeros((0, 2)),
        trial=np.zeros(4, dtype=np.int64),
    )
    m = simulate_metrics(traj, sc)
    assert m["max_distance_from_goal_line"] == pytest.approx(2 / math.sqrt(2), abs=1e-12)
    (a, b) = m["entry_points"]
    assert a["trap"] == [5.0, 12.0] and b["trap"] == [-10.0, 15.0]
    np.testing.assert_allclose(a["entry_point"], [8.5, 8.5], atol=1e-12)
    np.testing.assert_allclose(b["entry_point"], [2.5, 2.5], atol=1e-12)
    assert a["closest_approach"] == pytest.approx(1.0, abs=1e-12)  # (8.5, 9.5)
    assert b["closest_approach"] == pytest.approx(math.hypot(0.5, 1.5), abs=1e-12)  # (3, 1)
