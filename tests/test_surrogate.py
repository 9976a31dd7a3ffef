"""The CasADi surrogate of f^: equality with the model, exact derivatives, the sector gate and the
go-to-goal fallback outside it."""

from __future__ import annotations

import math
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from mpcattack.model.avoidance import AvoidanceModel
from mpcattack.model.features import q_in
from mpcattack.model.surrogate import to_casadi

T = 0.1  # sensor period, s
D = 2.5  # detection radius
LO, HI = -1.2, 1.4  # an asymmetric sector, rad, so that the two edges are told apart
GOAL = (12.0, 12.0)
SHARPNESS = 20.0  # to_casadi's default
GRID = {"C": [1.0, 10.0], "epsilon": [0.05], "gamma": [0.1, 0.3]}


def _synthetic(n: int, seed: int):
    rng = np.random.default_rng(seed)
    q = np.column_stack([
        rng.uniform(-1, 1, n), rng.uniform(0.3, 0.6, n), rng.uniform(-1, 1, n),
        rng.normal(0, 0.3, n), rng.uniform(0.5, 2.5, n), rng.uniform(-1.2, 1.2, n),
    ])
    theta_dev, v, _, a, d, b = q.T
    ds = T * (v + 0.5 * a * T) * (1 - 0.3 * np.exp(-d) * (1 + np.cos(b)) / 2)
    dth = -0.6 * np.sin(b) * np.exp(-0.5 * d) - 0.3 * np.sin(theta_dev)
    return q, np.column_stack([ds, dth]) + rng.normal(0, [0.002, 0.01], (n, 2))


@pytest.fixture(scope="module")
def model():
    return AvoidanceModel(
        param_grid=GRID, kinematics="unicycle", detection_radius=D, detection_angle=(LO, HI),
        goal=GOAL, sensor_period=T,
    ).fit(*_synthetic(150, seed=0))


@pytest.fixture(scope="module")
def sur(model):
    return to_casadi(model)


@pytest.fixture(scope="module")
def model_holonomic(model):
    """The same data fitted as a holonomic victim's (its displacement along the new heading)."""
    return replace(model, kinematics="holonomic").fit(*_synthetic(150, seed=0))


@pytest.fixture(scope="module")
def sur_holonomic(model_holonomic):
    return to_casadi(model_holonomic)


def sigmoid(z):
    return 1.0 / (1.0 + np.exp(-z))


def unit(a):
    return np.column_stack([np.cos(a), np.sin(a)])


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def states(n: int, seed: int):
    """Random victim poses (n, 3) and velocity states [v, omega, a] (n, 3)."""
    rng = np.random.default_rng(seed)
    pose = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-3, 3, n),
                            rng.uniform(-np.pi, np.pi, n)])
    vel = np.column_stack([rng.uniform(0.3, 0.6, n), rng.uniform(-1, 1, n),
                           rng.normal(0, 0.3, n)])
    return pose, vel


def place(pose, distance, bearing):
    """Attacker positions at ``distance`` and ``bearing`` (relative to the heading) from pose."""
    return pose[:, :2] + np.asarray(distance)[:, None] * unit(pose[:, 2] + bearing)


def run(f: ca.Function, *args):
    """Evaluate a CasADi function on n stacked points: each arg (n, k); returns [(n, m), ...]."""
    n = len(args[0])
    out = f.map(n)(*[np.asarray(a, dtype=float).T for a in args])
    out = out if isinstance(out, tuple | list) else [out]
    return [np.asarray(o).T for o in out]


def step(s, pose, vel, p_a):
    next_pose, next_vel = run(s.step, pose, vel, p_a)
    return next_pose, next_vel


# ---- Q_out equals the model --------------------------------------------------------------------
@pytest.mark.parametrize("kinematics", ["unicycle", "holonomic"])
def test_q_out_equals_model_predict(model, model_holonomic, sur, sur_holonomic, kinematics):
    model = model if kinematics == "unicycle" else model_holonomic
    sur = _pick(kinematics, sur, sur_holonomic)
    n = 1000
    rng = np.random.default_rng(11)
    pose, vel = states(n, seed=10)
    dist = rng.uniform(0.05, D, n)
    bearing = rng.uniform(LO, HI, n)
    p_a = place(pose, dist, bearing)
    expected = model.predict(q_in(pose[:, :2], pose[:, 2], vel[:, :2], vel[:, 2], p_a, GOAL))
    (got,) = run(sur.q_out, pose, vel, p_a)
    assert got.shape == (n, 2)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-8)
    assert sur.n_centres == sum(model.n_support_vectors)


def test_q_out_has_no_branch_cut(sur):
    """Headings just either side of +-pi give the same prediction (features through sin/cos)."""
    pose_a = np.array([[1.0, 2.0, np.pi - 1e-9]])
    pose_b = np.array([[1.0, 2.0, -np.pi + 1e-9]])
    vel = np.array([[0.5, 0.1, 0.0]])
    p_a = np.array([[0.0, 2.1]])
    (a,) = run(sur.q_out, pose_a, vel, p_a)
    (b,) = run(sur.q_out, pose_b, vel, p_a)
    np.testing.assert_allclose(a, b, atol=1e-7)


# ---- exact derivatives -------------------------------------------------------------------------
def _step_graph(s):
    z = ca.SX.sym("z", 8)
    next_pose, next_vel = s.step(z[:3], z[3:6], z[6:])
    out = ca.vertcat(next_pose, next_vel)
    return ca.Function("f", [z], [out]), ca.Function("J", [z], [ca.jacobian(out, z)])


@pytest.mark.parametrize("kinematics", ["unicycle", "holonomic"])
def test_jacobian_matches_finite_differences(kinematics, sur, sur_holonomic):
    s = sur if kinematics == "unicycle" else sur_holonomic
    f, jac = _step_graph(s)
    pose, vel = states(6, seed=21)
    # deep inside, on the radius, on each edge, outside the radius, behind
    dist = np.array([1.0, D, 1.5, 1.5, 3.5, 1.2])
    bearing = np.array([0.2, 0.1, HI, LO, 0.0, np.pi])
    p_a = place(pose, dist, bearing)
    h = 1e-6
    for z0 in np.column_stack([pose, vel, p_a]):
        analytic = np.asarray(jac(z0))
        fd = np.column_stack([
            (np.asarray(f(z0 + h * e)) - np.asarray(f(z0 - h * e))).ravel() / (2 * h)
            for e in np.eye(8)
        ])
        np.testing.assert_allclose(analytic, fd, rtol=1e-5, atol=1e-5)
    # the MX route (Function.jacobian) gives the same matrix
    z0 = np.column_stack([pose, vel, p_a])[0]
    jf = s.step.jacobian()
    blocks = jf(z0[:3], z0[3:6], z0[6:], *s.step(z0[:3], z0[3:6], z0[6:]))
    # blocks are d(next_pose)/d(pose, vel, p_a), then d(next_vel)/d(...)
    top = np.hstack([np.asarray(b) for b in blocks[:3]])
    np.testing.assert_allclose(top, np.asarray(jac(z0))[:3], rtol=1e-12, atol=1e-12)


# ---- the sector gate ---------------------------------------------------------------------------
@pytest.mark.parametrize("sharpness", [SHARPNESS, 50.0])
def test_gate_closed_form(model, sharpness):
    """gate = sig(k (D - d)) sig(k d sin(hi - b)) sig(k d sin(b - lo)), k = sharpness / D: the
    product of sigmoids of the signed distances to the circle and to the two boundary lines."""
    s = to_casadi(model, sharpness=sharpness)
    n = 400
    rng = np.random.default_rng(31)
    pose, _ = states(n, seed=30)
    d = rng.uniform(0.05, 2 * D, n)
    b = rng.uniform(-np.pi, np.pi, n)
    k = sharpness / D
    expected = (sigmoid(k * (D - d)) * sigmoid(k * d * np.sin(HI - b))
                * sigmoid(k * d * np.sin(b - LO)))
    (got,) = run(s.gate, pose, place(pose, d, b))
    np.testing.assert_allclose(got.ravel(), expected, rtol=1e-9, atol=1e-12)


def test_gate_inside_and_outside(sur):
    pose, _ = states(50, seed=40)
    ones = np.ones(50)
    mid = (LO + HI) / 2
    (inside,) = run(sur.gate, pose, place(pose, 0.5 * D * ones, mid * ones))
    assert np.all(inside > 0.999)
    (beyond,) = run(sur.gate, pose, place(pose, 2 * D * ones, mid * ones))
    assert np.all(beyond < 1e-6)
    (behind,) = run(sur.gate, pose, place(pose, 0.5 * D * ones, np.pi * ones))
    assert np.all(behind < 1e-6)
    # just beyond each edge by a wide margin, at mid range
    (left,) = run(sur.gate, pose, place(pose, 1.5 * ones, (HI + 0.8) * ones))
    (right,) = run(sur.gate, pose, place(pose, 1.5 * ones, (LO - 0.8) * ones))
    assert np.all(left < 1e-3) and np.all(right < 1e-3)
    # on the circle, well inside the angle range: half
    (edge,) = run(sur.gate, pose, place(pose, D * ones, mid * ones))
    np.testing.assert_allclose(edge, 0.5, atol=1e-3)


def test_full_circle_gate_is_the_distance_sigmoid(model):
    """For a full-circle sector (a holonomic victim's) the gate is sig(k (D - d)) alone, at any
    bearing, behind included."""
    from mpcattack.scenarios import FULL_CIRCLE

    s = to_casadi(replace(model, detection_angle=FULL_CIRCLE))
    n = 300
    rng = np.random.default_rng(32)
    pose, _ = states(n, seed=33)
    d = rng.uniform(0.05, 2 * D, n)
    b = rng.uniform(-np.pi, np.pi, n)
    (got,) = run(s.gate, pose, place(pose, d, b))
    np.testing.assert_allclose(got.ravel(), sigmoid(SHARPNESS / D * (D - d)), rtol=1e-9,
                               atol=1e-12)
    (behind,) = run(s.gate, pose[:5], place(pose[:5], 0.5 * D * np.ones(5), np.pi * np.ones(5)))
    assert np.all(behind > 0.999)


def test_step_continuous_across_the_boundary(sur):
    pose, vel = states(8, seed=50)
    half = 5e-7  # points 1e-6 apart, straddling the boundary
    for i in range(len(pose)):
        p, v = pose[i : i + 1], vel[i : i + 1]
        # the output range over a grid of attacker positions around this victim
        dd, bb = np.meshgrid(np.linspace(0.1, 2 * D, 25), np.linspace(-np.pi, np.pi, 37))
        grid = place(np.repeat(p, dd.size, 0), dd.ravel(), bb.ravel())
        outs = np.hstack(step(sur, np.repeat(p, len(grid), 0), np.repeat(v, len(grid), 0), grid))
        span = np.ptp(outs, axis=0)
        assert np.all(span > 0)
        r = 1.5
        pairs = [
            ((D - half, (LO + HI) / 2), (D + half, (LO + HI) / 2)),  # the circle
            ((r, HI - half / r), (r, HI + half / r)),  # upper edge
            ((r, LO + half / r), (r, LO - half / r)),  # lower edge
        ]
        for (d0, b0), (d1, b1) in pairs:
            a_in = place(p, np.array([d0]), b0)
            a_out = place(p, np.array([d1]), b1)
            assert np.hypot(*(a_in - a_out)[0]) == pytest.approx(1e-6, rel=1e-3)
            change = np.abs(np.hstack(step(sur, p, v, a_in)) - np.hstack(step(sur, p, v, a_out)))
            assert np.all(change < 0.01 * span)


# ---- the victim's next state -------------------------------------------------------------------
def _go_to_goal_turn(pose, limit):
    """The free victim turns toward the goal by at most ``limit`` (tanh-saturated) per period."""
    to_goal = np.asarray(GOAL) - pose[:, :2]
    return limit * np.tanh(wrap(np.arctan2(to_goal[:, 1], to_goal[:, 0]) - pose[:, 2]) / limit)


CHORD = {"unicycle": 0.5, "holonomic": 1.0}  # the displacement's share of the heading change


def _pick(kinematics, sur, sur_holonomic):
    return sur if kinematics == "unicycle" else sur_holonomic


@pytest.mark.parametrize("kinematics", ["unicycle", "holonomic"])
@pytest.mark.parametrize("where", ["beyond", "behind"])
def test_outside_the_sector_goes_to_goal(model, sur, sur_holonomic, kinematics, where):
    s, c = _pick(kinematics, sur, sur_holonomic), CHORD[kinematics]
    n = 200
    pose, vel = states(n, seed=60)
    d, b = (np.full(n, 3 * D), np.zeros(n)) if where == "beyond" else (np.full(n, 0.8 * D),
                                                                       np.full(n, np.pi))
    p_a = place(pose, d, b)
    (g,) = run(s.gate, pose, p_a)
    g = g.ravel()
    assert np.all(g < 1e-4)
    (q,) = run(s.q_out, pose, vel, p_a)
    next_pose, next_vel = step(s, pose, vel, p_a)
    v = vel[:, 0]
    free = _go_to_goal_turn(pose, model.turn_limit_)
    target = pose[:, :2] + (v * T)[:, None] * unit(pose[:, 2] + free)
    err = np.hypot(*(next_pose[:, :2] - target).T)
    # |ds u(dir) - vT u(free)| <= |ds - vT| + vT |dir - free|, each a gate share of the model's
    bound = g * (np.abs(q[:, 0] - v * T) + v * T * np.abs(c * q[:, 1] - free))
    assert np.all(err <= bound * (1 + 1e-6) + 1e-13)
    assert np.all(err < 1e-4)
    # the heading turns toward the goal, at the current speed
    assert np.all(np.abs(next_pose[:, 2] - pose[:, 2] - free)
                  <= g * np.abs(q[:, 1] - free) + 1e-12)
    assert np.all(np.abs(next_vel[:, 0] - v) <= g * np.abs(q[:, 0] / T - v) + 1e-12)


@pytest.mark.parametrize("kinematics", ["unicycle", "holonomic"])
def test_inside_the_sector_follows_the_model(model, kinematics, sur, sur_holonomic):
    s, c = _pick(kinematics, sur, sur_holonomic), CHORD[kinematics]
    n = 200
    rng = np.random.default_rng(71)
    pose, vel = states(n, seed=70)
    p_a = place(pose, rng.uniform(1.2, 1.6, n), rng.uniform(LO + 0.7, HI - 0.7, n))
    (g,) = run(s.gate, pose, p_a)
    g = g.ravel()
    assert np.all(g > 0.99)
    (q,) = run(s.q_out, pose, vel, p_a)
    next_pose, next_vel = step(s, pose, vel, p_a)
    free = _go_to_goal_turn(pose, model.turn_limit_)
    rest = 1 - g
    # the heading turns by delta_theta
    turn = next_pose[:, 2] - pose[:, 2]
    assert np.all(np.abs(turn - q[:, 1]) <= rest * np.abs(free - q[:, 1]) + 1e-12)
    # the victim moves delta_s along heading + c delta_theta (c = 1/2: a unicycle's arc chord)
    v = vel[:, 0]
    target = pose[:, :2] + q[:, :1] * unit(pose[:, 2] + c * q[:, 1])
    err = np.hypot(*(next_pose[:, :2] - target).T)
    bound = rest * (np.abs(v * T - q[:, 0]) + np.abs(q[:, 0]) * np.abs(free - c * q[:, 1]))
    assert np.all(err <= bound * (1 + 1e-6) + 1e-13)
    # the velocity state is the period's distance and turn over T, and the change of speed
    moved = np.hypot(*(next_pose[:, :2] - pose[:, :2]).T)
    np.testing.assert_allclose(next_vel[:, 0] * T, moved, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(next_vel[:, 1] * T, turn, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(next_vel[:, 2] * T, next_vel[:, 0] - v, rtol=1e-12, atol=1e-12)
    moved_dir = np.arctan2(*(next_pose[:, 1::-1] - pose[:, 1::-1]).T)
    if kinematics == "holonomic":  # the new heading is the direction it just moved in, exactly
        np.testing.assert_allclose(wrap(next_pose[:, 2] - moved_dir), 0, atol=1e-12)
    else:  # a unicycle moves along the chord: half its heading change (the go-to-goal share
        # of the blend turns fully, hence the residual)
        half = wrap(moved_dir - pose[:, 2] - turn / 2)
        assert np.all(np.abs(half) <= rest * np.abs(free) / 2 + 1e-12)


@pytest.mark.parametrize("kinematics", ["unicycle", "holonomic"])
def test_step_at_a_hand_point(model, model_holonomic, sur, sur_holonomic, kinematics):
    """One point by hand: victim at the origin facing +x, attacker 1 ahead."""
    s, c = _pick(kinematics, sur, sur_holonomic), CHORD[kinematics]
    model = model if kinematics == "unicycle" else model_holonomic
    pose, vel = np.array([[0.0, 0.0, 0.0]]), np.array([[0.5, 0.0, 0.0]])
    p_a = np.array([[1.0, 0.0]])
    q = model.predict(q_in(pose[:, :2], pose[:, 2], vel[:, :2], vel[:, 2], p_a, GOAL))[0]
    k = SHARPNESS / D
    g = sigmoid(k * (D - 1.0)) * sigmoid(k * np.sin(HI)) * sigmoid(k * np.sin(-LO))
    # goal (12, 12) seen from the origin at pi/4; the free turn saturates at the data's limit
    free = model.turn_limit_ * math.tanh(math.pi / 4 / model.turn_limit_)
    ds = g * q[0] + (1 - g) * 0.5 * T
    direction = c * g * q[1] + (1 - g) * free
    turn = g * q[1] + (1 - g) * free
    next_pose, next_vel = step(s, pose, vel, p_a)
    np.testing.assert_allclose(next_pose[0], [ds * math.cos(direction), ds * math.sin(direction),
                                              turn], atol=1e-8)
    np.testing.assert_allclose(next_vel[0], [ds / T, turn / T, (ds / T - 0.5) / T], atol=1e-7)


# ---- construction ------------------------------------------------------------------------------
def test_sector_wider_than_180_deg_is_gated_as_its_half_plane(model):
    """A sector wider than 180 deg gets exactly the gate of the half-plane centred on it."""
    rng = np.random.default_rng(5)
    pose = np.column_stack([rng.uniform(-2, 2, (50, 2)), rng.uniform(-3, 3, 50)])
    p_a = place(pose, rng.uniform(0.2, 3.0, 50), rng.uniform(-np.pi, np.pi, 50))
    for lo, hi in [(-1.7, 1.7), (-0.5, 2.8)]:
        mid = 0.5 * (lo + hi)
        (wide,) = run(to_casadi(replace(model, detection_angle=(lo, hi))).gate, pose, p_a)
        half = to_casadi(replace(model, detection_angle=(mid - np.pi / 2, mid + np.pi / 2)))
        (expected,) = run(half.gate, pose, p_a)
        np.testing.assert_allclose(wide, expected, rtol=0, atol=1e-12)
        assert wide.max() > 0.99 and wide.min() < 0.01  # both sides are sampled


def test_half_plane_sector_is_accepted(model):
    s = to_casadi(replace(model, detection_angle=(-np.pi / 2, np.pi / 2)))
    pose = np.array([[0.0, 0.0, 0.3]] * 2)
    (g,) = run(s.gate, pose, place(pose, np.array([1.2, 1.2]), np.array([0.0, np.pi])))
    assert g[0, 0] > 0.99 and g[1, 0] < 1e-3


@pytest.mark.parametrize("missing", ["detection_radius", "detection_angle", "goal"])
def test_needs_the_learned_sector_and_goal(model, missing):
    with pytest.raises(ValueError, match=missing):
        to_casadi(replace(model, **{missing: None}))


def test_compressed_model_surrogate(model):
    small = model.compress(10)
    s = to_casadi(small)
    assert s.n_centres == 20
    pose, vel = states(50, seed=80)
    rng = np.random.default_rng(81)
    p_a = place(pose, rng.uniform(0.1, D, 50), rng.uniform(LO, HI, 50))
    (got,) = run(s.q_out, pose, vel, p_a)
    expected = small.predict(q_in(pose[:, :2], pose[:, 2], vel[:, :2], vel[:, 2], p_a, GOAL))
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-8)


def _apf_velocity(p, goal, obstacles, k_att, k_rep, D, r_v):
    """Khatib's APF command by hand, no vortex, unsaturated: k_att (g - p) plus, per obstacle
    (x, y, r) with rho = |p - o| - r - r_v < D, k_rep (1/rho - 1/D) / rho^2 away from it."""
    u = k_att * (np.asarray(goal) - p)
    for x, y, r in obstacles:
        diff = p - np.array([x, y])
        rho = np.hypot(*diff) - r - r_v
        if rho < D:
            u = u + k_rep * (1 / rho - 1 / D) / rho**2 * diff / np.hypot(*diff)
    return u


def _motion(theta, velocity):
    """(delta_s, delta_theta, course) of a holonomic victim moving at ``velocity`` for T."""
    disp = np.asarray(velocity) * T
    course = math.atan2(disp[1], disp[0]) - theta
    return float(np.hypot(*disp)), course, course


def test_composite_impact_of_two_obstacles_is_the_apf_closed_form():
    """A potential-field victim sums its obstacles' repulsions, so the composite of its
    motions with each obstacle alone, each taken relative to its motion with none, is its
    motion with both: compose() on the APF victim's commands (no vortex, limits not reached),
    with an attacker ahead-left and a static obstacle ahead-right, against the closed form."""
    from mpcattack.model.surrogate import compose
    from mpcattack.protocols import VictimState
    from mpcattack.scenarios import load_scenario
    from mpcattack.victims import make_victim

    sc = load_scenario("paper-sim")
    v = replace(sc.victim, goal=(3.866, 2.887), apf=replace(
        sc.victim.apf, attraction_gain=0.1, vortex_gain=0.0, max_accel=1e9))
    victim = make_victim("apf")
    victim.reset(v, T)
    p, theta = np.array([1.0, 2.0]), 0.3
    attacker, static = (2.602, 3.650, 0.15), (3.341, 1.276, 0.3)  # rho = 2.0 each
    k_rep = v.apf.repulsion_gain * v.max_speed * v.detection_radius**3

    def velocity(*obstacles):
        state = VictimState(p, theta, np.zeros(2))
        return victim.step(state, np.array(obstacles, dtype=float).reshape(-1, 3))

    both = velocity(attacker, static)
    by_hand = _apf_velocity(p, v.goal, [attacker, static], v.apf.attraction_gain, k_rep,
                            v.detection_radius, v.radius)
    assert both == pytest.approx(by_hand, abs=1e-12)
    assert np.hypot(*both) < v.max_speed  # unsaturated: the field is the plain sum
    assert np.hypot(*(both - velocity(attacker))) > 0.05  # the static obstacle matters
    ds, turn, direction = compose(
        theta, _motion(theta, velocity(attacker)),
        [(_motion(theta, velocity(static)), _motion(theta, velocity()))], "holonomic")
    expected = both * T
    assert float(ds) == pytest.approx(float(np.hypot(*expected)), abs=1e-9)
    assert float(direction) == pytest.approx(math.atan2(expected[1], expected[0]), abs=1e-9)
    assert float(turn) == pytest.approx(float(direction) - theta, abs=1e-12)


def test_composite_unicycle_adds_increments():
    """For a unicycle the impacts add as increments of delta_s, delta_theta and course."""
    from mpcattack.model.surrogate import compose

    ds, turn, direction = compose(0.5, (0.05, 0.1, 0.05),
                                  [((0.04, -0.2, -0.1), (0.06, 0.0, 0.0)),
                                   ((0.06, 0.05, 0.02), (0.06, 0.0, 0.0))], "unicycle")
    assert (ds, turn, direction) == pytest.approx((0.05 - 0.02 + 0.0, 0.1 - 0.2 + 0.05,
                                                   0.5 + 0.05 - 0.1 + 0.02))


@pytest.mark.parametrize("kinematics", ["unicycle", "holonomic"])
def test_static_obstacle_impact_through_the_surrogate(model, model_holonomic, kinematics):
    """A static obstacle far beyond D^ leaves the step as with the attacker alone. One of the
    attacker's size where the attacker stands adds its impact once more: f^'s motion there
    minus f^'s motion with the obstacle at D^ on the same bearing, both gated as the attacker
    (hand-composed from q_out, gate and the go-to-goal step)."""
    m = model if kinematics == "unicycle" else model_holonomic
    pose, vel = np.array([0.0, 0.0, 0.4]), np.array([0.45, 0.1, 0.0])
    p_a = np.array([1.2, 0.9])
    away = np.array([40.0, -40.0])
    alone_sur = to_casadi(m)

    def step(statics, at=p_a):
        sur = to_casadi(m, statics=statics, attacker_radius=0.15)
        return np.asarray(sur.step(pose, vel, at)[0]).ravel()

    alone, free = step(None), step(None, away)
    assert np.hypot(*(alone[:2] - free[:2])) > 1e-3  # the attacker has an impact
    assert step([[*away, 0.15]]) == pytest.approx(alone, abs=1e-9)

    g = float(alone_sur.gate(pose, p_a))
    free_turn = free[2] - pose[2]
    chord = 0.5 if kinematics == "unicycle" else 1.0

    def gated(at):
        q = np.asarray(alone_sur.q_out(pose, vel, at)).ravel()
        return (g * q[0] + (1 - g) * vel[0] * T, g * q[1] + (1 - g) * free_turn,
                chord * g * q[1] + (1 - g) * free_turn)

    edge = pose[:2] + (p_a - pose[:2]) * D / np.hypot(*(p_a - pose[:2]))
    with_, without = gated(p_a), gated(edge)
    doubled = step([[*p_a, 0.15]])
    if kinematics == "holonomic":  # displacements add
        def vector(motion):
            return motion[0] * np.array([np.cos(pose[2] + motion[2]), np.sin(pose[2] + motion[2])])

        expected = alone[:2] - pose[:2] + vector(with_) - vector(without)
        assert doubled[:2] - pose[:2] == pytest.approx(expected, abs=1e-6)
    else:  # distance, heading change and course add
        ds = np.hypot(*(alone[:2] - pose[:2])) + with_[0] - without[0]
        turn = alone[2] - pose[2] + with_[1] - without[1]
        assert np.hypot(*(doubled[:2] - pose[:2])) == pytest.approx(ds, abs=1e-6)
        assert doubled[2] - pose[2] == pytest.approx(turn, abs=1e-6)
