"""Receding-horizon attack through the learned surrogate: the machinery of ``mpc-p1``/``mpc-p2``.

At each decision the attacker plans its positions ``P_1..P_N`` at the next N sensor instants.
The victim is rolled out through the CasADi surrogate from its predicted state at the next
instant (``Decision.next_pose``, the reaction to where the attacker is now): ``x_0`` is that
state and ``x_{j+1} = f^(x_j, P_{j+1})``. A subclass states its constraints and cost on
``(P, x)``; this class builds the NLP once per run (SX graph, ``expand=True``), solves it with
IPOPT or CasADi's SQP method, warm-starts each solve from the last plan shifted by one
instant (primal and dual), and executes the first move.

A failed solve never stops the run: the attacker follows the previous plan shifted, or, with
none left, takes Algorithm 2's sampled move; each such decision counts in ``solver_failures``.
The surrogate is compressed to ``centres`` kernel centres per output by default (the size of
the expansion is nearly all of the solve time); ``centres=None`` keeps every support vector.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from mpcattack.planners.attack import Decision
from mpcattack.planners.prediction import Predictor
from mpcattack.planners.sampling_shortest import SamplingShortest, body_offsets, from_body

SOLVERS = ("ipopt", "sqp")
_IPOPT = {
    "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 40,
    "ipopt.tol": 1e-5, "ipopt.acceptable_tol": 1e-3, "ipopt.acceptable_iter": 3,
    "ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-6,
    "ipopt.warm_start_mult_bound_push": 1e-6, "ipopt.mu_init": 1e-3,

}
_SQP = {"print_time": False, "print_header": False, "print_iteration": False,
        "print_status": False, "max_iter": 30, "qpsol": "qrqp",
        "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False},
        "hessian_approximation": "limited-memory"}


class RecedingHorizon(SamplingShortest):
    """Base of the MPC planners; subclasses implement :meth:`constraints` and :meth:`cost`."""

    name = "mpc"

    def __init__(self, trap, seed: int = 0, horizon: int = 15, solver: str = "ipopt",
                 centres: int | None = 25, regularisation: float = 1e-2) -> None:
        super().__init__(trap, seed)
        if horizon < 1:
            raise ValueError(f"horizon: must be an integer >= 1 (got {horizon})")
        if solver not in SOLVERS:
            raise ValueError(f"solver: must be one of {', '.join(SOLVERS)} (got {solver!r})")
        self.horizon, self.solver_name = horizon, solver
        self.centres, self.regularisation = centres, regularisation

    # ---- to be stated by a subclass -------------------------------------------------------
    def constraints(self, P, x, pa_now) -> list[tuple[ca.SX, float, float]]:
        """(expression, lower, upper) triples on the plan ``P`` (2, N) and rollout ``x``."""
        raise NotImplementedError

    def cost(self, P, x, pa_now) -> ca.SX:
        raise NotImplementedError

    # ---- the shared constraints -----------------------------------------------------------
    def moves(self, P, pa_now) -> list[ca.SX]:
        """Attacker displacement per sensor period, j = 0..N-1."""
        prev = ca.horzcat(pa_now, P[:, :-1])
        return [P[:, j] - prev[:, j] for j in range(self.horizon)]

    def common_constraints(self, P, x, pa_now, eta_max: float) -> list:
        """(20b)/(27b) speed, (20d)/(27d) distance band, static obstacles."""
        out = []
        for j, u in enumerate(self.moves(P, pa_now)):
            out.append((ca.sumsqr(u), 0.0, self.reach**2))
            rel = P[:, j] - x[j][:2]
            out.append((ca.sumsqr(rel), self.eta**2, eta_max**2))
            for ox, oy, r in self.statics:
                out.append((ca.sumsqr(P[:, j] - ca.DM([ox, oy])),
                            (r + self.sc.attacker.radius) ** 2, ca.inf))
        return out

    @staticmethod
    def soft_norm(v, eps: float = 1e-6):
        return ca.sqrt(ca.sumsqr(v) + eps**2)

    # ---- building and solving -------------------------------------------------------------
    def on_reset(self) -> None:
        super().on_reset()
        model = self.knowledge.model
        if self.centres is not None and max(model.n_support_vectors) > self.centres:
            model = model.compress(self.centres, random_state=self.seed)
        self.plan_predictor = Predictor(model)
        self.iterations: list[int] = []
        self.solve_status: list[str] = []
        self._build()
        self._plan: NDArray[np.float64] | None = None  # (2, N) last plan
        self._duals: tuple | None = None

    def _build(self) -> None:
        N, f = self.horizon, self.plan_predictor.surrogate.step
        P = ca.SX.sym("P", 2, N)
        par = ca.SX.sym("par", 8)  # pose0 (3), vel0 (3), attacker now (2)
        pose, vel, pa_now = par[:3], par[3:6], par[6:8]
        x = [pose]
        for j in range(N):
            pose, vel = f(pose, vel, P[:, j])
            x.append(pose)
        cons = self.constraints(P, x, pa_now)
        g = ca.vertcat(*[c[0] for c in cons])
        self._lbg = np.array([c[1] for c in cons], dtype=float)
        self._ubg = np.array([c[2] for c in cons], dtype=float)
        reg = self.regularisation * sum(ca.sumsqr(u) for u in self.moves(P, pa_now)) / (
            self.reach**2 * N)
        J = self.cost(P, x, pa_now) + reg
        nlp = {"x": ca.vec(P), "p": par, "f": J, "g": g}
        if self.solver_name == "ipopt":
            self._solver = ca.nlpsol("mpc", "ipopt", nlp, {**_IPOPT, "expand": True})
        else:
            self._solver = ca.nlpsol("mpc", "sqpmethod", nlp, {**_SQP, "expand": True})
        self._rollout = ca.Function("rollout", [ca.vec(P), par], [ca.horzcat(*x)])

    def initial_plan(self, d: Decision) -> NDArray[np.float64]:
        """No plan yet: hold the attacker's offset in the victim's frame over the horizon."""
        pose, vel = d.next_pose[None], d.next_vel[None]
        offset = body_offsets(d.next_pose, d.attacker[None])
        out = []
        for _ in range(self.horizon):
            out.append(from_body(pose, offset)[0])
            pose, vel = self.plan_predictor.step_many(pose, vel, out[-1][None])
        return np.array(out).T

    def attack_move(self, d: Decision) -> NDArray[np.float64]:
        par = np.concatenate([d.next_pose, d.next_vel, d.attacker])
        if self._plan is None:
            guess, lam = self.initial_plan(d), {}
        else:
            guess = np.hstack([self._plan[:, 1:], self._plan[:, -1:]])
            lam = self._duals or {}
        sol = self._solver(x0=guess.T.ravel(), p=par, lbg=self._lbg, ubg=self._ubg, **lam)
        stats = self._solver.stats()
        self.iterations.append(int(stats.get("iter_count", -1)))
        self.solve_status.append(str(stats.get("return_status", "")))
        plan = np.asarray(sol["x"]).reshape(self.horizon, 2).T
        if stats.get("success") and np.all(np.isfinite(plan)):
            self._plan = plan
            self._duals = {"lam_x0": sol["lam_x"], "lam_g0": sol["lam_g"]}
            return self.execute(d, plan)
        self.solver_failures += 1
        self._duals = None
        if self._plan is not None and self._plan.shape[1] > 1:
            self._plan = np.hstack([self._plan[:, 1:], self._plan[:, -1:]])
            return self.velocity_to(d.attacker, self._plan[:, 0])
        self._plan = None
        return super().attack_move(d)

    def execute(self, d: Decision, plan: NDArray[np.float64]) -> NDArray[np.float64]:
        """The velocity that executes the plan's first move."""
        return self.velocity_to(d.attacker, plan[:, 0])

    @property
    def iterations_median(self) -> float:
        return float(np.median(self.iterations)) if self.iterations else float("nan")
