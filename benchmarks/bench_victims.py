"""Victim control steps per second: ``victim.step(state, obstacles)`` alone, one core.

The states are recorded from real closed-loop runs (attacker idle and out of sight) and grouped
by how many obstacles the victim perceived: none (obstacle-free run), one, two (runs with one
obstacle on the path, two pairs beside it and, for the lab, the preset's own obstacles; a run
that does not reach the goal is left out and named). Each group is replayed ``--repeats`` times
and the table reports the median rate. Both built-in victims are stateless between calls, so
replaying recorded states is faithful.

    python benchmarks/bench_victims.py [--repeats 7] [--max-states 300]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # before numpy is imported: one core, no BLAS threads

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from mpcattack.scenarios import Obstacle, Scenario, load_scenario  # noqa: E402
from mpcattack.victims import make_victim  # noqa: E402
from mpcattack.world.simulator import Simulator  # noqa: E402

SCENARIOS = ("paper-sim", "paper-lab-shortest")
KINDS = ("dwa", "apf")
TARGET = 2000.0  # DWA steps/s with obstacles perceived


class Recorder:
    """Wraps a victim and keeps every (state, perceived obstacles) it is handed."""

    def __init__(self, victim) -> None:
        self.victim, self.kinematics = victim, victim.kinematics
        self.name, self.calls = getattr(victim, "name", "victim"), []

    def reset(self, config, dt):
        self.victim.reset(config, dt)

    def step(self, state, obstacles):
        self.calls.append((state, np.array(obstacles, dtype=float)))
        return self.victim.step(state, obstacles)


def _layouts(sc: Scenario) -> dict[str, Scenario]:
    """Obstacle-free, the preset's own obstacles, one obstacle on the start-goal segment and two
    pairs of obstacles beside it (both seen at once for a while); attacker out of sight."""
    far = 1e3 * sc.victim.detection_radius
    quiet = replace(sc, attacker=replace(sc.attacker, start=(far, far)))
    start, goal = np.array(sc.victim.start), np.array(sc.victim.goal)
    u = (goal - start) / np.linalg.norm(goal - start)
    left = np.array([-u[1], u[0]])
    D = quiet.victim.detection_radius

    def beside(*lateral):
        mid = start + 0.5 * (goal - start)
        return tuple(Obstacle(tuple(mid + k * D * left), 0.06 * D) for k in lateral)

    layouts = {
        "free": replace(quiet, obstacles=()),
        "single": replace(quiet, obstacles=beside(0.0)),
        "pair A": replace(quiet, obstacles=beside(0.2, -0.35)),
        "pair B": replace(quiet, obstacles=beside(0.12, -0.2)),
    }
    if sc.obstacles:
        layouts["preset"] = quiet
    return layouts


def record(sc: Scenario, kind: str) -> tuple[dict[int, list], list[str]]:
    """States grouped by the number of perceived obstacles (0 from the free run only), from the
    layouts whose run reaches the goal; also the names of the layouts left out (stuck runs)."""
    groups: dict[int, list] = {0: [], 1: [], 2: []}
    skipped = []
    for layout, scenario in _layouts(sc).items():
        rec = Recorder(make_victim(kind))
        traj = Simulator(scenario, rec, seed=0).run()
        if traj.meta["outcome"] != "goal":
            skipped.append(layout)
            continue
        for state, obs in rec.calls:
            if (layout == "free") == (len(obs) == 0) and len(obs) in groups:
                groups[len(obs)].append((state, obs))
    return groups, skipped


def rate(victim, calls, repeats: int) -> float:
    for state, obs in calls[:20]:  # warm up
        victim.step(state, obs)
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for state, obs in calls:
            victim.step(state, obs)
        rates.append(len(calls) / (time.perf_counter() - t0))
    return statistics.median(rates)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--max-states", type=int, default=300)
    args = ap.parse_args(argv)

    print(f"victim.step() rate, one process, one core; median of {args.repeats} replays")
    print(f"{'victim':<7}{'scenario':<20}{'perceived':>10}{'states':>8}{'steps/s':>10}"
          f"{'us/step':>9}")
    slowest, notes = {}, []
    for name in SCENARIOS:
        sc = load_scenario(name)
        for kind in KINDS:
            groups, skipped = record(sc, kind)
            if skipped:
                notes.append(f"{kind} on {name}: left out {', '.join(skipped)} (did not reach "
                             f"the goal)")
            victim = make_victim(kind)
            victim.reset(sc.victim, sc.timing.control_period)
            for m, calls in groups.items():
                if not calls:
                    print(f"{kind:<7}{name:<20}{m:>10}{0:>8}{'-':>10}{'-':>9}")
                    continue
                idx = np.linspace(0, len(calls) - 1, min(len(calls), args.max_states)).astype(int)
                calls = [calls[i] for i in idx]
                r = rate(victim, calls, args.repeats)
                print(f"{kind:<7}{name:<20}{m:>10}{len(calls):>8}{r:>10,.0f}{1e6 / r:>9.0f}")
                if m > 0:
                    slowest[kind] = min(slowest.get(kind, np.inf), r)
    for note in notes:
        print(f"note: {note}")
    dwa = slowest.get("dwa", 0.0)
    verdict = "PASS" if dwa >= TARGET else "FAIL"
    print(f"DWA >= {TARGET:,.0f} steps/s: {verdict} (slowest DWA rate with obstacles perceived: "
          f"{dwa:,.0f} steps/s)")
    return 0 if dwa >= TARGET else 1


if __name__ == "__main__":
    sys.exit(main())
