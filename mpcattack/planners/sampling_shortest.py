"""``sampling-shortest``: Algorithm 2 of the paper (shortest-path attack, sampling).

Each decision samples ``n`` candidate attacker positions uniformly in the disc the attacker can
reach in one sensor period (radius mu T~, so (20b) holds by construction), keeps those inside the
learned sector A^_d of the victim as it will be when the move lands, at least eta from it (20d)
and clear of static obstacles, predicts the victim's next position for each through f^ and keeps
the descent set A^f_a: candidates with d^_vt(k+1) <= d_vt(k) (lines 13-18). The move is the
candidate of least d^_vt(k+1) (line 20); with an empty descent set the least-bad admissible
candidate is taken (``no_descent`` counts those decisions; the paper leaves the case open).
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


class SamplingShortest(AttackPlanner):
    name = "sampling-shortest"

    def on_reset(self) -> None:
        self.n = self.sc.attack.n_candidates
        self.no_descent = 0

    def stats(self) -> PlannerStats:
        return replace(super().stats(), no_descent=self.no_descent)

    def attack_move(self, d: Decision) -> NDArray[np.float64]:
        if not self.in_sector(d.next_pose, d.attacker):
            return self.reenter(d)
        cands = np.vstack([d.attacker, disc_samples(self.rng, d.attacker, self.reach, self.n)])
        ok = self.admissible(d.next_pose, cands)
        if not ok.any():
            return self.reenter(d)
        cands = cands[ok]
        poses, _ = self.predictor.step(d.next_pose, d.next_vel, cands)
        dist = self.trap_distance(poses[:, :2])
        descent = dist <= self.trap_distance(d.next_pose[:2])[0]
        if not descent.any():
            self.no_descent += 1
            descent[:] = True
        best = np.flatnonzero(descent)[np.argmin(dist[descent])]
        return self.velocity_to(d.attacker, cands[best])
