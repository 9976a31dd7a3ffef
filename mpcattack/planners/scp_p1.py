"""``scp-p1``: P1 by sequential convex programming, the convex-optimisation comparison planner.

Each decision linearises the surrogate along the last plan (the victim rolled out through the
nonlinear surrogate, Jacobians from CasADi), and solves the convex subproblem with cvxpy inside
a trust region around that plan; the new plan becomes the next linearisation point, for
``iterations`` rounds. The subproblem (a second-order cone program, solved by Clarabel):

* victim: ``s_{j+1} = s^_{j+1} + A_j (s_j - s^_j) + B_j (P_j - P^_j)`` (s = pose and velocity
  state, 6 components; ``s_0`` fixed);
* (20b) ``||P_j - P_{j-1}|| <= mu T~`` (exact, convex); trust region ``|P_j - P^_j| <= rho``;
* (20d) ``n_j . (P_j - p_v,j) >= eta`` with ``n_j`` the unit direction of the last plan's
  offset (a convex inner approximation of ``||P_j - p_v,j|| >= eta``);
* (20e) ``||P_j - p_v,j|| <= 0.9 D^`` and P_j on the inner side of both boundary rays of the
  last plan's victim heading (affine);
* cost: the victim's path length over the horizon plus ``||p_v,N - p_t||``.

A failed or inaccurate solve falls back as the MPC planners do (``solver_failures``).
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import cvxpy as cp
import numpy as np
from numpy.typing import NDArray

from mpcattack.geometry import ray_sector
from mpcattack.planners.attack import AttackPlanner, Decision
from mpcattack.planners.mpc import SECTOR_MARGIN
from mpcattack.planners.sampling_shortest import SampledDescent
from mpcattack.protocols import PlannerStats


class SCPP1(AttackPlanner):
    name = "scp-p1"

    def __init__(self, trap, seed: int = 0, horizon: int = 10, iterations: int = 2,
                 centres: int | None = 25, trust: float = 1.0, lead: float = 0.0,
                 shadow: bool = False) -> None:
        super().__init__(trap, seed, lead, shadow)
        if horizon < 1 or iterations < 1:
            raise ValueError(f"horizon, iterations: must be >= 1 (got {horizon}, {iterations})")
        self.horizon, self.n_iter, self.centres, self.trust = horizon, iterations, centres, trust

    def on_reset(self) -> None:
        super().on_reset()
        self.fallback = SampledDescent(self)  # Algorithm 2's move when no subproblem solved
        self.iterations: list[int] = []
        self.on_knowledge()
        self._build()

    def on_knowledge(self) -> None:
        """The plan's predictor and its linearisation, from what the planner knows."""
        self.plan_predictor = self.predictor_for(self.centres)
        step = self.plan_predictor.surrogate.step
        s, p = ca.SX.sym("s", 6), ca.SX.sym("p", 2)
        nxt = ca.vertcat(*step(s[:3], s[3:], p))
        self._lin = ca.Function("lin", [s, p], [nxt, ca.jacobian(nxt, s), ca.jacobian(nxt, p)])
        self._plan: NDArray[np.float64] | None = None

    def _build(self) -> None:
        N = self.horizon
        self.P = cp.Variable((2, N))
        self.S = cp.Variable((6, N + 1))
        self.s0 = cp.Parameter(6)
        self.pa_now = cp.Parameter(2)
        self.A = [cp.Parameter((6, 6)) for _ in range(N)]
        self.B = [cp.Parameter((6, 2)) for _ in range(N)]
        self.c = [cp.Parameter(6) for _ in range(N)]  # s^_{j+1} - A s^_j - B P^_j
        self.Pref = cp.Parameter((2, N))
        self.normal = cp.Parameter((2, N))
        self.ray_hi = cp.Parameter((2, N))
        self.ray_lo = cp.Parameter((2, N))
        self.obstacle_normals = [[cp.Parameter(2) for _ in self.statics] for _ in range(N)]
        cons = [self.S[:, 0] == self.s0]
        prev = self.pa_now
        for j in range(N):
            Pj, pos = self.P[:, j], self.S[:2, j]
            cons += [
                self.S[:, j + 1] == self.A[j] @ self.S[:, j] + self.B[j] @ Pj + self.c[j],
                cp.norm(Pj - prev) <= self.reach,
                cp.abs(Pj - self.Pref[:, j]) <= self.trust * self.reach,
                self.normal[:, j] @ (Pj - pos) >= self.eta,
                cp.norm(Pj - pos) <= SECTOR_MARGIN * self.radius,
                self.ray_hi[0, j] * (Pj[1] - pos[1]) - self.ray_hi[1, j] * (Pj[0] - pos[0]) <= 0,
                self.ray_lo[0, j] * (Pj[1] - pos[1]) - self.ray_lo[1, j] * (Pj[0] - pos[0]) >= 0,
            ]
            for (ox, oy, r), n in zip(self.statics, self.obstacle_normals[j], strict=True):
                # halfspace tangent to the inflated disc, facing the last plan's point
                cons.append(n @ (Pj - np.array([ox, oy])) >= r + self.sc.attacker.radius)
            prev = Pj
        path = sum(cp.norm(self.S[:2, j + 1] - self.S[:2, j]) for j in range(N))
        self.problem = cp.Problem(cp.Minimize(path + cp.norm(self.S[:2, N] - self.trap)), cons)

    def _linearise(self, s0: NDArray, plan: NDArray) -> NDArray:
        """Set the parameters along ``plan`` (2, N); return the rollout poses (N+1, 6)."""
        s = [s0]
        for j in range(self.horizon):
            nxt, A, B = (np.asarray(m) for m in self._lin(s[-1], plan[:, j]))
            nxt = nxt.ravel()
            self.A[j].value, self.B[j].value = A, B
            self.c[j].value = nxt - A @ s[-1] - B @ plan[:, j]
            s.append(nxt)
        s = np.array(s)
        rel = plan.T - s[:-1, :2]
        self.normal.value = (rel / np.maximum(np.hypot(*rel.T), 1e-9)[:, None]).T
        rays = ray_sector(self.alpha, SECTOR_MARGIN)
        th = s[:-1, 2]
        if rays is None:  # a full circle: zero rays make both half-plane rows vacuous
            self.ray_hi.value = self.ray_lo.value = np.zeros((2, len(th)))
        else:
            lo, hi = rays
            self.ray_hi.value = np.vstack([np.cos(th + hi), np.sin(th + hi)])
            self.ray_lo.value = np.vstack([np.cos(th + lo), np.sin(th + lo)])
        for j, normals in enumerate(self.obstacle_normals):
            for (ox, oy, _), n in zip(self.statics, normals, strict=True):
                off = plan[:, j] - np.array([ox, oy])
                n.value = off / max(np.hypot(*off), 1e-9)
        self.Pref.value = plan
        return s

    def attack_move(self, d: Decision) -> NDArray[np.float64]:
        if not self.in_sector(d.next_pose, d.attacker):
            return self.reenter(d)
        plan = (self.plan_predictor.hold_offset(d.next_pose, d.next_vel, d.attacker, self.horizon)
                if self._plan is None
                else np.hstack([self._plan[:, 1:], self._plan[:, -1:]]))
        s0 = np.concatenate([d.next_pose, d.next_vel])
        self.s0.value, self.pa_now.value = s0, d.attacker
        done = 0
        for _ in range(self.n_iter):
            self._linearise(s0, plan)
            try:
                self.problem.solve(solver=cp.CLARABEL)
            except cp.SolverError:
                break
            if self.problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
                break
            plan, done = np.asarray(self.P.value), done + 1
        self.iterations.append(done)
        if done == 0:
            self.solver_failures += 1
            self._plan = None
            return self.fallback(d)
        self._plan = plan
        return self.velocity_to(d.attacker, plan[:, 0])

    @property
    def iterations_median(self) -> float:
        return float(np.median(self.iterations)) if self.iterations else float("nan")

    def stats(self) -> PlannerStats:
        return replace(super().stats(), no_descent=self.fallback.no_descent,
                       iterations_median=self.iterations_median)
