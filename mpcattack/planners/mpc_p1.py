"""``mpc-p1``: the shortest-path attack P1 (eq. 20) as a receding-horizon NLP.

Hard constraints per planned instant j: (20b) ``||P_j - P_{j-1}||^2 <= (mu T~)^2`` and clear of
static obstacles. Soft constraints (slacks with a quadratic penalty, so that the problem stays
feasible from wherever the attacker stands): (20d) ``eta^2 <= ||P_j - p_v,j||^2``; (20e) P_j
inside the learned sector of the victim at that instant (``||P_j - p_v,j|| <= margin D^`` and on
the inner side of both boundary rays, a linear condition given the victim's heading). Cost: the
victim's predicted path length over the horizon plus ``||p^_v(N) - p_t||``, an admissible bound
on the rest of its path, and a small regularisation of the moves: their squares, and the L1 move
cost :meth:`RecedingHorizon.move_cost` (``move_weight`` 0.01 per ``mu T~`` of motion). Over a
1 s horizon several plans predict about the same path; the move cost makes every metre the
attacker travels count, so it travels less and drops out of the sector less often
(docs/decisions/mpc-cost.md). The start, the solver and its iteration cap are
:class:`RecedingHorizon`'s.
"""

from __future__ import annotations

from mpcattack.planners.mpc import RecedingHorizon


class MPCP1(RecedingHorizon):
    name = "mpc-p1"

    def stage_soft_constraints(self, st):
        return self.sector(st)

    def stage_cost(self, st):
        return self.step_length(st) + self.move_cost(st)


__all__ = ["MPCP1"]
