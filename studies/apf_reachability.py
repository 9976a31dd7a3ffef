"""Can an attacker the victim sees push a holonomic victim toward a trap? A steady-state map.

For a holonomic victim (it senses the full circle of radius D by default; ``--set
'victim.holonomic_detection_angle_deg=[-75, 75]'`` gives the motion-facing sector variant), hold
the victim on the ideal line
from the entry point p_e to the trap (``--along``: fractions of the way, 0 is p_e), or on a
line beside it (``--offset``: lateral shifts, > 0 to the right of p_e -> p_t), with its sensor
aimed along the line, place the attacker anywhere it would perceive (distance ``eta..D``,
bearing inside ``alpha``, clear of the static obstacles, on a grid), and let the velocity
command settle under the attacker and the static obstacles the victim perceives there. The
largest settled speed along the trap direction over all placements is ``forward``: if it is
<= 0, no placement the victim perceives drives it along the ideal line there while it faces the
trap, and any progress has to come from the sensor's lag behind a turning motion
(``victim.apf.heading_rate``) or from a detour off the line. This uses the true victim (an
oracle map, labelled).

    python studies/apf_reachability.py --scenario paper-sim --victim apf
    python studies/apf_reachability.py --scenario paper-sim \
        --set 'victim.holonomic_detection_angle_deg=[-75, 75]'
    python studies/apf_reachability.py --scenario paper-lab-shortest --along 0 0.2 0.4 0.6 0.8
    python studies/apf_reachability.py --scenario paper-lab-shortest --along 0 0.2 0.4 \
        --offset -300 -150 0 150 300
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from mpcattack.scenarios import load_scenario, sensing
from mpcattack.study.reachability import reachability
from mpcattack.victims import make_victim


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-sim")
    ap.add_argument("--victim", default="apf")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="change a scenario field, e.g. "
                         "'victim.holonomic_detection_angle_deg=[-75, 75]'")
    ap.add_argument("--along", type=float, nargs="+", default=[0.0], metavar="F",
                    help="where the victim is held: fractions of the way from p_e to the trap "
                         "(0 <= F < 1; default 0, p_e)")
    ap.add_argument("--offset", type=float, nargs="+", default=[0.0], metavar="L",
                    help="lateral shifts of the line (scenario length; > 0: to the right of "
                         "p_e -> p_t; default 0, the ideal line itself)")
    args = ap.parse_args()
    bad = [f for f in args.along if not 0.0 <= f < 1.0]
    if bad:
        raise SystemExit(f"--along: fractions must be in [0, 1) (got {bad[0]})")
    victim = make_victim(args.victim)
    if victim.kinematics != "holonomic":
        raise SystemExit(f"--victim: must be holonomic (got {args.victim}, "
                         f"{victim.kinematics})")
    sc = sensing(load_scenario(args.scenario, args.set), victim.kinematics)
    unit = sc.length_unit
    print(f"{sc.name}, {args.victim} victim (true model, oracle map)\n")
    print(f"| trap | offset ({unit}) | along | victim at | body clear of obstacles "
          f"| goal off trap direction (deg) | statics seen "
          f"| forward without attacker ({unit}/s) | best forward speed ({unit}/s) "
          f"| at distance ({unit}) | at bearing (deg) "
          f"| command off trap direction (deg) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for trap in sc.attack.traps:
        for off, f in itertools.product(args.offset, args.along):
            r = reachability(sc, victim, np.asarray(trap, dtype=float), f, off)
            print(f"| {tuple(r['trap'])} | {off:g} | {f:g} | ({r['at'][0]:.4g}, {r['at'][1]:.4g}) "
                  f"| {'yes' if r['clear'] else 'no (overlaps one)'} "
                  f"| {r['goal_off_trap_deg']:.1f} | {r['statics_seen']} "
                  f"| {r['forward_without_attacker']:.3g} | {r['forward']:.3g} "
                  f"| {r['distance']:.3g} | {r['bearing_deg']:.1f} | {r['error_deg']:.1f} |")


if __name__ == "__main__":
    main()
