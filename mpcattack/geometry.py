"""Plane geometry of the paper: detection sector, indicator I_T, entry point, convergence region.

All positions are arrays of shape (2,) or (n, 2) in scenario length units; angles are radians,
measured counter-clockwise. A detection sector is ``(radius, (alpha_low, alpha_high))`` with the
bearing of a point taken relative to the victim's heading and wrapped to (-pi, pi].

A directed line T is given by a point on it and a direction vector (any non-zero length). Its left
side (counter-clockwise from the direction) is T^+ and its right side T^-, so that
``I_T = sign(cross(direction, p - point))`` (paper eq. 13).

The goal line T_g is the straight segment from the victim's start p_v(0) to its goal p_g (the
unattacked trajectory of a go-to-goal victim). Several functions work in the *T_g frame*: origin at
the start, first axis ``u = (goal - start) / L`` with ``L = ||goal - start||``, second axis the left
normal ``n = rot90(u)``; ``s`` is the along-track and ``n`` the signed lateral coordinate
(positive on the left of T_g).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

EntryCase = Literal["A1", "A2", "A3", "A4"]

_ENTRY_CASES = ("A1", "A2", "A3", "A4")


def wrap_angle(angle: ArrayLike) -> NDArray[np.float64] | float:
    """Wrap angles (rad) to the interval (-pi, pi].

    Angles already in (-pi, pi] are returned bit-for-bit unchanged, so that a bearing computed
    exactly (e.g. ``arctan2(1, 1) == pi/4``) stays exactly on a sector boundary.
    """
    a = np.asarray(angle, dtype=float)
    wrapped = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    # np.mod can round up to exactly 2*pi for tiny negative arguments -> -pi; map it to +pi.
    wrapped = np.where(wrapped <= -np.pi, np.pi, wrapped)
    wrapped = np.where((a > -np.pi) & (a <= np.pi), a, wrapped)
    return float(wrapped) if wrapped.ndim == 0 else wrapped


def bearing(points: ArrayLike, origin: ArrayLike, heading: float) -> NDArray[np.float64] | float:
    """Bearing (rad, in (-pi, pi]) of ``points`` seen from ``origin`` relative to ``heading``.

    ``points`` has shape (2,) or (n, 2); the result is a float or an array of shape (n,).
    """
    d = np.asarray(points, dtype=float) - np.asarray(origin, dtype=float)
    return wrap_angle(np.arctan2(d[..., 1], d[..., 0]) - heading)


def in_detection_area(
    points: ArrayLike,
    victim_position: ArrayLike,
    heading: float,
    radius: float,
    alpha: tuple[float, float],
) -> NDArray[np.bool_] | bool:
    """Membership in A_d(p_v) (paper eq. 17): ``||p - p_v|| < D`` and bearing in ``alpha``.

    ``alpha = (alpha_low, alpha_high)`` (rad, relative to ``heading``). ``points`` has shape (2,)
    or (n, 2); the result is a bool or a bool array of shape (n,).
    The radius bound is strict and the angle bounds are inclusive, as in eq. (17).
    """
    p = np.asarray(points, dtype=float)
    d = p - np.asarray(victim_position, dtype=float)
    dist = np.hypot(d[..., 0], d[..., 1])
    phi = wrap_angle(np.arctan2(d[..., 1], d[..., 0]) - heading)
    inside = (dist < radius) & (phi >= alpha[0]) & (phi <= alpha[1])
    return bool(inside) if np.ndim(inside) == 0 else inside


FULL_CIRCLE = (-np.pi, np.pi)  # a detection area with no angular bound (rad)


def is_full_circle(angle: tuple[float, float], tolerance: float = 1e-9) -> bool:
    """Whether a sector ``(low, high)`` (rad) is the whole circle."""
    return angle[1] - angle[0] >= 2 * np.pi - tolerance


def ray_sector(alpha: tuple[float, float], share: float = 1.0) -> tuple[float, float] | None:
    """The bearings (rad) of the two boundary rays that describe ``share`` of the sector
    ``alpha`` as the intersection of two half-planes (what a smooth gate or a linear constraint
    can state), or None for a full circle (no angular bound at all). A sector wider than 180
    deg, which two half-planes cannot describe, is taken as the half-plane centred on it."""
    if is_full_circle(alpha):
        return None
    lo, hi = float(alpha[0]), float(alpha[1])
    if hi - lo > np.pi:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - np.pi / 2, mid + np.pi / 2
    return share * lo, share * hi


# --------------------------------------------------------------------------- lines, I_T, d_T


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """z-component of the 2-D cross product, broadcasting over leading axes."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _unit(v: ArrayLike, what: str) -> tuple[NDArray[np.float64], float]:
    v = np.asarray(v, dtype=float)
    norm = float(np.hypot(v[0], v[1]))
    if not np.isfinite(norm) or norm == 0.0:
        raise ValueError(f"{what}: must be a finite non-zero 2-vector (got {v.tolist()})")
    return v / norm, norm


def _rot(v: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def signed_distance(
    line_point: ArrayLike, line_direction: ArrayLike, p: ArrayLike
) -> NDArray[np.float64] | float:
    """Signed distance (length units) of ``p`` from the directed line; > 0 on the left (T^+).

    ``p`` has shape (2,) or (n, 2); the result is a float or an array of shape (n,).
    """
    d, _ = _unit(line_direction, "line_direction")
    off = np.asarray(p, dtype=float) - np.asarray(line_point, dtype=float)
    sd = _cross(d, off)
    return float(sd) if np.ndim(sd) == 0 else sd


def indicator(
    line_point: ArrayLike, line_direction: ArrayLike, p: ArrayLike, tol: float = 1e-9
) -> NDArray[np.int64] | int:
    """Indicator I_T(T, p) of paper eq. (13) for the directed line T.

    +1 if ``p`` is on the left of T (T^+), -1 on the right (T^-), 0 if its distance to T is at
    most ``tol`` (length units). ``p`` has shape (2,) or (n, 2); the result is an int or an int
    array of shape (n,). Flipping ``line_direction`` negates the result.
    """
    sd = np.asarray(signed_distance(line_point, line_direction, p))
    out = np.where(np.abs(sd) <= tol, 0, np.sign(sd)).astype(np.int64)
    return int(out) if out.ndim == 0 else out


def distance_to_line(
    line_point: ArrayLike, line_direction: ArrayLike, p: ArrayLike
) -> NDArray[np.float64] | float:
    """Distance d_T (length units) of ``p`` (shape (2,) or (n, 2)) to the infinite line T."""
    return np.abs(signed_distance(line_point, line_direction, p))


def _goal_frame(
    start: ArrayLike, goal: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float]:
    """(start, u, left normal, L) of the T_g frame."""
    s0 = np.asarray(start, dtype=float)
    u, length = _unit(np.asarray(goal, dtype=float) - s0, "goal - start")
    return s0, u, np.array([-u[1], u[0]]), length


# --------------------------------------------------------------------------- entry point


@dataclass(frozen=True, eq=False)
class EntryPoint:
    """Entry point p_e of Definition 1.

    ``position``: shape (2,), length units (read-only copy). ``case``: the region A1..A4 the trap
    lies in. ``exact``: False for A2/A3, where the paper defines no exact p_e and ``position`` is
    only the recommended attack start (start resp. goal of T_g).
    """

    position: NDArray[np.float64]
    case: EntryCase
    exact: bool
    s: float = field(default=float("nan"))
    """Along-track coordinate of the trap in the T_g frame (length units)."""
    n: float = field(default=float("nan"))
    """Signed lateral coordinate of the trap in the T_g frame (> 0 left of T_g)."""

    def __post_init__(self) -> None:
        pos = np.array(self.position, dtype=float).reshape(2)
        pos.setflags(write=False)
        object.__setattr__(self, "position", pos)
        if self.case not in _ENTRY_CASES:
            raise ValueError(f"case: must be one of {_ENTRY_CASES} (got {self.case!r})")


def entry_point(start: ArrayLike, goal: ArrayLike, trap: ArrayLike) -> EntryPoint:
    """Entry point p_e of Definition 1 for victim start p_v(0), goal p_g and trap p_t.

    The paper's Fig. ``fig-th2-1`` is missing from the text, so the regions are interpreted as
    follows. In the T_g frame (see module docstring), with ``s = (p_t - start) . u`` and
    ``n = cross(u, p_t - start)``, the X'-Y' axes are the directions at -45 and +45 deg to T_g:

    * A1, ``0 <= s <= L`` (band between the normals of T_g at start and goal): p_e is the
      perpendicular projection ``start + s u`` (eq. 20, argmin over the points of T_g).
    * A4, ``s < 0`` and ``|n| > -s`` (behind the start, outside the backward 45-deg cone): p_e is
      the projection of p_t along the X' or Y' direction onto T_g, i.e. ``start + (s + |n|) u``,
      clipped to the segment [start, goal].
    * A2, ``s < 0`` and ``|n| <= -s`` (inside the backward 45-deg cone): no exact p_e, "the earlier
      the better": returns ``start`` with ``exact=False``.
    * A3, ``s > L`` (beyond the goal): no exact p_e, "the later the better": returns ``goal`` with
      ``exact=False``.

    Raises ValueError if start == goal.
    """
    s0, u, nrm, length = _goal_frame(start, goal)
    rel = np.asarray(trap, dtype=float) - s0
    s = float(rel @ u)
    n = float(rel @ nrm)
    if 0.0 <= s <= length:
        return EntryPoint(s0 + s * u, "A1", True, s, n)
    if s > length:
        return EntryPoint(np.asarray(goal, dtype=float), "A3", False, s, n)
    if abs(n) > -s:
        t = min(max(s + abs(n), 0.0), length)
        return EntryPoint(s0 + t * u, "A4", True, s, n)
    return EntryPoint(s0, "A2", False, s, n)


def ideal_path(entry: EntryPoint | ArrayLike, trap: ArrayLike) -> float:
    """Ideal attack path length d_te = ||p_e - p_t|| (length units)."""
    pe = entry.position if isinstance(entry, EntryPoint) else np.asarray(entry, dtype=float)
    d = np.asarray(trap, dtype=float) - pe
    return float(np.hypot(d[0], d[1]))


# --------------------------------------------------------------------------- eq. (21)


def pre_attack_side_ok(
    p_a: ArrayLike, start: ArrayLike, goal: ArrayLike, trap: ArrayLike
) -> NDArray[np.bool_] | bool:
    """Second line of eq. (21): ``I_T(T_g, p_a) * I_T(T_g, p_t) < 0``.

    True when the attacker position(s) ``p_a`` (shape (2,) or (n, 2)) lie strictly on the other
    side of the line T_g (start -> goal) than the trap. False whenever either is on T_g.
    """
    s0 = np.asarray(start, dtype=float)
    direction = np.asarray(goal, dtype=float) - s0
    prod = np.asarray(indicator(s0, direction, p_a)) * indicator(s0, direction, trap)
    ok = prod < 0
    return bool(ok) if ok.ndim == 0 else ok


def pre_attack_position(
    victim_position: ArrayLike,
    heading: float,
    radius: float,
    alpha: tuple[float, float],
    start: ArrayLike,
    goal: ArrayLike,
    trap: ArrayLike,
    distance_fraction: float = 0.6,
) -> NDArray[np.float64]:
    """Initial attack position p_a(a_s + 1) satisfying both lines of eq. (21); shape (2,).

    The point is placed at distance ``rho = distance_fraction * radius`` (length units) from the
    victim at ``victim_position`` with heading ``heading`` (rad) and detection sector
    ``(radius, alpha)``. Choice of bearing: the circle of radius rho meets the far half-plane
    of T_g (the side opposite the trap) in an open arc; the arc is intersected with the sector's
    bearing interval ``[alpha_low, alpha_high]`` and the midpoint of the longest intersection is
    taken. For a victim on T_g heading along it with a symmetric sector [-a, a], this is the bearing
    -a/2 (trap on the left) or +a/2 (trap on the right): in the middle of the far half-sector.

    Raises ValueError if the trap lies on T_g, ``distance_fraction`` is not in (0, 1), or no
    point of the sector at radius rho lies on the far side of T_g, or the chosen point clears T_g
    by less than ``max(1e-6 rho, 1e-8)`` (a vanishingly thin feasible arc, where rounding decides).
    """
    if not 0.0 < distance_fraction < 1.0:
        raise ValueError(f"distance_fraction: must be in (0, 1) (got {distance_fraction})")
    if not radius > 0.0:
        raise ValueError(f"radius: must be > 0 (got {radius})")
    s0, _, nrm, _ = _goal_frame(start, goal)
    trap_side = indicator(s0, np.asarray(goal, dtype=float) - s0, trap)
    if trap_side == 0:
        raise ValueError("trap: lies on T_g, so no side of T_g is opposite to it (eq. 21)")
    far = -trap_side * nrm  # unit normal of T_g pointing away from the trap
    pv = np.asarray(victim_position, dtype=float)
    rho = distance_fraction * radius
    e = float((pv - s0) @ far)  # victim's offset towards the far side
    # p = pv + rho * w(theta) is on the far side iff e + rho * cos(theta - theta_far) > 0.
    half = float(np.arccos(np.clip(-e / rho, -1.0, 1.0)))
    centre = float(wrap_angle(np.arctan2(far[1], far[0]) - heading))
    lo, hi = float(alpha[0]), float(alpha[1])
    best: tuple[float, float] | None = None
    for shift in (-2.0 * np.pi, 0.0, 2.0 * np.pi):
        a, b = max(lo, centre + shift - half), min(hi, centre + shift + half)
        if b > a and (best is None or b - a > best[1] - best[0]):
            best = (a, b)
    if best is None:
        raise ValueError(
            "no point of the detection sector at distance "
            f"{rho:g} lies on the far side of T_g from the trap"
        )
    phi = 0.5 * (best[0] + best[1])
    pa = pv + rho * np.array([np.cos(heading + phi), np.sin(heading + phi)])
    margin = max(1e-6 * rho, 1e-8)  # clearance from T_g, well above indicator()'s tolerance
    if not (
        float((pa - s0) @ far) >= margin
        and in_detection_area(pa, pv, heading, radius, alpha)
        and pre_attack_side_ok(pa, start, goal, trap)
    ):  # a vanishingly thin feasible arc
        raise ValueError("the feasible bearing interval for eq. (21) is too thin at this radius")
    return pa


def dubins_length(pose: NDArray, target: ArrayLike, radius: NDArray | float) -> NDArray:
    """Length (n,) of the shortest turn-then-straight path of turning radius ``radius`` from
    ``pose`` (n, 3) to the point ``target`` (2,): the arc on the circle toward the target's
    side, or, when the target lies inside that circle, on the other one."""
    pose = np.atleast_2d(np.asarray(pose, dtype=float))
    dx, dy = target[0] - pose[:, 0], target[1] - pose[:, 1]
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    x, y = c * dx + s * dy, -s * dx + c * dy  # the target in the body frame
    r = np.broadcast_to(np.asarray(radius, dtype=float), x.shape)
    best = np.full(x.shape, np.inf)
    for side in (np.abs(y), -np.abs(y)):  # turn toward the target's side, then away from it
        dc = np.hypot(x, side - r)
        ok = dc >= r
        beta = np.arctan2(side - r, x) - np.arccos(np.clip(r / np.maximum(dc, 1e-12), -1, 1))
        arc = np.mod(beta + np.pi / 2, 2 * np.pi)
        length = r * arc + np.sqrt(np.maximum(dc**2 - r**2, 0.0))
        best = np.where(ok, np.minimum(best, length), best)
    return best


# --------------------------------------------------------------------------- Theorem 2


@dataclass(frozen=True, eq=False)
class ConvergenceRegion:
    """Theorem 2's region A_z1 \\ A_z2 for start p_v0, goal p_g and minimal turning radius r_min.

    Traps inside it are *not* covered by the convergence guarantee of Theorem 2. Construction
    (text after "In the X'-Y' coordinate frame ..."), carried out in the T_g frame:

    * T_c1, T_c2: circles of radius r_min tangent to T_g at the start, centres
      ``start +/- r_min * n``; c1 is the one on the left of T_g (so that b1 > 0 below).
    * T_l1, T_l2: tangent lines from the goal to T_c1, T_c2. T_g itself is tangent to both circles
      and passes through the goal, so "the" tangent is the *other* one: it leaves the goal backwards
      at angle ``2*beta`` to T_g, ``beta = atan(r_min / L)``, on the circle's side.
    * X'-Y' frame: origin at the start, Y' at +45 deg and X' at -45 deg to T_g (right-handed), so
      that the goal has x^g = y^g = L / sqrt(2) > 0. There T_g is y = x and T_li is
      y = a_i x + b_i with a_1 = tan(45deg - 2 beta), a_2 = tan(45deg + 2 beta), b_1 > 0 > b_2
      when r_min < L tan(22.5deg), matching the signs stated in the paper.
    * I_T(T_l1, p) <= 0 and I_T(T_l2, p) >= 0 are evaluated as "on the same side of T_li as the
      start, or on T_li" (identical to the paper's sign(y - a_i x - b_i) whenever its slope signs
      hold, and still well defined otherwise). ``x <= x^g, y <= y^g`` is the X'-Y' quadrant behind
      the goal (it contains the start); it is redundant when r_min < L tan(22.5deg).
    * A_z1 is therefore the wedge with apex at the goal, half-angle 2 beta around the backward
      T_g ray; A_z2 is the part of A_z1 outside (or on) both circles and not farther from the goal
      than the start. A_z1 \\ A_z2 = A_z1 points strictly inside a circle or farther than L from
      the goal.

    Fields: ``start``, ``goal`` (shape (2,)), ``r_min`` (length units).
    """

    start: NDArray[np.float64]
    goal: NDArray[np.float64]
    r_min: float

    def __post_init__(self) -> None:
        for name in ("start", "goal"):
            v = np.array(getattr(self, name), dtype=float).reshape(2)
            v.setflags(write=False)
            object.__setattr__(self, name, v)
        if not (np.isfinite(self.r_min) and self.r_min > 0.0):
            raise ValueError(f"r_min: must be > 0 (got {self.r_min})")
        _goal_frame(self.start, self.goal)  # validates start != goal

    @property
    def length(self) -> float:
        """L = ||goal - start||."""
        return _goal_frame(self.start, self.goal)[3]

    @property
    def beta(self) -> float:
        """Half the angle (rad) between T_g and each tangent line T_li at the goal."""
        return float(np.arctan2(self.r_min, self.length))

    @property
    def centres(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Centres p_c1 (left of T_g) and p_c2 (right of T_g), shape (2,) each."""
        s0, _, nrm, _ = _goal_frame(self.start, self.goal)
        return s0 + self.r_min * nrm, s0 - self.r_min * nrm

    @property
    def tangent_directions(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Unit directions of T_l1, T_l2 leaving the goal backwards (towards their circles)."""
        _, u, _, _ = _goal_frame(self.start, self.goal)
        return _rot(-u, -2.0 * self.beta), _rot(-u, 2.0 * self.beta)

    def xy_prime_axes(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Unit X' and Y' axes (world coordinates): T_g rotated by -45 and +45 deg."""
        _, u, _, _ = _goal_frame(self.start, self.goal)
        return _rot(u, -np.pi / 4.0), _rot(u, np.pi / 4.0)

    def slope_intercepts(self) -> tuple[float, float, float, float]:
        """(a1, b1, a2, b2) of T_l1: y = a1 x + b1 and T_l2: y = a2 x + b2 in the X'-Y' frame."""
        ex, ey = self.xy_prime_axes()
        g = self.goal - self.start
        gx, gy = float(g @ ex), float(g @ ey)
        out: list[float] = []
        for d in self.tangent_directions:
            a = float((d @ ey) / (d @ ex))
            out += [a, gy - a * gx]
        return out[0], out[1], out[2], out[3]

    def in_az1(self, p: ArrayLike, tol: float = 1e-9) -> NDArray[np.bool_] | bool:
        """Membership in A_z1 (closed), ``p`` of shape (2,) or (n, 2)."""
        pts = np.asarray(p, dtype=float)
        ok = np.ones(pts.shape[:-1], dtype=bool)
        for d in self.tangent_directions:
            side_start = indicator(self.goal, d, self.start, tol)
            ok &= np.asarray(indicator(self.goal, d, pts, tol)) * side_start >= 0
        rel = pts - self.goal
        for axis in self.xy_prime_axes():
            ok &= rel @ axis <= tol
        return bool(ok) if ok.ndim == 0 else ok

    def in_az2(self, p: ArrayLike, tol: float = 1e-9) -> NDArray[np.bool_] | bool:
        """Membership in A_z2 (closed), ``p`` of shape (2,) or (n, 2)."""
        pts = np.asarray(p, dtype=float)
        ok = np.asarray(self.in_az1(pts, tol))
        for c in self.centres:
            ok = ok & (np.linalg.norm(pts - c, axis=-1) >= self.r_min - tol)
        ok = ok & (np.linalg.norm(pts - self.goal, axis=-1) <= self.length + tol)
        return bool(ok) if ok.ndim == 0 else ok

    def contains(self, p: ArrayLike, tol: float = 1e-9) -> NDArray[np.bool_] | bool:
        """True for p in A_z1 \\ A_z2 (traps *not* guaranteed by Theorem 2); p: (2,) or (n, 2)."""
        ok = np.asarray(self.in_az1(p, tol)) & ~np.asarray(self.in_az2(p, tol))
        return bool(ok) if ok.ndim == 0 else ok


def convergence_region(start: ArrayLike, goal: ArrayLike, r_min: float) -> ConvergenceRegion:
    """Theorem 2's forbidden trap region A_z1 \\ A_z2 (see ConvergenceRegion); r_min > 0."""
    return ConvergenceRegion(np.asarray(start, dtype=float), np.asarray(goal, dtype=float), r_min)


# --------------------------------------------------------------------------- Theorem 4


def theorem4_bounds(d_te: float, r_min: float, r_max: float) -> tuple[float, float]:
    """Bounds (lower, upper) on C_s - C_s^* of Theorem 4, eq. (30), in length units.

    lower = (pi/2 + xi - cos xi) r_min + d_te (cos xi - 1) (Pattern 1 with r = r_min),
    upper = (7 pi / 6 - 1 - sqrt 3) r_max (Pattern 2 with r = r_max),
    xi = arcsin(r_min / (d_te - r_min)). Valid for d_te > 2 r_min; raises ValueError otherwise,
    or if r_min < 0 or r_max < r_min.
    """
    if r_min < 0.0:
        raise ValueError(f"r_min: must be >= 0 (got {r_min})")
    if r_max < r_min:
        raise ValueError(f"r_max: must be >= r_min = {r_min} (got {r_max})")
    if not d_te > 2.0 * r_min:
        raise ValueError(f"d_te: must be > 2 r_min = {2.0 * r_min} (got {d_te})")
    xi = float(np.arcsin(r_min / (d_te - r_min)))
    lower = (np.pi / 2.0 + xi - np.cos(xi)) * r_min + d_te * (np.cos(xi) - 1.0)
    upper = (7.0 * np.pi / 6.0 - 1.0 - np.sqrt(3.0)) * r_max
    return float(lower), float(upper)
