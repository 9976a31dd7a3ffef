"""``mpc-p1``: the shortest-path attack P1 (eq. 20) as a receding-horizon NLP.

Hard constraints per planned instant j: (20b) ``||P_j - P_{j-1}||^2 <= (mu T~)^2`` and clear of
static obstacles. Soft constraints (slacks with a quadratic penalty, so that the problem stays
feasible from wherever the attacker stands): (20d) ``eta^2 <= ||P_j - p_v,j||^2``; (20e) P_j
inside the learned sector of the victim at that instant (``||P_j - p_v,j|| <= margin D^`` and on
the inner side of both boundary rays, a linear condition given the victim's heading). Cost: the
victim's predicted path length over the horizon plus ``||p^_v(N) - p_t||``, an admissible bound
on the rest of its path, and a small regularisation of the moves: their squares, and the L1 move
cost :meth:`RecedingHorizon.move_cost` (``move_weight`` 0.01 per ``mu T~`` of motion, at most 0.1
over a horizon against about 0.6 of predicted path). The attack starts by Algorithm 2's rule
(the victim within r_d of p_s); before it the attacker shadows the victim out of its sector
(``shadow``, the MPC planners' default) instead of waiting beside p_s.
The solver (FATROP by default) stops after ``max_iter`` 15 iterations; with the move cost
most solves use the whole budget, and a stopped iterate that meets the hard constraints is
executed. With ``solver="ipopt"`` the barrier parameter comes from the LOQO rule
(``mu_oracle``), which makes an iteration about a fifth cheaper than IPOPT's default quality
function and gives the same paths at this budget.

The L1 term is measured (docs/results/mpc.md): on paper-sim, lead 3, 50 seeds per
trap, without it mpc-p1 reached 46/50 and 42/50 seeds; with it 50/50 and 50/50. Each metre the
attacker travels now costs, so it travels less (median 28.3 m against 31.8 m on (-10,15)) and
drops out of the sector less often (2 re-entries a run against 15).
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
