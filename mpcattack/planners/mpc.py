"""Receding-horizon attack through the learned surrogate: the machinery of ``mpc-p1``/``mpc-p2``.

At each decision the attacker plans its positions ``P_1..P_N`` at the next N sensor instants.
The victim follows the CasADi surrogate from its predicted state at the next instant
(``Decision.next_pose``, the reaction to where the attacker is now): ``x_0`` is that state and
``x_{j+1} = f^(x_j, P_{j+1})``, imposed as equality constraints on victim-state variables
(multiple shooting). A subclass states its constraints and cost on ``(P, x)``; this class
builds the NLP once per run (SX graph, ``expand=True``), solves it with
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

from mpcattack.codegen import compiled, compiled_nlpsol
from mpcattack.planners.attack import Decision
from mpcattack.planners.prediction import Predictor
from mpcattack.planners.sampling_shortest import SamplingShortest

SOLVERS = ("ipopt", "sqp")
HESSIANS = ("exact", "limited-memory")
_IPOPT = {
    "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-4,
    "ipopt.acceptable_tol": 1e-2, "ipopt.acceptable_iter": 2, "ipopt.mu_strategy": "adaptive",
    "ipopt.mu_oracle": "loqo",  # the default quality function costs extra solves per iteration
    "ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-6,
    "ipopt.warm_start_mult_bound_push": 1e-6, "ipopt.warm_start_slack_bound_push": 1e-6,
}
_SQP = {"print_time": False, "print_header": False, "print_iteration": False,
        "print_status": False, "qpsol": "qrqp",
        "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False}}
FEASIBILITY_TOL = 0.2  # of the scaled hard constraints: a stopped iterate is usable if within
SECTOR_MARGIN = 0.9  # plan at most this share of D^ away, and this share of the half-angles


class RecedingHorizon(SamplingShortest):
    """Base of the MPC planners; subclasses implement :meth:`constraints` and :meth:`cost`.

    ``horizon`` N sensor periods; ``move_weight`` the weight of :meth:`move_cost`, the sum of
    the moves' smoothed norms per ``mu T~`` (an L1 cost on the moves; ``move_smoothing`` the
    smoothing of the norm at zero, a share of ``mu T~``), which a subclass adds to its cost;
    ``centres`` kernel centres per output of the compressed surrogate (None: all);
    ``solver`` "ipopt" or "sqp"; ``hessian`` "exact" or "limited-memory"; ``max_iter`` per
    solve; ``penalty`` the weight of the squared slacks of the soft constraints
    (:meth:`soft_constraints`, dimensionless), so the problem is feasible from wherever the
    attacker stands; ``regularisation`` of the squared moves;
    ``warm_start`` from the last plan and duals; ``multistart``: also roll out plans that
    head for a grid of offsets around the victim (:meth:`start_offsets`) and start the solver
    from the one the objective rates best; ``reenter``: an attacker outside the learned sector
    heads back to the pre-attack position (eq. 21), as Algorithm 2 does, instead of solving
    (from behind a victim the catch-up takes longer than the horizon, so every plan scores
    the same and the solver's attacker trails the victim); ``codegen``: solve through the
    problem compiled to C (:mod:`mpcattack.codegen`: built once per learned model and options,
    about 20 s, then loaded from the cache), the start guesses too; False: CasADi's
    interpreter, the same numbers about 1.4x slower; ``compression_seed`` the k-means seed of
    the compressed surrogate (not the run's seed: the planning model depends on the learned
    model only, so one compiled problem serves every run); ``ensemble``: plan through that
    many compressions at once (k-means seeds ``compression_seed`` and on), one victim rollout
    each, the cost averaged over them and the soft constraints imposed on every rollout, so
    the plan cannot lean on one compression's artefacts (1: a single surrogate);
    ``solver_options`` extra nlpsol options; ``lead`` and ``shadow`` as
    :class:`~mpcattack.planners.attack.AttackPlanner`'s, but the MPC planners shadow the
    victim before the attack by default (their start rule: on paper-sim's (5,12), lead 3, 50
    seeds, it shortens mpc-p1's median path ratio from 1.333 to 1.247 and mpc-p2's from 1.333
    to 1.246, both still 50/50; docs/results/mpc.md, session 11); ``shadow=False`` is
    Algorithm 2's wait beside p_s.
    """

    name = "mpc"

    def __init__(self, trap, seed: int = 0, horizon: int = 10, solver: str = "ipopt",
                 centres: int | None = 15, regularisation: float = 1e-2,
                 move_weight: float = 1e-2, move_smoothing: float = 1e-3,
                 hessian: str = "exact", max_iter: int = 15, penalty: float = 1e3,
                 warm_start: bool = True, multistart: bool = True, reenter: bool = True,
                 codegen: bool = True, compression_seed: int = 0, ensemble: int = 1,
                 solver_options: dict | None = None, lead: float = 0.0,
                 shadow: bool = True) -> None:
        super().__init__(trap, seed, lead, shadow)
        if horizon < 1:
            raise ValueError(f"horizon: must be an integer >= 1 (got {horizon})")
        if solver not in SOLVERS:
            raise ValueError(f"solver: must be one of {', '.join(SOLVERS)} (got {solver!r})")
        if hessian not in HESSIANS:
            raise ValueError(f"hessian: must be one of {', '.join(HESSIANS)} (got {hessian!r})")
        if max_iter < 1:
            raise ValueError(f"max_iter: must be an integer >= 1 (got {max_iter})")
        if move_weight < 0:
            raise ValueError(f"move_weight: must be >= 0 (got {move_weight})")
        if not move_smoothing > 0:
            raise ValueError(f"move_smoothing: must be > 0 (got {move_smoothing})")
        if ensemble < 1:
            raise ValueError(f"ensemble: must be an integer >= 1 (got {ensemble})")
        self.horizon, self.solver_name, self.hessian = horizon, solver, hessian
        self.centres, self.regularisation = centres, regularisation
        self.move_weight, self.move_smoothing = move_weight, move_smoothing
        self.max_iter, self.penalty = max_iter, penalty
        self.warm_start, self.multistart, self.reenter_outside = warm_start, multistart, reenter
        self.codegen, self.compression_seed, self.ensemble = codegen, compression_seed, ensemble
        self.solver_options = dict(solver_options or {})  # passed on to nlpsol as they are

    # ---- to be stated by a subclass -------------------------------------------------------
    def constraints(self, P, x, pa_now) -> list[tuple[ca.SX, float, float]]:
        """Hard (expression, lower, upper) triples on the plan ``P`` (2, N) and rollout ``x``."""
        raise NotImplementedError

    def soft_constraints(self, P, x, pa_now) -> list[tuple[ca.SX, float, float]]:
        """Soft triples, expressions scaled to order one; each violation costs ``penalty`` v^2."""
        return []

    def cost(self, P, x, pa_now, trap) -> ca.SX:
        """The objective; ``trap`` (2,) is a parameter of the problem, so one compiled problem
        serves every trap."""
        raise NotImplementedError

    # ---- the shared constraints -----------------------------------------------------------
    def moves(self, P, pa_now) -> list[ca.SX]:
        """Attacker displacement per sensor period, j = 0..N-1."""
        prev = ca.horzcat(pa_now, P[:, :-1])
        return [P[:, j] - prev[:, j] for j in range(self.horizon)]

    def common_constraints(self, P, x, pa_now) -> list:
        """Hard: (20b)/(27b) speed, static obstacles."""
        out = []
        for j, u in enumerate(self.moves(P, pa_now)):
            out.append((ca.sumsqr(u) / self.reach**2, 0.0, 1.0))
            for ox, oy, r in self.statics:
                out.append((ca.sumsqr(P[:, j] - ca.DM([ox, oy])) / self.reach**2,
                            ((r + self.sc.attacker.radius) / self.reach) ** 2, ca.inf))
        return out

    def distance_band(self, P, x, eta_max: float) -> list:
        """Soft: (20d)/(27d) ``eta <= ||P_j - p_v,j|| <= eta_max``, in units of eta_max^2."""
        return [(ca.sumsqr(P[:, j] - x[j][:2]) / eta_max**2, (self.eta / eta_max) ** 2, 1.0)
                for j in range(self.horizon)]

    def sector(self, P, x) -> list:
        """Soft: (20e) ``P_j`` inside the learned sector of the victim at instant j: within
        ``SECTOR_MARGIN D^`` (and eta) of it and on the inner side of both boundary rays, taken
        at ``SECTOR_MARGIN`` of the half-angles (a linear condition given the heading)."""
        out = self.distance_band(P, x, SECTOR_MARGIN * self.radius)
        lo, hi = (SECTOR_MARGIN * a for a in self.alpha)
        for j in range(self.horizon):
            rel, th = (P[:, j] - x[j][:2]) / self.radius, x[j][2]
            ray_hi = ca.vertcat(ca.cos(th + hi), ca.sin(th + hi))
            ray_lo = ca.vertcat(ca.cos(th + lo), ca.sin(th + lo))
            out.append((ray_hi[0] * rel[1] - ray_hi[1] * rel[0], -ca.inf, 0.0))  # right of hi
            out.append((ray_lo[0] * rel[1] - ray_lo[1] * rel[0], 0.0, ca.inf))  # left of lo
        return out

    def move_cost(self, P, pa_now) -> ca.SX | float:
        """``move_weight`` times the sum of the moves' norms per ``mu T~``, each norm smoothed
        at zero by ``move_smoothing mu T~`` (0 when the weight is 0)."""
        if not self.move_weight:
            return 0.0
        eps = self.move_smoothing * self.reach
        return self.move_weight * (sum(self.soft_norm(u, eps)
                                       for u in self.moves(P, pa_now)) / self.reach)

    def path_length(self, x) -> ca.SX:
        """The victim's predicted path length over the horizon."""
        return sum(self.soft_norm(x[j + 1][:2] - x[j][:2]) for j in range(self.horizon))

    @staticmethod
    def soft_norm(v, eps: float = 1e-6):
        return ca.sqrt(ca.sumsqr(v) + eps**2)

    # ---- building and solving -------------------------------------------------------------
    def on_reset(self) -> None:
        super().on_reset()
        self.plan_predictors = [
            Predictor.compressed(self.model, self.centres, self.compression_seed + m,
                                 codegen=self.codegen) for m in range(self.ensemble)]
        self.plan_predictor = self.plan_predictors[0]  # the start guesses roll out through it
        self.iterations: list[int] = []
        self.solve_status: list[str] = []
        self._build()
        self._offsets = self.start_offsets()
        self._plan: NDArray[np.float64] | None = None  # (2, N) last plan
        self._duals: dict | None = None

    def victim_steps(self) -> list[ca.Function]:
        """The prediction models the plan is optimised through, one per ensemble member:
        ``(pose, vel, p_a) -> (next_pose, next_vel)`` one sensor period ahead (the learned
        surrogate)."""
        return [p.surrogate.step for p in self.plan_predictors]

    def _build(self) -> None:
        """Multiple shooting: the victim states ``X`` (6 M, N), M rollouts of 6 rows, are
        decision variables tied to the surrogates by equality constraints, which keeps the
        problem far better conditioned than rolling the victim out inside the cost (single
        shooting)."""
        N, steps = self.horizon, self.victim_steps()
        M = len(steps)
        P, X = ca.SX.sym("P", 2, N), ca.SX.sym("X", 6 * M, N)
        par = ca.SX.sym("par", 10)  # see parameters()
        pa_now = par[6:8]
        rollouts, defects, blocks = [], [], []  # per member: poses x_0..x_N; X's start guess
        for m, f in enumerate(steps):
            Xm = X[6 * m:6 * m + 6, :]
            states = [par[:6]] + [Xm[:, j] for j in range(N)]
            rollouts.append([st[:3] for st in states])
            defects += [Xm[:, j] - ca.vertcat(*f(states[j][:3], states[j][3:], P[:, j]))
                        for j in range(N)]
            pose, vel, rollout = par[:3], par[3:6], []  # the same member rolled out from P
            for j in range(N):
                pose, vel = f(pose, vel, P[:, j])
                rollout.append(ca.vertcat(pose, vel))
            blocks.append(ca.horzcat(*rollout))
        hard = self.constraints(P, rollouts[0], pa_now)
        soft = [c for x in rollouts for c in self.soft_constraints(P, x, pa_now)]
        S = ca.SX.sym("S", len(soft))  # slack of each soft constraint
        g = ca.vertcat(*[c[0] for c in hard], *[c[0] - S[i] for i, c in enumerate(soft)],
                       *defects)
        zeros = np.zeros(6 * M * N)
        self._lbg = np.concatenate([[c[1] for c in hard + soft], zeros]).astype(float)
        self._ubg = np.concatenate([[c[2] for c in hard + soft], zeros]).astype(float)
        self._n_hard, self._n_soft = len(hard), len(soft)
        reg = self.regularisation * sum(ca.sumsqr(u) for u in self.moves(P, pa_now)) / (
            self.reach**2 * N)
        cost = sum(self.cost(P, x, pa_now, par[8:10]) for x in rollouts) / M
        J = cost + reg + self.penalty * ca.sumsqr(S)
        self._soft = ca.Function("soft", [ca.vec(P), ca.vec(X), par],
                                 [ca.vertcat(*[c[0] for c in soft])])
        self._rollout = ca.Function("rollout", [ca.vec(P), par], [ca.vec(ca.vertcat(*blocks))])
        nlp = {"x": ca.vertcat(ca.vec(P), ca.vec(X), S), "p": par, "f": J, "g": g}
        self._objective = ca.Function("objective", [nlp["x"], par], [J])
        self._maps: dict[tuple[str, int], ca.Function] = {}  # (function, k) -> its map over k
        if self.solver_name == "ipopt":
            plugin, opts = "ipopt", {**_IPOPT, "ipopt.max_iter": self.max_iter,
                                     "ipopt.hessian_approximation": self.hessian}
        else:
            plugin, opts = "sqpmethod", {**_SQP, "max_iter": self.max_iter,
                                         "hessian_approximation": self.hessian}
        self.nlpsol_options = {**opts, **self.solver_options}
        self._solver = (compiled_nlpsol("mpc", plugin, nlp, self.nlpsol_options) if self.codegen
                        else ca.nlpsol("mpc", plugin, nlp, {**self.nlpsol_options, "expand": True}))

    def parameters(self, pose: NDArray, vel: NDArray, attacker: NDArray) -> NDArray:
        """The NLP's parameter vector (10,): the victim's pose (3) and velocity state (3) at the
        next instant, the attacker's position now (2) and the trap (2)."""
        return np.concatenate([pose, vel, attacker, self.trap])

    def initial_plan(self, d: Decision) -> NDArray[np.float64]:
        """No plan yet: hold the attacker's offset in the victim's frame over the horizon."""
        return self.plan_predictor.hold_offset(d.next_pose, d.next_vel, d.attacker,
                                               self.horizon)

    def start_offsets(self) -> NDArray[np.float64]:
        """Body-frame offsets (k, 2) of the extra starting plans: a grid over the distance
        band and both halves of the learned sector."""
        lo, hi = self.alpha
        bearings = np.concatenate([f * np.array([lo, hi]) for f in (0.2, 0.45, 0.7)])
        d = np.array([0.35, 0.55, 0.75]) * self.radius
        b, r = np.meshgrid(bearings, d)
        return np.column_stack([(r * np.cos(b)).ravel(), (r * np.sin(b)).ravel()])

    def _mapped(self, name: str, k: int) -> ca.Function:
        """``self._<name>`` evaluated on k columns at once (built once per k)."""
        if (name, k) not in self._maps:
            mapped = getattr(self, "_" + name).map(k)
            self._maps[(name, k)] = compiled(mapped) if self.codegen else mapped
        return self._maps[(name, k)]

    def _shifted(self) -> NDArray[np.float64]:
        """The last plan one instant on, its final position held."""
        return np.hstack([self._plan[:, 1:], self._plan[:, -1:]])

    def best_start(self, plans: list[NDArray], par: NDArray) -> tuple[int, NDArray]:
        """Index and decision vector of the plan (2, N) with the lowest objective."""
        guesses = self._guess(np.stack(plans), par)
        costs = np.asarray(self._mapped("objective", len(plans))(guesses.T, par)).ravel()
        i = int(np.argmin(costs))
        return i, guesses[i]

    def _guess(self, plans: NDArray[np.float64], par: NDArray[np.float64]) -> NDArray:
        """Decision vectors (k, n_x) for ``plans`` (k, 2, N): each plan, its victim rollout
        (no defects) and the least slacks that make it meet the soft constraints."""
        k = len(plans)
        p = plans.transpose(0, 2, 1).reshape(k, -1)
        states = np.asarray(self._mapped("rollout", k)(p.T, par)).T
        e = np.asarray(self._mapped("soft", k)(p.T, states.T, par)).T
        n, m = self._n_hard, self._n_soft
        return np.hstack([p, states, e - np.clip(e, self._lbg[n:n + m], self._ubg[n:n + m])])

    def attack_move(self, d: Decision) -> NDArray[np.float64]:
        if self.reenter_outside and not self.in_sector(d.next_pose, d.attacker):
            self._plan, self._duals = None, None
            return self.reenter(d)
        par = self.parameters(d.next_pose, d.next_vel, d.attacker)
        if self._plan is not None and np.hypot(*(self._plan[:, 1] - d.attacker)) > self.reach:
            self._plan = None  # the attacker did not follow the plan: start afresh
        if self._plan is None or not self.warm_start:
            plans, lam = [self.initial_plan(d)], {}
        else:
            plans = [self._shifted()]
            lam = self._duals or {}
        if self.multistart:  # a local solver keeps to its start: offer it other sides too
            plans += list(self.plan_predictor.pursue_offsets(
                d.next_pose, d.next_vel, d.attacker, self._offsets, self.horizon,
                self.reach))
        i, x0 = self.best_start(plans, par)
        if i:
            lam = {}
        sol = self._solver(x0=x0, p=par, lbg=self._lbg, ubg=self._ubg, **lam)
        stats = self._solver.stats()
        self.iterations.append(int(stats.get("iter_count", -1)))
        self.solve_status.append(str(stats.get("return_status", "")))
        z = np.asarray(sol["x"]).ravel()
        plan = z[: 2 * self.horizon].reshape(self.horizon, 2).T
        n, g = self._n_hard, np.asarray(sol["g"]).ravel()[: self._n_hard]
        usable = (np.all(np.isfinite(z)) and np.all(g >= self._lbg[:n] - FEASIBILITY_TOL)
                  and np.all(g <= self._ubg[:n] + FEASIBILITY_TOL))
        if usable:  # converged, or stopped at max_iter on an iterate meeting the hard constraints
            self._plan = plan
            self._duals = ({"lam_x0": sol["lam_x"], "lam_g0": sol["lam_g"]}
                           if stats.get("success") else None)
            return self.execute(d, plan)
        self.solver_failures += 1
        self._duals = None
        if self._plan is not None and self._plan.shape[1] > 1:
            self._plan = self._shifted()
            return self.velocity_to(d.attacker, self._plan[:, 0])
        self._plan = None
        return super().attack_move(d)

    def execute(self, d: Decision, plan: NDArray[np.float64]) -> NDArray[np.float64]:
        """The velocity that executes the plan's first move."""
        return self.velocity_to(d.attacker, plan[:, 0])

    @property
    def iterations_median(self) -> float:
        return float(np.median(self.iterations)) if self.iterations else float("nan")
