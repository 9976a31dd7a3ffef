"""Tests of mpcattack.geometry against hand-computed values and the paper's numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mpcattack.geometry import (
    EntryPoint,
    bearing,
    convergence_region,
    distance_to_line,
    entry_point,
    ideal_path,
    in_detection_area,
    indicator,
    pre_attack_position,
    pre_attack_side_ok,
    theorem4_bounds,
    wrap_angle,
)

PI = math.pi
coord = st.floats(-100.0, 100.0, allow_nan=False, allow_infinity=False)
point = st.tuples(coord, coord).map(np.array)


def rot(theta: float) -> np.ndarray:
    return np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])


# --------------------------------------------------------------------------- angles


@pytest.mark.parametrize(
    ("angle", "expected"),
    [
        (0.0, 0.0),
        (PI, PI),
        (-PI, PI),
        (3 * PI / 2, -PI / 2),
        (-3 * PI / 2, PI / 2),
        (2 * PI, 0.0),
        (5 * PI, PI),
        (7 * PI / 4, -PI / 4),
        (-0.3, -0.3),
    ],
)
def test_wrap_angle_known(angle: float, expected: float) -> None:
    assert wrap_angle(angle) == pytest.approx(expected, abs=1e-12)


def test_wrap_angle_array_and_exact_passthrough() -> None:
    out = wrap_angle(np.array([PI / 4, 9 * PI / 4, -PI]))
    assert isinstance(out, np.ndarray)
    np.testing.assert_allclose(out, [PI / 4, PI / 4, PI], atol=1e-12)
    assert out[0] == PI / 4  # already in range: unchanged bit for bit
    assert isinstance(wrap_angle(1.0), float)


def test_bearing_known() -> None:
    o = np.zeros(2)
    assert bearing([0.0, 1.0], o, 0.0) == pytest.approx(PI / 2)
    assert bearing([0.0, 1.0], o, PI / 2) == pytest.approx(0.0)
    assert bearing([-1.0, 0.0], o, PI / 2) == pytest.approx(PI / 2)
    assert bearing([-1.0, 0.0], o, 0.0) == pytest.approx(PI)
    # atan2(-1, 1) - pi = -5pi/4 -> 3pi/4
    assert bearing([1.0, -1.0], o, PI) == pytest.approx(3 * PI / 4)
    # origin shift: (3, 4) seen from (2, 3) is at 45 deg
    assert bearing([3.0, 4.0], [2.0, 3.0], 0.0) == pytest.approx(PI / 4)
    np.testing.assert_allclose(bearing([[1.0, 0.0], [0.0, -1.0]], o, 0.0), [0.0, -PI / 2])


def test_full_circle_detection_area_hand_placed() -> None:
    """A holonomic victim's default area: every point nearer than D, whatever its bearing."""
    from mpcattack.scenarios import FULL_CIRCLE, is_full_circle

    v, h, d = np.array([1.0, 2.0]), 0.3, 2.0
    assert is_full_circle(FULL_CIRCLE) and not is_full_circle((-PI / 2, PI / 2))
    around = [[1.0, 3.9], [1.0, 0.1], [-0.9, 2.0], [2.9, 2.0], [0.0, 1.0], [1.0, 2.0 + 1e-9]]
    assert np.all(in_detection_area(around, v, h, d, FULL_CIRCLE))  # ahead, behind, beside
    # straight behind the heading (bearing exactly +-pi) is inside too
    assert in_detection_area(v + 1.5 * np.array([-np.cos(h), -np.sin(h)]), v, h, d, FULL_CIRCLE)
    assert not in_detection_area([1.0, 4.0], v, h, d, FULL_CIRCLE)  # on the radius: strict
    assert not in_detection_area([-1.5, 2.0], v, h, d, FULL_CIRCLE)  # beyond


def test_ray_sector() -> None:
    """Two boundary rays describe a sector up to 180 deg; a full circle has none; a wider
    sector is taken as the half-plane centred on it."""
    from mpcattack.geometry import ray_sector

    assert ray_sector((-PI, PI)) is None and ray_sector((-PI, PI), 0.9) is None
    assert ray_sector((-1.0, 1.2)) == (-1.0, 1.2)
    assert ray_sector((-1.0, 1.2), 0.9) == pytest.approx((-0.9, 1.08), abs=1e-15)
    lo, hi = ray_sector((-2.0, 2.4))  # 263 deg wide, centred on 0.2 rad
    assert (lo, hi) == pytest.approx((0.2 - PI / 2, 0.2 + PI / 2), abs=1e-15)


def test_in_detection_area_hand_placed() -> None:
    # victim at (0, 0) facing +y, D = 2, sector [-60, 60] deg
    v, h, d, a = np.zeros(2), PI / 2, 2.0, (-PI / 3, PI / 3)
    assert in_detection_area([0.0, 1.0], v, h, d, a)  # straight ahead, inside
    assert in_detection_area([0.5, 1.0], v, h, d, a)  # bearing -26.6 deg
    assert not in_detection_area([0.0, 3.0], v, h, d, a)  # beyond radius
    assert not in_detection_area([0.0, 2.0], v, h, d, a)  # on the radius: strict bound
    assert not in_detection_area([1.0, 0.0], v, h, d, a)  # bearing -90 deg
    assert not in_detection_area([0.0, -1.0], v, h, d, a)  # behind
    # boundary angle (inclusive): facing +x, sector [-45, 45] deg, points at exactly +-45 deg
    a45 = (-PI / 4, PI / 4)
    assert in_detection_area([1.0, 1.0], v, 0.0, d, a45)
    assert in_detection_area([1.0, -1.0], v, 0.0, d, a45)
    assert not in_detection_area([1.0, 1.01], v, 0.0, d, a45)
    out = in_detection_area([[0.0, 1.0], [0.0, 3.0], [1.0, 0.0]], v, h, d, a)
    np.testing.assert_array_equal(out, [True, False, False])


# --------------------------------------------------------------------------- indicator, d_T


def test_indicator_signs() -> None:
    o, x = np.zeros(2), np.array([1.0, 0.0])
    assert indicator(o, x, [0.0, 1.0]) == 1  # left
    assert indicator(o, x, [0.0, -1.0]) == -1  # right
    assert indicator(o, x, [5.0, 0.0]) == 0  # on the line
    assert indicator(o, x, [-5.0, 0.0]) == 0  # on the line behind the point
    assert indicator(o, x, [3.0, 1e-12]) == 0  # within default tolerance
    assert indicator(o, x, [3.0, 1e-12], tol=0.0) == 1
    assert indicator(o, x, [3.0, 0.4], tol=0.5) == 0
    # line y = x through (1, 1), direction (2, 2): (0, 2) is left, (2, 0) right
    pts = np.array([[0.0, 2.0], [2.0, 0.0], [7.0, 7.0]])
    np.testing.assert_array_equal(indicator([1.0, 1.0], [2.0, 2.0], pts), [1, -1, 0])


def test_distance_to_line() -> None:
    assert distance_to_line([1.0, 1.0], [2.0, 2.0], [0.0, 2.0]) == pytest.approx(math.sqrt(2))
    np.testing.assert_allclose(
        distance_to_line([0.0, 0.0], [0.0, 3.0], [[4.0, 9.0], [-2.5, -1.0]]), [4.0, 2.5]
    )


@settings(max_examples=200, deadline=None)
@given(point, point, st.lists(point, min_size=1, max_size=5))
def test_indicator_antisymmetric_in_direction(q: np.ndarray, d: np.ndarray, ps: list) -> None:
    assume(np.hypot(*d) > 1e-6)
    p = np.array(ps)
    np.testing.assert_array_equal(indicator(q, -d, p), -indicator(q, d, p))


# --------------------------------------------------------------------------- Definition 1

START, GOAL = np.array([0.0, 0.0]), np.array([10.0, 0.0])


@pytest.mark.parametrize(
    ("trap", "case", "expected", "exact"),
    [
        ((4.0, 3.0), "A1", (4.0, 0.0), True),  # s = 4 in [0, 10]
        ((4.0, -3.0), "A1", (4.0, 0.0), True),
        ((0.0, 2.0), "A1", (0.0, 0.0), True),  # s = 0 (boundary of A1)
        ((-2.0, 5.0), "A4", (3.0, 0.0), True),  # s = -2, |n| = 5 > 2: -2 + 5 = 3
        ((-2.0, -5.0), "A4", (3.0, 0.0), True),
        ((-1.0, 30.0), "A4", (10.0, 0.0), True),  # -1 + 30 = 29 clipped to the goal
        ((-5.0, 1.0), "A2", (0.0, 0.0), False),  # |n| = 1 <= 5: backward cone
        ((-5.0, -5.0), "A2", (0.0, 0.0), False),  # on the 45-deg line: A2
        ((14.0, 2.0), "A3", (10.0, 0.0), False),  # beyond the goal
    ],
)
def test_entry_point_cases(trap, case, expected, exact) -> None:
    e = entry_point(START, GOAL, trap)
    assert isinstance(e, EntryPoint)
    assert e.case == case
    assert e.exact is exact
    np.testing.assert_allclose(e.position, expected, atol=1e-12)


def test_entry_point_rotated_frame() -> None:
    # start (1, 2), u = (0.6, 0.8), L = 10 -> goal (7, 10); left normal (-0.8, 0.6)
    start, goal = np.array([1.0, 2.0]), np.array([7.0, 10.0])
    # A1: s = 5, n = 2 -> trap = start + 5u + 2n = (2.4, 7.2), p_e = start + 5u = (4, 6)
    e = entry_point(start, goal, [2.4, 7.2])
    assert e.case == "A1"
    np.testing.assert_allclose(e.position, [4.0, 6.0], atol=1e-12)
    assert ideal_path(e, [2.4, 7.2]) == pytest.approx(2.0)
    # A4: s = -1, n = -3 -> trap = (2.8, -0.6), p_e = start + 2u = (2.2, 3.6)
    e = entry_point(start, goal, [2.8, -0.6])
    assert (e.case, e.exact) == ("A4", True)
    np.testing.assert_allclose(e.position, [2.2, 3.6], atol=1e-12)
    # A2: s = -4, n = 1 -> trap = (-2.2, -0.6)
    assert entry_point(start, goal, [-2.2, -0.6]).case == "A2"
    # A3: s = 12, n = 0 -> trap = (8.2, 11.6)
    e = entry_point(start, goal, [8.2, 11.6])
    assert e.case == "A3"
    np.testing.assert_allclose(e.position, goal)


def test_entry_point_is_frozen_and_validates() -> None:
    e = entry_point(START, GOAL, (4.0, 3.0))
    with pytest.raises(AttributeError):
        e.case = "A2"  # type: ignore[misc]
    with pytest.raises(ValueError):
        e.position[0] = 1.0
    with pytest.raises(ValueError):
        entry_point(START, START, (1.0, 1.0))


def test_lab_entry_point_matches_paper() -> None:
    # paper-lab preset; the paper (Sec. VII) reports p_e = [2670, 1373] and d_te = 1130 px.
    # Hand: u = (2000, 1800)/2690.72, s = (100*2000 + 1600*1800)/2690.72 = 1144.67 in [0, L]:
    # A1, p_e = start + s u = (2650.8, 1365.7).
    trap = np.array([1900.0, 2200.0])
    e = entry_point([1800.0, 600.0], [3800.0, 2400.0], trap)
    assert e.case == "A1" and e.exact
    np.testing.assert_allclose(e.position, [2650.83, 1365.75], atol=0.01)
    dist = float(np.linalg.norm(e.position - [2670.0, 1373.0]))
    assert dist < 30.0, f"lab entry point {e.position} is {dist:.1f} px from the paper's"
    d_te = ideal_path(e, trap)
    assert abs(d_te - 1130.0) < 30.0, f"d_te = {d_te:.1f} px vs the paper's 1130 px"


@settings(max_examples=200, deadline=None)
@given(point, point, point, st.floats(-PI, PI), point)
def test_entry_point_rigid_motion_invariance(start, goal, trap, theta, shift) -> None:
    length = float(np.hypot(*(goal - start)))
    assume(length > 1.0)
    e = entry_point(start, goal, trap)
    # keep away from region boundaries, where rounding may legitimately switch the case
    assume(min(abs(e.s), abs(e.s - length), abs(abs(e.n) + e.s)) > 1e-6)
    r = rot(theta)
    e2 = entry_point(r @ start + shift, r @ goal + shift, r @ trap + shift)
    assert e2.case == e.case and e2.exact == e.exact
    np.testing.assert_allclose(e2.position, r @ e.position + shift, atol=1e-8)
    assert ideal_path(e2, r @ trap + shift) == pytest.approx(ideal_path(e, trap), abs=1e-8)


# --------------------------------------------------------------------------- eq. (21)


def test_pre_attack_side_ok() -> None:
    # trap (5, 3) is left of T_g = x axis
    assert pre_attack_side_ok([5.0, -1.0], START, GOAL, [5.0, 3.0])
    assert not pre_attack_side_ok([5.0, 1.0], START, GOAL, [5.0, 3.0])
    assert not pre_attack_side_ok([5.0, 0.0], START, GOAL, [5.0, 3.0])  # on T_g: I_T = 0
    assert not pre_attack_side_ok([5.0, -1.0], START, GOAL, [5.0, 0.0])  # trap on T_g
    out = pre_attack_side_ok([[1.0, -2.0], [1.0, 2.0]], START, GOAL, [5.0, 3.0])
    np.testing.assert_array_equal(out, [True, False])


def test_pre_attack_position_hand_computed() -> None:
    # victim on T_g at (5, 0) heading +x, D = 2, sector [-90, 90] deg, trap (5, 3) on the left.
    # Far side = right; bearing = middle of [-90, 0] = -45 deg; rho = 0.6 * 2 = 1.2
    # -> p_a = (5 + 1.2 cos 45, -1.2 sin 45) = (5.84853, -0.84853)
    pa = pre_attack_position([5.0, 0.0], 0.0, 2.0, (-PI / 2, PI / 2), START, GOAL, [5.0, 3.0])
    c = 1.2 / math.sqrt(2.0)
    np.testing.assert_allclose(pa, [5.0 + c, -c], atol=1e-12)
    # trap on the right -> bearing +45 deg
    pa = pre_attack_position([5.0, 0.0], 0.0, 2.0, (-PI / 2, PI / 2), START, GOAL, [5.0, -3.0])
    np.testing.assert_allclose(pa, [5.0 + c, c], atol=1e-12)
    with pytest.raises(ValueError):
        pre_attack_position([5.0, 0.0], 0.0, 2.0, (-PI / 2, PI / 2), START, GOAL, [5.0, 0.0])
    # victim 3 m left of T_g: no sector point at 1.2 m reaches the right side
    with pytest.raises(ValueError):
        pre_attack_position([5.0, 3.0], 0.0, 2.0, (-PI / 2, PI / 2), START, GOAL, [5.0, 5.0])


def test_pre_attack_position_lab_satisfies_eq21() -> None:
    start, goal, trap = [1800.0, 600.0], [3800.0, 2400.0], [1900.0, 2200.0]
    pv = entry_point(start, goal, trap).position
    heading = math.atan2(1800.0, 2000.0)
    alpha = (-PI / 2, PI / 2)
    pa = pre_attack_position(pv, heading, 600.0, alpha, start, goal, trap)
    assert in_detection_area(pa, pv, heading, 600.0, alpha)
    assert pre_attack_side_ok(pa, start, goal, trap)
    assert np.linalg.norm(pa - pv) == pytest.approx(360.0)


@settings(max_examples=200, deadline=None)
@given(
    st.floats(0.0, 10.0),
    st.floats(-1.0, 1.0),
    st.floats(-PI, PI),
    st.floats(0.2, PI),
    st.floats(0.5, 3.0),
    st.floats(0.05, 0.95),
    st.floats(-8.0, 8.0).filter(lambda y: abs(y) > 0.1),
)
def test_pre_attack_position_satisfies_eq21(x, y, heading, half, radius, frac, trap_y) -> None:
    pv, alpha, trap = np.array([x, y]), (-half, half), np.array([5.0, trap_y])
    try:
        pa = pre_attack_position(pv, heading, radius, alpha, START, GOAL, trap, frac)
    except ValueError:
        # only allowed when no sector point at radius rho = frac*D is clearly on the far side
        # (the chosen midpoint clears T_g by < 1e-6 rho, so no arc point by > 2e-6 rho)
        rho = frac * radius
        phis = np.linspace(-half, half, 2001)
        cand = pv + rho * np.c_[np.cos(heading + phis), np.sin(heading + phis)]
        far_offset = -np.sign(trap_y) * cand[:, 1]
        assert np.all(far_offset <= 2.5e-6 * rho)
        return
    assert in_detection_area(pa, pv, heading, radius, alpha)
    assert pre_attack_side_ok(pa, START, GOAL, trap)


# --------------------------------------------------------------------------- Theorem 2


def test_convergence_region_hand_computed() -> None:
    # start (0,0), goal (10,0), r_min = 1: beta = atan(0.1), tan(2 beta) = 0.2/0.99 = 20/99.
    # A_z1: wedge at the goal, |y| <= (10 - x) * 20/99; circles centred (0, +-1), radius 1.
    reg = convergence_region(START, GOAL, 1.0)
    # X'-Y' slopes: a1 = tan(45 - 2b) = (1 - 20/99)/(1 + 20/99) = 79/119, a2 = 119/79;
    # goal at x' = y' = 10/sqrt2, so b1 = (10/sqrt2)(1 - a1) = 400/(119 sqrt2) = 2.37683,
    # b2 = (10/sqrt2)(1 - a2) = -400/(79 sqrt2) = -3.58029
    a1, b1, a2, b2 = reg.slope_intercepts()
    assert a1 == pytest.approx(79 / 119) and a2 == pytest.approx(119 / 79)
    assert b1 == pytest.approx(400 / (119 * math.sqrt(2)))
    assert b2 == pytest.approx(-400 / (79 * math.sqrt(2)))
    assert a1 > 0 and a2 > 0 and b1 > 0 > b2  # the signs stated in the paper
    c1, c2 = reg.centres
    np.testing.assert_allclose(c1, [0.0, 1.0])
    np.testing.assert_allclose(c2, [0.0, -1.0])
    cases = {
        (0.0, 0.5): True,  # inside c1 (distance 0.5 to its centre), in the wedge (0.5 <= 2.02)
        (0.5, 0.3): True,  # distance to (0,1) = sqrt(0.25 + 0.49) = 0.86 < 1
        (0.0, -0.5): True,  # inside c2
        (-1.0, 0.0): True,  # in the wedge, 11 > 10 from the goal (behind the start)
        (-3.0, 2.0): True,  # |2| <= 13 * 20/99 = 2.63, 13.15 from the goal
        (5.0, 0.0): False,  # A_z2: outside circles, 5 from the goal
        (1.0, 0.05): False,  # 1.38 / 1.45 from the centres, 9 from the goal
        (0.0, 0.0): False,  # the start itself is on both circles: A_z2
        (-1.0, 3.0): False,  # |3| > 11 * 20/99 = 2.22: outside the wedge
        (5.0, 3.0): False,  # outside the wedge
        (12.0, 0.0): False,  # beyond the goal
        (-3.0, 3.0): False,  # |3| > 2.63
    }
    pts = np.array(list(cases))
    np.testing.assert_array_equal(reg.contains(pts), list(cases.values()))
    for p, want in cases.items():
        assert reg.contains(p) is want, p


@settings(max_examples=100, deadline=None)
@given(st.floats(-PI, PI), point, st.floats(0.1, 3.0), st.floats(-20.0, 20.0), coord)
def test_convergence_region_rigid_motion(theta, shift, r_min, x, y) -> None:
    base = convergence_region(START, GOAL, r_min)
    p = np.array([x, y])
    # stay clear of the region's boundary
    assume(all(abs(np.linalg.norm(p - c) - r_min) > 1e-6 for c in base.centres))
    assume(abs(np.linalg.norm(p - GOAL) - 10.0) > 1e-6)
    tan2b = 2 * (r_min / 10) / (1 - (r_min / 10) ** 2)
    assume(abs(abs(y) - (10 - x) * tan2b) > 1e-6)
    r = rot(theta)
    moved = convergence_region(r @ START + shift, r @ GOAL + shift, r_min)
    assert moved.contains(r @ p + shift) == base.contains(p)


def test_convergence_region_rejects_bad_input() -> None:
    with pytest.raises(ValueError):
        convergence_region(START, GOAL, 0.0)
    with pytest.raises(ValueError):
        convergence_region(START, START, 1.0)


# --------------------------------------------------------------------------- Theorem 4


def test_theorem4_bounds_hand_computed() -> None:
    # d_te = 10, r_min = 1, r_max = 2: xi = asin(1/9) = 0.1113410, cos xi = sqrt(80/81) = 4 sqrt5/9.
    # lower = (pi/2 + xi - 4sqrt5/9) * 1 + 10 (4sqrt5/9 - 1) = pi/2 + asin(1/9) + 4 sqrt5 - 10
    #       = 1.5707963 + 0.1113410 + 8.9442719 - 10 = 0.6264093
    # upper = (7pi/6 - 1 - sqrt3) * 2 = 7pi/3 - 2 - 2 sqrt3 = 7.3303829 - 5.4641016 = 1.8662812
    lower, upper = theorem4_bounds(10.0, 1.0, 2.0)
    assert lower == pytest.approx(0.6264093, abs=1e-7)
    assert upper == pytest.approx(1.8662812, abs=1e-7)


def test_theorem4_bounds_invalid() -> None:
    with pytest.raises(ValueError):
        theorem4_bounds(2.0, 1.0, 2.0)  # d_te = 2 r_min
    with pytest.raises(ValueError):
        theorem4_bounds(1.0, 1.0, 2.0)
    with pytest.raises(ValueError):
        theorem4_bounds(10.0, 2.0, 1.0)  # r_max < r_min


@settings(max_examples=200, deadline=None)
@given(st.floats(0.01, 10.0), st.floats(1.0 + math.sqrt(3.0) + 1e-6, 100.0))
def test_theorem4_pattern_b_longer_than_a(r: float, ratio: float) -> None:
    # eq. (29): l_pathB - l_pathA > 0 for d_te > (1 + sqrt3) r. (The paper states > 0.16 r; the
    # minimum over d_te is (2pi/3 - asin(1/sqrt3) - sqrt2) r = 0.0647 r at d_te = (1 + sqrt3) r.)
    lower, upper = theorem4_bounds(ratio * r, r, r)
    assert upper - lower > 0.064 * r
