"""Can an attacker the victim sees push a holonomic victim toward a trap? A steady-state map.

For a holonomic victim whose sensor sector faces its motion, hold the victim on the ideal line
from the entry point p_e to the trap (``--along``: fractions of the way, 0 is p_e) with its
sensor aimed at the trap, place the attacker anywhere it would perceive (distance ``eta..D``,
bearing inside ``alpha``, clear of the static obstacles, on a grid), and let the velocity
command settle under the attacker and the static obstacles the victim perceives there. The
largest settled speed along the trap direction over all placements is ``forward``: if it is
<= 0, no placement the victim perceives drives it along the ideal line there while it faces the
trap, and any progress has to come from the sensor's lag behind a turning motion
(``victim.apf.heading_rate``) or from a detour off the line. This uses the true victim (an
oracle map, labelled).

    python studies/apf_reachability.py --scenario paper-sim --victim apf
    python studies/apf_reachability.py --scenario paper-lab-shortest --along 0 0.25 0.5 0.75
"""

from __future__ import annotations

import argparse

import numpy as np

from mpcattack.geometry import entry_point, wrap_angle
from mpcattack.scenarios import load_scenario
from mpcattack.victims import make_victim
from mpcattack.victims.base import VictimState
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


def reachability(scenario, victim, trap, along: float = 0.0, n_distance: int = 22,
                 n_bearing: int = 61) -> dict:
    """The best placement for pushing along the trap direction, with the victim ``along`` of
    the way from p_e (Definition 1) to the trap."""
    v, a = scenario.victim, scenario.attacker
    p_e = entry_point(v.start, v.goal, trap).position
    psi = float(np.arctan2(trap[1] - p_e[1], trap[0] - p_e[0]))
    direction = np.array([np.cos(psi), np.sin(psi)])
    here = p_e + along * (np.asarray(trap, dtype=float) - p_e)
    statics = static_obstacles(scenario)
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
    return {"trap": [float(t) for t in trap], "along": float(along), "at": here.tolist(),
            "statics_seen": len(seen), "forward_without_attacker": float(alone),
            "goal_off_trap_deg": float(np.degrees(abs(wrap_angle(goal_angle)))), **best}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-sim")
    ap.add_argument("--victim", default="apf")
    ap.add_argument("--along", type=float, nargs="+", default=[0.0], metavar="F",
                    help="where the victim is held: fractions of the way from p_e to the trap "
                         "(0 <= F < 1; default 0, p_e)")
    args = ap.parse_args()
    bad = [f for f in args.along if not 0.0 <= f < 1.0]
    if bad:
        raise SystemExit(f"--along: fractions must be in [0, 1) (got {bad[0]})")
    sc = load_scenario(args.scenario)
    victim = make_victim(args.victim)
    if victim.kinematics != "holonomic":
        raise SystemExit(f"--victim: must be holonomic (got {args.victim}, "
                         f"{victim.kinematics})")
    unit = sc.length_unit
    print(f"{sc.name}, {args.victim} victim (true model, oracle map)\n")
    print(f"| trap | along | victim at | goal off trap direction (deg) | statics seen "
          f"| forward without attacker ({unit}/s) | best forward speed ({unit}/s) "
          f"| at distance ({unit}) | at bearing (deg) | command off trap direction (deg) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for trap in sc.attack.traps:
        for f in args.along:
            r = reachability(sc, victim, np.asarray(trap, dtype=float), f)
            print(f"| {tuple(r['trap'])} | {f:g} | ({r['at'][0]:.4g}, {r['at'][1]:.4g}) "
                  f"| {r['goal_off_trap_deg']:.1f} | {r['statics_seen']} "
                  f"| {r['forward_without_attacker']:.3g} | {r['forward']:.3g} "
                  f"| {r['distance']:.3g} | {r['bearing_deg']:.1f} | {r['error_deg']:.1f} |")


if __name__ == "__main__":
    main()
