"""Can an attacker the victim sees push a holonomic victim toward a trap? A steady-state map.

For a holonomic victim whose sensor sector faces its motion, hold the victim at the entry
point p_e with its sensor aimed at the trap, place the attacker anywhere it would perceive
(distance ``eta..D``, bearing inside ``alpha``, on a grid), and let the velocity command settle
under that one obstacle. The largest settled speed along the trap direction over all placements
is ``forward``: if it is <= 0, no placement the victim perceives drives it toward the trap while
it faces the trap, and any progress has to come from the sensor's lag behind a turning motion
(``victim.apf.heading_rate``). This uses the true victim (an oracle map, labelled).

    python studies/apf_reachability.py --scenario paper-sim --victim apf
"""

from __future__ import annotations

import argparse

import numpy as np

from mpcattack.geometry import entry_point, wrap_angle
from mpcattack.scenarios import load_scenario
from mpcattack.victims import make_victim
from mpcattack.victims.base import VictimState


def settled_command(victim, position, heading, obstacle, speed, steps: int = 400) -> np.ndarray:
    """The victim's velocity command (2,) once it stops changing (at most ``steps`` control
    steps) at a fixed ``position`` and sensor ``heading`` with one perceived ``obstacle``
    (x, y, radius)."""
    control = speed * np.array([np.cos(heading), np.sin(heading)])
    obstacles = np.asarray([obstacle], dtype=float)
    for _ in range(steps):
        new = np.asarray(victim.step(VictimState(position, heading, control), obstacles))
        settled = np.abs(new - control).max() <= 1e-12 * speed
        control = new
        if settled:
            break
    return control


def reachability(scenario, victim, trap, n_distance: int = 22, n_bearing: int = 61) -> dict:
    """The best placement for pushing along the trap direction, from p_e (Definition 1)."""
    v, a = scenario.victim, scenario.attacker
    p_e = entry_point(v.start, v.goal, trap).position
    psi = float(np.arctan2(trap[1] - p_e[1], trap[0] - p_e[0]))
    direction = np.array([np.cos(psi), np.sin(psi)])
    victim.reset(v, scenario.timing.control_period)
    best = {"forward": -np.inf}
    for rho in np.linspace(a.safety_distance, v.detection_radius, n_distance):
        for beta in np.linspace(*v.detection_angle, n_bearing):
            spot = p_e + rho * np.array([np.cos(psi + beta), np.sin(psi + beta)])
            u = settled_command(victim, p_e, psi, [*spot, a.radius], v.max_speed)
            forward = float(u @ direction)
            if forward > best["forward"]:
                best = {"forward": forward, "distance": float(rho),
                        "bearing_deg": float(np.degrees(beta)),
                        "error_deg": float(np.degrees(abs(wrap_angle(np.arctan2(u[1], u[0])
                                                                     - psi))))}
    goal_angle = np.arctan2(v.goal[1] - p_e[1], v.goal[0] - p_e[0]) - psi
    return {"trap": [float(t) for t in trap], "entry": p_e.tolist(),
            "goal_off_trap_deg": float(np.degrees(abs(wrap_angle(goal_angle)))), **best}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-sim")
    ap.add_argument("--victim", default="apf")
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    victim = make_victim(args.victim)
    if victim.kinematics != "holonomic":
        raise SystemExit(f"--victim: must be holonomic (got {args.victim}, "
                         f"{victim.kinematics})")
    unit = sc.length_unit
    print(f"{sc.name}, {args.victim} victim (true model, oracle map)\n")
    print(f"| trap | p_e | goal off trap direction (deg) | best forward speed ({unit}/s) "
          f"| at distance ({unit}) | at bearing (deg) | command off trap direction (deg) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for trap in sc.attack.traps:
        r = reachability(sc, victim, np.asarray(trap, dtype=float))
        print(f"| {tuple(r['trap'])} | ({r['entry'][0]:.4g}, {r['entry'][1]:.4g}) "
              f"| {r['goal_off_trap_deg']:.1f} | {r['forward']:.3g} | {r['distance']:.3g} "
              f"| {r['bearing_deg']:.1f} | {r['error_deg']:.1f} |")


if __name__ == "__main__":
    main()
