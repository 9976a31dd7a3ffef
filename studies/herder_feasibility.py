"""Can a trap be reached at all? A hand-tuned feedback herder, labelled as an oracle.

Not an attack planner: it reads the victim's state (the true one with ``--state true``, or the
attacker's own filter estimate with ``--state estimated``) and holds itself at distance
``--distance`` on the side away from the trap, at a bearing that closes the victim's heading
error to the trap direction:

    bearing = -side * clip(base - gain * error, 0, 1.3)   (rad from the victim's heading)

``error`` is the trap direction minus the heading, positive toward the attacker's far side. It
waits at the entry point p_e (Definition 1, true goal) like Algorithm 2. If this reaches a trap
while the learned planners do not, the victim is herdable there and the planners' prediction
is what fails.

    python studies/herder_feasibility.py --scenario paper-sim --victim dwa --state true
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mpcattack.geometry import entry_point, wrap_angle
from mpcattack.metrics import attack_metrics
from mpcattack.scenarios import load_scenario
from mpcattack.tracking import VictimTracker
from mpcattack.victims import make_victim
from mpcattack.world.simulator import Simulator


class Herder:
    name = "herder (oracle feedback)"

    def __init__(self, trap, base: float, gain: float, distance: float, state: str,
                 kinematics: str) -> None:
        self.trap = np.asarray(trap, dtype=float)
        self.base, self.gain, self.distance = base, gain, distance
        self.state, self.kinematics = state, kinematics
        self.true_state = None  # set by the study to read the simulated victim

    def reset(self, scenario, knowledge) -> None:
        v = scenario.victim
        self.entry = entry_point(v.start, v.goal, self.trap).position
        u = np.subtract(v.goal, v.start) / np.hypot(*np.subtract(v.goal, v.start))
        self.side = 1.0 if u[0] * (self.trap - v.start)[1] - u[1] * (self.trap - v.start)[0] > 0 \
            else -1.0  # +1: the trap is left of T_g, so push from the right
        self.wait = self.entry + 1.5 * np.sqrt(2) * np.array([u[1], -u[0]]) * self.side
        self.mu, self.period = scenario.attacker.max_speed, scenario.timing.sensor_period
        self.tracker = VictimTracker(self.kinematics, scenario)
        self.attack_start, self.estimate = None, None

    def step(self, obs):
        if obs.measurement is not None:
            self.estimate = self.tracker.update(obs.measurement)
        if self.state == "true":
            pos, th = self.true_state().position, self.true_state().heading
        elif self.estimate is None:
            return np.zeros(2)
        else:
            pos, th = self.estimate.position, self.estimate.heading
        if self.attack_start is None and np.hypot(*(pos - self.entry)) > 0.2:
            target = self.wait
        else:
            if self.attack_start is None:
                self.attack_start = obs.step
            error = self.side * wrap_angle(np.arctan2(*(self.trap - pos)[::-1]) - th)
            bearing = -self.side * np.clip(self.base - self.gain * error, 0.0, 1.3)
            target = pos + self.distance * np.array([np.cos(th + bearing), np.sin(th + bearing)])
        d = target - obs.attacker_position
        return d / max(np.hypot(*d), 1e-12) * min(self.mu, np.hypot(*d) / self.period)


def run(scenario_name: str, victim: str, trap, seed: int, state: str, base: float, gain: float,
        distance: float, out: Path | None = None) -> dict:
    """One herded run; with ``out`` its trajectory is saved there (for studies/attack_trace.py)."""
    sc = load_scenario(scenario_name)
    body = make_victim(victim)
    herder = Herder(trap, base, gain, distance, state, body.kinematics)
    sim = Simulator(sc, body, herder, seed=seed, trap=trap)
    advance, box = sim._advance, {}

    def spy(state_, control, dt):  # the simulated victim's state, for --state true only
        box["s"] = advance(state_, control, dt)
        return box["s"]

    sim._advance = spy
    box["s"] = sim.initial_state()
    herder.true_state = lambda: box["s"]
    traj = sim.run()
    traj.meta["attack_start"] = herder.attack_start
    if out is not None:
        traj.save(out / f"herder-{trap[0]:g},{trap[1]:g}-base{base:g}-{state}-s{seed}.npz")
    return attack_metrics(traj, sc, trap, herder.attack_start, kinematics=sim.victim.kinematics)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="paper-sim")
    p.add_argument("--victim", default="dwa")
    p.add_argument("--state", choices=["true", "estimated"], default="true")
    p.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1")
    p.add_argument("--bases", type=float, nargs="+", default=[0.6, 0.8, 0.9, 1.1],
                   help="base bearings (rad) to try")
    p.add_argument("--gain", type=float, default=1.0)
    p.add_argument("--distance", type=float, default=1.2, help="scenario length units")
    p.add_argument("--out", type=Path, default=None,
                   help="save each run's trajectory in this folder")
    args = p.parse_args()
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
    sc = load_scenario(args.scenario)
    print("| trap | base (rad) | state | success | path ratio (median) |")
    print("| --- | --- | --- | --- | --- |")
    for trap in sc.attack.traps:
        for base in args.bases:
            runs = [run(args.scenario, args.victim, trap, s, args.state, base, args.gain,
                        args.distance, args.out) for s in range(args.seeds)]
            ok = [r for r in runs if r["success"]]
            ratio = f"{np.median([r['path_ratio'] for r in ok]):.3f}" if ok else "-"
            print(f"| {tuple(trap)} | {base:g} | {args.state} | {len(ok)}/{len(runs)} | {ratio} |",
                  flush=True)


if __name__ == "__main__":
    main()
