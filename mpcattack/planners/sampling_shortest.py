"""``sampling-shortest``: Algorithm 2 of the paper (shortest-path attack, sampling).

Each decision samples ``n`` candidate attacker positions uniformly in the disc the attacker can
reach in one sensor period (radius mu T~, so (20b) holds by construction), keeps those inside the
learned sector A^_d of the victim as it will be when the move lands, at least eta from it (20d)
and clear of static obstacles, predicts the victim's next position for each through f^ and keeps
the descent set A^f_a: candidates with d^_vt(k+1) <= d_vt(k) (lines 13-18). The move is the
candidate of least d^_vt(k+1) (line 20); with an empty descent set the least-bad admissible
candidate is taken (``no_descent`` counts those decisions; the paper leaves the case open).
Candidates whose prediction holds NaN or inf are dropped (the planner's
``nonfinite_evaluations`` counts such a batch); with none left the attacker stands still.
Sampling uses the planner's seed.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from mpcattack.planners.attack import AttackPlanner, Decision
from mpcattack.protocols import PlannerStats


def disc_samples(rng: np.random.Generator, centre: NDArray, radius: float, n: int) -> NDArray:
    """``n`` points (n, 2) uniform in the disc of ``radius`` around ``centre``."""
    r = radius * np.sqrt(rng.random(n))
    phi = 2 * np.pi * rng.random(n)
    return centre + np.column_stack([r * np.cos(phi), r * np.sin(phi)])


class SampledDescent:
    """Algorithm 2's sampled move (lines 13-20) for ``planner``, held by the planners that make
    it: ``SamplingShortest`` as its move, the optimisation planners as their fallback when a
    solve fails. It samples with the planner's seeded generator and checks candidates with
    the planner's sector, distance and obstacle tests; ``no_descent`` counts its decisions
    with an empty descent set."""

    def __init__(self, planner: AttackPlanner) -> None:
        self.planner = planner
        self.n = planner.sc.attack.n_candidates
        self.no_descent = 0

    def __call__(self, d: Decision) -> NDArray[np.float64]:
        p = self.planner
        if not p.in_sector(d.next_pose, d.attacker):
            return p.reenter(d)
        cands = np.vstack([d.attacker, disc_samples(p.rng, d.attacker, p.reach, self.n)])
        ok = p.admissible(d.next_pose, cands)
        if not ok.any():
            return p.reenter(d)
        cands = cands[ok]
        poses, _ = p.predictor.step(d.next_pose, d.next_vel, cands)
        dist = p.trap_distance(poses[:, :2])
        predicted = np.isfinite(dist)
        if not predicted.all():
            p.nonfinite_evaluations += 1
            if not predicted.any():
                return np.zeros(2)
            cands, dist = cands[predicted], dist[predicted]
        descent = dist <= p.trap_distance(d.next_pose[:2])[0]
        if not descent.any():
            self.no_descent += 1
            descent[:] = True
        best = np.flatnonzero(descent)[np.argmin(dist[descent])]
        return p.velocity_to(d.attacker, cands[best])


class SamplingShortest(AttackPlanner):
    name = "sampling-shortest"

    def on_reset(self) -> None:
        self.descent = SampledDescent(self)

    @property
    def no_descent(self) -> int:
        return self.descent.no_descent

    def stats(self) -> PlannerStats:
        return replace(super().stats(), no_descent=self.no_descent)

    def attack_move(self, d: Decision) -> NDArray[np.float64]:
        return self.descent(d)
