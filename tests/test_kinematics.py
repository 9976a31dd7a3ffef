"""Discrete kinematics (paper eqs. 2 and 8) against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpcattack.world.kinematics import holonomic_step, unicycle_step


def _rollout(pose, control, dt, n):
    poses = [np.asarray(pose, dtype=float)]
    for _ in range(n):
        poses.append(unicycle_step(poses[-1], control, dt))
    return np.array(poses)


def test_unicycle_straight_line_is_exact_with_binary_exact_numbers():
    # v dt = 0.0625 is exact in binary, so every partial sum is exact too
    poses = _rollout([0.0, 0.0, 0.0], [0.5, 0.0], 0.125, 40)
    k = np.arange(41)
    np.testing.assert_array_equal(poses[:, 0], 0.5 * 0.125 * k)
    np.testing.assert_array_equal(poses[:, 1], np.zeros(41))
    np.testing.assert_array_equal(poses[:, 2], np.zeros(41))


@pytest.mark.parametrize("theta", [0.3, math.pi / 4, 2.0, -2.7])
def test_unicycle_straight_line_any_heading(theta):
    v, dt, n = 0.6, 0.1, 300
    poses = _rollout([1.0, -2.0, theta], [v, 0.0], dt, n)
    t = np.arange(n + 1) * dt
    np.testing.assert_allclose(poses[:, 0], 1.0 + v * t * math.cos(theta), rtol=0, atol=1e-12)
    np.testing.assert_allclose(poses[:, 1], -2.0 + v * t * math.sin(theta), rtol=0, atol=1e-12)
    assert np.all(poses[:, 2] == theta)  # omega = 0 leaves the heading bit-for-bit unchanged


def _circumcentre(a, b, c):
    """Centre of the circle through three points (perpendicular bisectors, solved by hand)."""
    (ax, ay), (bx, by), (cx, cy) = a, b, c
    d = 2.0 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    ux = ((ax**2 + ay**2) * (by - cy) + (bx**2 + by**2) * (cy - ay) + (cx**2 + cy**2) * (ay - by))
    uy = ((ax**2 + ay**2) * (cx - bx) + (bx**2 + by**2) * (ax - cx) + (cx**2 + cy**2) * (bx - ax))
    return np.array([ux / d, uy / d])


@pytest.mark.parametrize("omega", [0.5, -0.5, 1.0])
def test_unicycle_constant_turn_vertices_lie_on_a_circle(omega):
    v, dt, n = 0.6, 0.1, 400  # 400 steps: more than one full turn at |omega| >= 0.5
    poses = _rollout([2.0, 1.0, 0.7], [v, omega], dt, n)
    xy = poses[:, :2]
    # Euler vertices: equal chords v dt, each turned by omega dt -> regular polygon
    radius = v * dt / (2.0 * math.sin(abs(omega) * dt / 2.0))
    centre = _circumcentre(xy[0], xy[1], xy[2])
    # the centre sits on the inner side of the first chord, at the polygon's apothem
    chord = xy[1] - xy[0]
    left = np.array([-chord[1], chord[0]]) / np.hypot(*chord)
    apothem = radius * math.cos(omega * dt / 2.0)
    np.testing.assert_allclose(
        centre, (xy[0] + xy[1]) / 2 + math.copysign(apothem, omega) * left, atol=1e-9
    )
    np.testing.assert_allclose(np.hypot(*(xy - centre).T), radius, rtol=1e-9)
    np.testing.assert_allclose(np.diff(poses[:, 2]), omega * dt, rtol=1e-9)


def test_euler_circle_radius_close_to_continuous_radius():
    v, omega, dt = 0.6, 0.5, 0.1
    radius = v * dt / (2.0 * math.sin(omega * dt / 2.0))
    assert radius > v / omega  # the chord is shorter than the arc
    assert abs(radius - v / omega) / (v / omega) < 1e-3
    poses = _rollout([0.0, 0.0, 0.0], [v, omega], dt, 3)
    centre = _circumcentre(*poses[:3, :2])
    assert np.hypot(*(poses[3, :2] - centre)) == pytest.approx(radius, rel=1e-12)


def test_unicycle_vectorised_matches_scalar_calls():
    rng = np.random.default_rng(4)
    poses = rng.normal(size=(5, 4, 3))
    controls = rng.normal(size=(5, 4, 2))
    out = unicycle_step(poses, controls, 0.1)
    assert out.shape == (5, 4, 3)
    for i in range(5):
        for j in range(4):
            expected = unicycle_step(poses[i, j], controls[i, j], 0.1)
            np.testing.assert_array_equal(out[i, j], expected)
    # one pose, many controls broadcast to one pose per control
    fan = unicycle_step([1.0, 2.0, 0.5], controls[0], 0.1)
    assert fan.shape == (4, 3)
    np.testing.assert_array_equal(fan[2], unicycle_step([1.0, 2.0, 0.5], controls[0, 2], 0.1))


def test_holonomic_step_is_p_plus_v_dt():
    p, v = np.array([1.5, -2.0]), np.array([0.25, 4.0])
    expected = [1.5 + 0.25 * 0.05, -2.0 + 4.0 * 0.05]
    np.testing.assert_array_equal(holonomic_step(p, v, 0.05), expected)
    np.testing.assert_array_equal(holonomic_step([3.0, 4.0], [0.0, 0.0], 0.1), [3.0, 4.0])
    rng = np.random.default_rng(5)
    ps, vs = rng.normal(size=(6, 3, 2)), rng.normal(size=(6, 3, 2))
    out = holonomic_step(ps, vs, 0.2)
    assert out.shape == (6, 3, 2)
    np.testing.assert_array_equal(out, ps + vs * 0.2)
