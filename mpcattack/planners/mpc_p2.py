"""``mpc-p2``: the hands-off attack P2 (eq. 27) as a receding-horizon NLP.

Cost: the L0 norm of the moves relaxed to a sum of smoothed norms (maximum hands-off control:
:meth:`RecedingHorizon.move_cost`, ``move_weight`` per ``mu T~`` of motion, default 0.01), plus
``||p^_v(N) - p_t||``, plus ``path_weight`` times the victim's predicted path length over the
horizon (mpc-p1's cost; a 1 s horizon's terminal distance alone does not see that an idle
attacker lets the victim turn back to its goal). With the defaults this is mpc-p1's objective;
what makes the attack hands-off is the execution: a planned first move shorter than
``idle_tolerance`` (a share of mu T~) is executed as exactly zero, an idle step.

Constraints per planned instant: (27b) ``||P_j - P_{j-1}||^2 <= (mu T~)^2``; clear of static
obstacles; with ``sector=True`` (default) mpc-p1's soft sector constraints, which lie inside
(27d)'s band ``eta_1 <= ||P_j - p_v,j|| <= eta_2`` (so P2's constraints hold) and keep the plan
where the surrogate was learned, with re-entry toward eq. (21) from outside it
(``reenter=True``); with ``sector=False`` the (27d) band alone, the attacker free to wait
outside the sector.

The pure P2 form (``move_weight=0.05, path_weight=0, sector=False, reenter=False``) lets the
victim turn back to its goal while the attacker idles, because over a 1 s horizon idling costs
nothing; the defaults, and ``idle_tolerance`` 0.7 (more idle steps at the same paths; higher
values lengthen them), are measured in docs/decisions/mpc-cost.md.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from mpcattack.planners.attack import Decision
from mpcattack.planners.mpc import RecedingHorizon
from mpcattack.protocols import PlannerStats


class MPCP2(RecedingHorizon):
    name = "mpc-p2"

    def __init__(self, trap, seed: int = 0, idle_tolerance: float = 0.7,
                 path_weight: float = 1.0, sector: bool = True, reenter: bool = True,
                 **options) -> None:
        super().__init__(trap, seed, reenter=reenter, **options)
        if not 0 <= idle_tolerance <= 1:
            raise ValueError(f"idle_tolerance: must be in [0, 1], a share of mu T~ "
                             f"(got {idle_tolerance})")
        if path_weight < 0:
            raise ValueError(f"path_weight: must be >= 0 (got {path_weight})")
        self.idle_tolerance, self.path_weight, self.use_sector = idle_tolerance, path_weight, sector

    def on_reset(self) -> None:
        super().on_reset()
        self.idle_decisions = 0

    def stats(self) -> PlannerStats:
        return replace(super().stats(), idle_decisions=self.idle_decisions)

    def stage_soft_constraints(self, st):
        if self.use_sector:
            return self.sector(st)
        return self.distance_band(st, self.sc.attacker.safety_distance_max)

    def stage_cost(self, st):
        path = self.path_weight * self.step_length(st) if self.path_weight else 0.0
        return self.move_cost(st) + path

    def execute(self, d: Decision, plan: NDArray[np.float64]) -> NDArray[np.float64]:
        if np.hypot(*(plan[:, 0] - d.attacker)) < self.idle_tolerance * self.reach:
            self.idle_decisions += 1
            return np.zeros(2)
        return super().execute(d, plan)
