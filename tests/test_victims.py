"""The built-in DWA and APF victims and the victim plug-in, run in the closed loop."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mpcattack.errors import InputError
from mpcattack.geometry import in_detection_area
from mpcattack.metrics import clearance, path_length
from mpcattack.scenarios import PRESETS, Obstacle, load_scenario, sensing
from mpcattack.study.reachability import reachability, settled_command
from mpcattack.victims import VictimState, make_victim
from mpcattack.world.simulator import Simulator

ROOT = Path(__file__).resolve().parents[1]
KINDS = ("dwa", "apf")


def _no_attacker(sc):
    """The attacker body parked far out of every detection sector."""
    far = 1e3 * sc.victim.detection_radius
    return replace(sc, attacker=replace(sc.attacker, start=(far, far)))


def _free(name):
    return replace(_no_attacker(load_scenario(name)), obstacles=())


def _straight(sc):
    return math.dist(sc.victim.start, sc.victim.goal)


def _run(sc, kind, seed=0):
    return Simulator(sc, make_victim(kind), seed=seed).run()


def _final_gap(sc, traj):
    return math.dist(traj.victim_pose[-1, :2], sc.victim.goal)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name", PRESETS)
def test_reaches_goal_in_every_preset(name, kind):
    sc = _no_attacker(load_scenario(name))
    traj = _run(sc, kind)
    assert traj.meta["outcome"] == "goal"
    assert _final_gap(sc, traj) <= sc.victim.goal_tolerance
    assert clearance(traj, sc).min() > 0  # no contact with the shipped obstacles


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name", PRESETS)
def test_obstacle_free_path_length_bounds(name, kind):
    sc = _free(name)
    traj = _run(sc, kind)
    assert traj.meta["outcome"] == "goal"
    length, line = path_length(traj.victim_pose[:, :2]), _straight(sc)
    assert line - 2 * sc.victim.goal_tolerance <= length <= 1.1 * line
    # it stopped at the first instant inside the tolerance: one step earlier it was outside
    assert math.dist(traj.victim_pose[-2, :2], sc.victim.goal) > sc.victim.goal_tolerance


def _blocked(name):
    """The preset without its obstacles, one obstacle at the middle of the start-goal segment."""
    sc = _free(name)
    mid = tuple((np.add(sc.victim.start, sc.victim.goal) / 2).tolist())
    radius = 0.2 if sc.length_unit == "m" else 80.0  # paper-sim 0.2 m; lab: the shipped 80 px
    return replace(sc, obstacles=(Obstacle(mid, radius),))


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name", PRESETS)
def test_goes_around_an_obstacle_on_the_straight_path(name, kind):
    sc = _blocked(name)
    traj = _run(sc, kind)
    assert traj.meta["outcome"] == "goal"
    assert clearance(traj, sc).min() > 0
    # it passed the obstacle: projected on the start-goal line, it went beyond the midpoint,
    # and where it did, its centre was off the line by more than the two radii
    start, goal = np.array(sc.victim.start), np.array(sc.victim.goal)
    u = (goal - start) / np.linalg.norm(goal - start)
    rel = traj.victim_pose[:, :2] - np.array(sc.obstacles[0].position)
    along, across = rel @ u, rel @ np.array([-u[1], u[0]])
    k = int(np.argmax(along >= 0))
    assert along[-1] > 0 and abs(across[k]) > sc.obstacles[0].radius + sc.victim.radius
    # and the obstacle changed the run
    free = _run(_free(name), kind)
    assert len(free.victim_pose) != len(traj.victim_pose) or not np.array_equal(
        free.victim_pose, traj.victim_pose
    )


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name", ["paper-sim", "paper-lab-shortest"])
def test_obstacle_outside_the_sector_changes_nothing(name, kind):
    """With a sector (the holonomic victim's motion-facing variant for the APF)."""
    free = _free(name)
    free = replace(free, victim=replace(free.victim,
                                        holonomic_detection_angle=free.victim.detection_angle))
    start, goal = np.array(free.victim.start), np.array(free.victim.goal)
    u = (goal - start) / np.linalg.norm(goal - start)
    D = free.victim.detection_radius
    behind = replace(free, obstacles=(Obstacle(tuple(start - 0.5 * D * u), 0.05 * D),))
    ref, traj = _run(free, kind), _run(behind, kind)
    # the obstacle is within range at the start (0.5 D) but never inside the angle range
    obs = np.array(behind.obstacles[0].position)
    inside = [
        in_detection_area(obs, p[:2], p[2], D, free.victim.detection_angle)
        for p in traj.victim_pose
    ]
    assert not any(inside)
    np.testing.assert_array_equal(traj.victim_pose, ref.victim_pose)
    np.testing.assert_array_equal(traj.victim_control, ref.victim_control)

    # the same obstacle beside the path, inside the sector for a while, changes the run
    left = np.array([-u[1], u[0]])
    beside = start + 0.5 * (goal - start) + 0.3 * D * left
    side = replace(free, obstacles=(Obstacle(tuple(beside), 0.05 * D),))
    other = _run(side, kind)
    assert other.meta["outcome"] == "goal"
    assert len(other.victim_pose) != len(ref.victim_pose) or not np.array_equal(
        other.victim_pose, ref.victim_pose
    )


@pytest.mark.parametrize("name", ["paper-sim", "paper-lab-shortest"])
def test_a_holonomic_victim_senses_behind_it_by_default(name):
    """The APF victim's default area is the full circle: the obstacle behind its start (0.5 D)
    that a sector never sees is inside it, and changes the run."""
    free = _free(name)
    start, goal = np.array(free.victim.start), np.array(free.victim.goal)
    u = (goal - start) / np.linalg.norm(goal - start)
    D = free.victim.detection_radius
    obs = start - 0.5 * D * u
    behind = replace(free, obstacles=(Obstacle(tuple(obs), 0.05 * D),))
    ref, traj = _run(free, "apf"), _run(behind, "apf")
    assert in_detection_area(obs, traj.victim_pose[0, :2], traj.victim_pose[0, 2], D,
                             sensing(free, "holonomic").victim.detection_angle)
    assert len(traj.victim_pose) != len(ref.victim_pose) or not np.array_equal(
        traj.victim_pose, ref.victim_pose)


class _Rush:
    """Attacker planner driving at the victim's last measured position at 10 mu."""

    name = "rush"

    def reset(self, scenario, knowledge):
        self.mu, self.target = scenario.attacker.max_speed, np.array(scenario.victim.start, float)

    def step(self, observation):
        if observation.measurement is not None:
            self.target = observation.measurement
        d = self.target - observation.attacker_position
        return 10 * self.mu * d / max(np.hypot(*d), 1e-12)


def _limit_runs(name):
    sc = load_scenario(name)
    yield sc, None
    yield _blocked(name), None
    near = replace(sc, attacker=replace(sc.attacker, start=tuple(
        np.add(sc.victim.start, sc.victim.goal) / 2)))
    yield near, _Rush()


@pytest.mark.parametrize("name", ["paper-sim", "paper-lab-shortest"])
def test_dwa_control_within_limits(name):
    for sc, planner in _limit_runs(name):
        vc, dt = sc.victim, sc.timing.control_period
        traj = Simulator(sc, make_victim("dwa"), planner=planner, seed=1).run()
        u = traj.victim_control
        v, w = u[:, 0], u[:, 1]
        assert np.all(v >= 0) and np.all(v <= vc.max_speed)
        assert np.all(np.abs(w) <= vc.max_yaw_rate)
        du = np.diff(np.vstack([[0.0, 0.0], u]), axis=0)  # the run starts at rest
        assert np.all(np.abs(du[:, 0]) <= vc.dwa.max_accel * dt * (1 + 1e-9))
        assert np.all(np.abs(du[:, 1]) <= vc.dwa.max_yaw_accel * dt * (1 + 1e-9))


def test_dwa_brake_respects_the_yaw_acceleration_limit():
    sc = load_scenario("paper-sim")
    vc, dt = sc.victim, sc.timing.control_period
    dwa = make_victim("dwa")
    dwa.reset(vc, dt)
    # an obstacle touching the body: nothing in the window is admissible -> brake
    state = VictimState(np.array([0.0, 0.0]), 0.0, np.array([0.4, vc.max_yaw_rate]))
    u = dwa.step(state, np.array([[0.2, 0.0, 0.1]]))
    assert u[0] == pytest.approx(0.4 - vc.dwa.max_accel * dt)
    assert u[1] == pytest.approx(vc.max_yaw_rate - vc.dwa.max_yaw_accel * dt)
    # from a slow turn it stops turning in one step
    slow = VictimState(np.array([0.0, 0.0]), 0.0, np.array([0.05, 0.1]))
    assert dwa.step(slow, np.array([[0.2, 0.0, 0.1]])).tolist() == [0.0, 0.0]


@pytest.mark.parametrize("name", PRESETS)
def test_apf_speed_and_acceleration_bounded(name):
    for sc, planner in _limit_runs(name):
        vc, dt = sc.victim, sc.timing.control_period
        traj = Simulator(sc, make_victim("apf"), planner=planner, seed=1).run()
        u = traj.victim_control
        assert np.all(np.hypot(*u.T) <= vc.max_speed * (1 + 1e-12))
        du = np.diff(np.vstack([[0.0, 0.0], u]), axis=0)
        assert np.all(np.hypot(*du.T) <= vc.apf.max_accel * dt * (1 + 1e-12))


def test_dwa_drives_exactly_straight_when_heading_at_the_goal():
    sc = _free("paper-sim")  # start (0, 0), heading 45 deg, goal (12, 12)
    traj = _run(sc, "dwa")
    assert traj.meta["outcome"] == "goal"
    assert np.all(traj.victim_control[:, 1] == 0.0)
    assert np.all(traj.victim_pose[:, 2] == sc.victim.heading)
    # along the x axis the path is exactly on the axis
    axis = replace(sc, victim=replace(sc.victim, start=(0.0, 0.0), heading=0.0, goal=(10.0, 0.0)))
    traj = _run(axis, "dwa")
    assert traj.meta["outcome"] == "goal"
    assert np.all(traj.victim_control[:, 1] == 0.0) and np.all(traj.victim_pose[:, 1] == 0.0)


def test_dwa_single_step_from_rest_heading_at_goal_is_straight_acceleration():
    sc = load_scenario("paper-sim")
    vc, dt = sc.victim, sc.timing.control_period
    dwa = make_victim("dwa")
    dwa.reset(vc, dt)
    u = dwa.step(VictimState(np.array(vc.start), vc.heading, np.zeros(2)), np.zeros((0, 3)))
    assert u.tolist() == [vc.dwa.max_accel * dt, 0.0]  # top of the speed window, no turn


# ---------------------------------------------------------------------------- plug-in victims


@pytest.fixture
def repo_on_path(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))


@pytest.mark.parametrize("name", ["paper-sim", "paper-lab-shortest"])
def test_plugin_victim_reaches_goal_in_hand_computed_steps(name, repo_on_path):
    sc = _free(name)
    victim = make_victim("tests.plugin_victim:StraightVictim")
    traj = Simulator(sc, victim, seed=0).run()
    L, tol = _straight(sc), sc.victim.goal_tolerance
    vT = sc.victim.max_speed * sc.timing.control_period
    # after k steps the distance left is L - k v T; the first k with L - k v T <= tol
    expected = math.ceil((L - tol) / vT)
    assert abs((L - tol) / vT - round((L - tol) / vT)) > 1e-3  # not a rounding knife-edge
    assert traj.meta["outcome"] == "goal" and traj.meta["victim"] == "straight"
    assert traj.steps == expected
    gap = _final_gap(sc, traj)
    assert L - expected * vT == pytest.approx(gap, abs=1e-9 * L)
    # holonomic: the heading is the motion direction, the path is the straight segment
    dx, dy = np.subtract(sc.victim.goal, sc.victim.start)
    direction = math.atan2(dy, dx)
    np.testing.assert_allclose(traj.victim_pose[1:, 2], direction, atol=1e-12)
    assert path_length(traj.victim_pose[:, :2]) == pytest.approx(expected * vT, rel=1e-12)


@pytest.mark.parametrize("spec", ["nomodule:X", "tests.plugin_victim:Nope", "foo", ":X", "tests:"])
def test_bad_victim_specs_raise_input_error(spec, repo_on_path):
    with pytest.raises(InputError, match="^victim: "):
        make_victim(spec)


def test_plugin_without_protocol_is_rejected(repo_on_path):
    with pytest.raises(InputError, match="must define reset"):
        make_victim("tests.plugin_victim:NotAVictim")
    with pytest.raises(InputError, match="^victim: "):
        make_victim("tests.plugin_victim:np")  # not callable


def test_apf_settled_command_is_the_khatib_closed_form():
    """Obstacle dead ahead, goal far ahead, no vortex: the settled command is
    sat(v_max - k_rep (1/rho - 1/D) / rho^2) along the heading, by hand."""
    sc = load_scenario("paper-sim")
    v = replace(sc.victim, goal=(100.0, 0.0), apf=replace(sc.victim.apf, vortex_gain=0.0))
    victim = make_victim("apf")
    victim.reset(v, sc.timing.control_period)
    for centre in (1.2, 2.0, 2.4):
        u = settled_command(victim, np.zeros(2), 0.0, [centre, 0.0, 0.15], v.max_speed)
        rho = centre - 0.15 - v.radius
        k_rep = v.apf.repulsion_gain * v.max_speed * v.detection_radius**3
        ux = v.max_speed - k_rep * (1 / rho - 1 / v.detection_radius) / rho**2
        assert u == pytest.approx([float(np.clip(ux, -v.max_speed, v.max_speed)), 0.0], abs=1e-9)


def test_apf_reachability_counts_the_static_obstacles_the_victim_perceives():
    """Victim held at p_e = (8.5, 8.5) facing trap (5, 12) (psi = 135 deg), no vortex. A static
    obstacle (radius 0.1) 1.5 m dead ahead is perceived: rho = 1.5 - 0.1 - 0.15 = 1.25 m, Khatib
    repulsion R = k_rep (1/rho - 1/D) / rho^2 = 1.2 m/s backward with k_rep = 0.5 * 0.6 * 2.5^3,
    beside the saturated attraction 0.6 m/s square to psi (region A1); their sum saturated to
    0.6 m/s has a forward share -0.6 R / sqrt(R^2 + 0.6^2). One 1.5 m behind is not perceived,
    and changes nothing."""
    base = load_scenario("paper-sim")
    base = replace(base, victim=replace(base.victim, apf=replace(base.victim.apf,
                                                                 vortex_gain=0.0)))
    psi = np.radians(135.0)
    ahead = np.array([8.5, 8.5]) + 1.5 * np.array([np.cos(psi), np.sin(psi)])
    behind = np.array([8.5, 8.5]) - 1.5 * np.array([np.cos(psi), np.sin(psi)])
    trap = np.array([5.0, 12.0])

    def run(*obstacles):
        sc = replace(base, obstacles=tuple(Obstacle(tuple(o), 0.1) for o in obstacles))
        return reachability(sc, make_victim("apf"), trap, n_distance=6, n_bearing=11)

    free, front, back = run(), run(ahead), run(behind)
    assert (free["statics_seen"], front["statics_seen"], back["statics_seen"]) == (0, 1, 0)
    assert free["forward_without_attacker"] == pytest.approx(0.0, abs=1e-12)
    r = 4.6875 * (1 / 1.25 - 1 / 2.5) / 1.25**2
    assert r == pytest.approx(1.2)
    assert front["forward_without_attacker"] == pytest.approx(-0.6 * r / math.hypot(r, 0.6),
                                                              rel=1e-9)
    assert back == free
    assert free["clear"] and front["clear"]
    assert not run([8.5, 8.6])["clear"]  # 0.1 m from the victim: its body overlaps the obstacle
    # the same victim moved 1 m to the right of the line sees the obstacle off its centre line
    sc = replace(base, obstacles=(Obstacle(tuple(ahead), 0.1),))
    shifted = reachability(sc, make_victim("apf"), trap, offset=1.0, n_distance=6,
                           n_bearing=11)
    np.testing.assert_allclose(shifted["at"], [8.5 + np.sin(psi), 8.5 - np.cos(psi)], atol=1e-12)
    assert shifted["statics_seen"] == 1


def test_apf_without_vortex_cannot_be_pushed_toward_a_trap_square_to_its_goal():
    """At p_e (Definition 1, region A1) the trap direction is square to the victim's goal line,
    so the attraction has no share along it, and a perceived attacker (|bearing| <= 75 deg)
    repels with a backward share of cos(bearing) > 0: no settled forward speed is positive."""
    sc = load_scenario("paper-sim")
    sc = replace(sc, victim=replace(sc.victim, apf=replace(sc.victim.apf, vortex_gain=0.0)))
    for trap in sc.attack.traps:
        r = reachability(sc, make_victim("apf"), np.asarray(trap), n_distance=6, n_bearing=11)
        assert r["goal_off_trap_deg"] == pytest.approx(90.0, abs=1e-9)
        assert r["forward"] <= 1e-12
        assert r["error_deg"] >= 90.0 - 1e-9
