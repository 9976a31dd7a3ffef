"""Seeded random layouts for Monte Carlo studies: where the victim starts and goes, where the
trap is and how noisy the attacker's sensor is, each a change of a base preset.

Layout ``i`` of seed ``s`` is drawn from its own generator (``default_rng([s, i])``), so the
first layouts of a longer draw are those of a shorter one. Lengths in metres (the base
preset's unit), angles in degrees.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from mpcattack.errors import InputError
from mpcattack.experiment import check_reach, theorem2_warning
from mpcattack.geometry import convergence_region
from mpcattack.registry import make_victim
from mpcattack.scenarios import Scenario, load_scenario

SIGMAS = (0.01, 0.02, 0.05)  # sensor noise std per axis, m
START_BOX = 5.0  # half-width of the box around the base preset's victim start, m
GOAL_DISTANCE = (12.0, 20.0)  # goal from the start, m
TRAP_DISTANCE = (4.0, 15.0)  # trap from the start, m
GOAL_CLEARANCE = 2.0  # no trap closer than this to the goal, m
KINDS = ("dwa", "apf")  # the built-in victims a scenario's victim.kind names
ATTEMPTS = 10_000  # trap draws before a layout is given up


Point = tuple[float, float]


@dataclass(frozen=True)
class Layout:
    """One random variant of ``base``: victim ``kind`` from ``start`` (heading ``heading_deg``,
    toward ``goal``), ``trap``, sensor noise ``sigma`` (m); ``inside_region``: Theorem 2 covers
    the trap (always for a holonomic victim); ``attacker_start`` keeps the base preset's offset
    from the victim start, turned with the start->goal direction."""

    index: int
    kind: str
    start: Point
    heading_deg: float
    goal: Point
    trap: Point
    sigma: float
    inside_region: bool
    label: str
    attacker_start: Point
    base: str = "paper-sim"

    def overrides(self) -> list[str]:
        """The ``--set KEY=VALUE`` texts that turn ``base`` into this layout."""
        return [f'victim.kind="{self.kind}"', f"victim.start={_toml(self.start)}",
                f"victim.heading_deg={self.heading_deg!r}", f"victim.goal={_toml(self.goal)}",
                f"attacker.start={_toml(self.attacker_start)}",
                f"attack.traps=[{_toml(self.trap)}]", f"sensor.noise_sigma={self.sigma!r}"]

    def scenario(self, overrides: Sequence[str] = ()) -> Scenario:
        """The base preset with this layout and then ``overrides`` (``KEY=VALUE``) set."""
        return load_scenario(self.base, [*self.overrides(), *overrides])


def _toml(p: Point) -> str:
    return f"[{p[0]!r}, {p[1]!r}]"


def _mm(v: np.ndarray) -> Point:
    return round(float(v[0]), 3), round(float(v[1]), 3)


def _unit(angle: float) -> np.ndarray:
    return np.array([math.cos(angle), math.sin(angle)])


def in_convergence_region(layout: Layout) -> bool:
    """Theorem 2 covers ``layout.trap``: it lies outside A_z1 \\ A_z2
    (``geometry.ConvergenceRegion`` with r_min = v_max / omega_max); always for a holonomic
    victim, whose region vanishes."""
    if make_victim(layout.kind).kinematics != "unicycle":
        return True
    v = layout.scenario().victim
    region = convergence_region(v.start, v.goal, v.max_speed / v.max_yaw_rate)
    return not region.contains(layout.trap)


def _admissible(trap: Point, scenario: Scenario, kinematics: str, outside: bool) -> bool:
    """A trap TRAP_DISTANCE from the start, GOAL_CLEARANCE from the goal, within reach, and
    (unicycle) inside Theorem 2's region, or in its excluded wedge when ``outside``."""
    v = scenario.victim
    p = np.asarray(trap)
    if not (TRAP_DISTANCE[0] <= math.dist(p, v.start) <= TRAP_DISTANCE[1]
            and math.dist(p, v.goal) > GOAL_CLEARANCE):
        return False
    try:
        check_reach(p, scenario, "trap")
    except InputError:
        return False
    return kinematics != "unicycle" or (theorem2_warning(p, scenario, kinematics) is None) \
        != outside


def _trap(rng: np.random.Generator, scenario: Scenario, kinematics: str,
          outside: bool) -> Point:
    """A trap uniform over the admissible area, or (``outside``) over the excluded wedge."""
    v = scenario.victim
    start, goal = np.asarray(v.start), np.asarray(v.goal)
    length = math.dist(start, goal)
    back = math.atan2(*(start - goal)[::-1])
    half = 2 * math.atan2(v.max_speed / v.max_yaw_rate, length)  # the wedge's half-angle
    lo, hi = TRAP_DISTANCE
    for _ in range(ATTEMPTS):
        if outside:  # from the goal, back through the start and beyond it
            p = goal + rng.uniform(length + lo, length + hi) * _unit(back + rng.uniform(-half,
                                                                                   half))
        else:
            p = start + math.sqrt(rng.uniform(lo**2, hi**2)) * _unit(rng.uniform(-math.pi,
                                                                               math.pi))
        trap = _mm(p)
        if _admissible(trap, scenario, kinematics, outside):
            return trap
    raise InputError(f"layouts: no admissible trap in {ATTEMPTS} draws for {scenario.name} "
                     f"(start {v.start}, goal {v.goal})")


def draw_layouts(n: int, seed: int, kinds: Sequence[str] = KINDS, outside_share: float = 0.2,
                 base: str = "paper-sim") -> list[Layout]:
    """``n`` layouts of ``base``, victims ``kinds`` in turn. The start lies in a box of
    half-width START_BOX around the base's, the goal GOAL_DISTANCE from it in a random
    direction, sigma one of SIGMAS; of the unicycle layouts, every one whose running share
    ``outside_share`` rounds up places its trap in Theorem 2's excluded wedge (``inside_region``
    False, "outside Theorem 2" in the label), the others inside the region."""
    if n < 1:
        raise InputError(f"--layouts: must be >= 1 (got {n})")
    if not 0.0 <= outside_share <= 1.0:
        raise InputError(f"outside_share: must lie in [0, 1] (got {outside_share})")
    if not kinds or any(k not in KINDS for k in kinds):
        raise InputError(f"kinds: must be some of {', '.join(KINDS)} (got {list(kinds)})")
    sc = load_scenario(base)
    v = sc.victim
    base_start, offset = np.asarray(v.start), np.subtract(sc.attacker.start, v.start)
    base_dir = math.atan2(*np.subtract(v.goal, v.start)[::-1])
    layouts, unicycles = [], 0
    for i in range(n):
        rng = np.random.default_rng([seed, i])
        kind = kinds[i % len(kinds)]
        kinematics = make_victim(kind).kinematics
        outside = False
        if kinematics == "unicycle":
            outside = math.floor((unicycles + 1) * outside_share + 0.5) > math.floor(
                unicycles * outside_share + 0.5)
            unicycles += 1
        start = np.asarray(_mm(base_start + rng.uniform(-START_BOX, START_BOX, 2)))
        direction = rng.uniform(-math.pi, math.pi)
        goal = _mm(start + rng.uniform(*GOAL_DISTANCE) * _unit(direction))
        sigma = float(rng.choice(SIGMAS))
        turn = direction - base_dir
        rotation = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]])
        scenario = replace(sc, victim=replace(v, start=_mm(start), goal=goal))
        trap = _trap(rng, scenario, kinematics, outside)
        rel = np.subtract(trap, start)
        bearing = math.degrees(math.atan2(*rel[::-1]) - direction)
        label = (f"L{i} {kind}: trap {np.hypot(*rel):.1f} m at {(bearing + 180) % 360 - 180:+.0f} "
                 f"deg from T_g, sigma {sigma:g} m" + (", outside Theorem 2" if outside else ""))
        layouts.append(Layout(
            i, kind, _mm(start), round(math.degrees(direction), 3), goal, trap, sigma,
            not outside, label, _mm(start + rotation @ offset), base))
    return layouts
