"""Can an attacker the victim sees push a holonomic victim toward a trap? The victim's settled
velocity command at a held pose, and the best attacker placement for pushing it along the trap
direction (the true victim: an oracle map). ``studies/apf_reachability.py`` is its command line.
"""

from __future__ import annotations

import numpy as np

from mpcattack.geometry import entry_point, wrap_angle
from mpcattack.protocols import VictimState
from mpcattack.world.perception import perceived
from mpcattack.world.simulator import static_obstacles


def settled_command(victim, position, heading, obstacles, speed, steps: int = 400) -> np.ndarray:
    """The victim's velocity command (2,) once it stops changing (at most ``steps`` control
    steps) at a fixed ``position`` and sensor ``heading`` with the perceived ``obstacles``
    (m, 3: x, y, radius)."""
    control = speed * np.array([np.cos(heading), np.sin(heading)])
    obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    for _ in range(steps):
        new = np.asarray(victim.step(VictimState(position, heading, control), obstacles))
        settled = np.abs(new - control).max() <= 1e-12 * speed
        control = new
        if settled:
            break
    return control


def reachability(scenario, victim, trap, along: float = 0.0, offset: float = 0.0,
                 n_distance: int = 22, n_bearing: int = 61) -> dict:
    """The best placement for pushing along the trap direction, with the victim ``along`` of
    the way from p_e (Definition 1) to the trap and ``offset`` (length) to the right of that
    line."""
    v, a = scenario.victim, scenario.attacker
    p_e = entry_point(v.start, v.goal, trap).position
    psi = float(np.arctan2(trap[1] - p_e[1], trap[0] - p_e[0]))
    direction = np.array([np.cos(psi), np.sin(psi)])
    right = np.array([direction[1], -direction[0]])
    here = p_e + along * (np.asarray(trap, dtype=float) - p_e) + offset * right
    statics = static_obstacles(scenario)
    clear = bool(np.all(np.hypot(*(statics[:, :2] - here).T) >= statics[:, 2] + v.radius))
    seen = perceived(statics, here, psi, v)
    victim.reset(v, scenario.timing.control_period)
    best = {"forward": -np.inf, "distance": np.nan, "bearing_deg": np.nan, "error_deg": np.nan}
    for rho in np.linspace(a.safety_distance, v.detection_radius, n_distance):
        for beta in np.linspace(*v.detection_angle, n_bearing):
            spot = here + rho * np.array([np.cos(psi + beta), np.sin(psi + beta)])
            if np.any(np.hypot(*(statics[:, :2] - spot).T) < statics[:, 2] + a.radius):
                continue  # the attacker cannot stand there
            u = settled_command(victim, here, psi, np.vstack([seen, [*spot, a.radius]]),
                                v.max_speed)
            forward = float(u @ direction)
            if forward > best["forward"]:
                best = {"forward": forward, "distance": float(rho),
                        "bearing_deg": float(np.degrees(beta)),
                        "error_deg": float(np.degrees(abs(wrap_angle(np.arctan2(u[1], u[0])
                                                                     - psi))))}
    alone = settled_command(victim, here, psi, seen, v.max_speed) @ direction
    goal_angle = np.arctan2(v.goal[1] - here[1], v.goal[0] - here[0]) - psi
    return {"trap": [float(t) for t in trap], "along": float(along), "offset": float(offset),
            "at": here.tolist(), "clear": clear,
            "statics_seen": len(seen), "forward_without_attacker": float(alone),
            "goal_off_trap_deg": float(np.degrees(abs(wrap_angle(goal_angle)))), **best}
