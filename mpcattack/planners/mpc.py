"""Receding-horizon attack through the learned surrogate: the machinery of ``mpc-p1``/``mpc-p2``.

At each decision the attacker plans its positions ``P_0..P_{N-1}`` at the next N sensor
instants. The victim follows the CasADi surrogate from its predicted state at the next instant
(``Decision.next_pose``, the reaction to where the attacker is now): ``x_0`` is that state and
``x_{j+1} = f^(x_j, P_j)``. The NLP is an optimal-control problem in stages, as do-mpc or
acados pose one: stage j's state is the victim's ``x_j`` (one per ensemble member) and the
attacker's previous position ``P_{j-1}``, its control ``P_j`` and the slacks of that stage's
soft constraints; the dynamics are equality constraints (multiple shooting). A subclass states
its terms per stage (:class:`Stage`: :meth:`RecedingHorizon.stage_cost`, the hard and soft
stage constraints) and at the end (:meth:`RecedingHorizon.terminal_cost`). Each stage's terms
involve only its own state and control, so the Lagrangian's Hessian is block diagonal and the
KKT system is banded: FATROP (the default solver) factorises it by a Riccati recursion, and
IPOPT or CasADi's SQP method solve the same NLP as a general sparse one. The problem is built
once per run (SX graph, compiled to C by default), warm-started from the last plan shifted by
one instant (and IPOPT's duals), and its first move executed.

Each solve is bounded by ``max_iter`` iterations and, with IPOPT, by ``max_solve_ms`` of wall
time (FATROP and CasADi's SQP method take no time limit); a solve stopped by either is used if
its iterate meets the hard constraints (``solver_timeouts``, ``solver_iteration_caps`` count
them). A failed solve never stops the run: the attacker follows the previous plan shifted
while it has planned moves left, and then takes Algorithm 2's sampled move; each such decision
counts in ``solver_failures``, each fallback move in ``fallback_moves`` by kind. NaN or inf in
the surrogate's start guesses or in the solver's result (x, objective, constraints) counts in
``nonfinite_evaluations`` and is answered the same way (a start guess that holds one is
dropped; with none left, the fallback move).
The surrogate is compressed to ``centres`` kernel centres per output by default (the size of
the expansion is nearly all of the function evaluations); ``centres=None`` keeps every support
vector.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpcattack.geometry import ray_sector
from mpcattack.model.codegen import compiled, compiled_nlpsol
from mpcattack.planners.attack import AttackPlanner, Decision, finite
from mpcattack.planners.sampling_shortest import SampledDescent
from mpcattack.protocols import PlannerStats

SOLVERS = ("fatrop", "ipopt", "sqp")
HESSIANS = ("exact", "limited-memory")
# FATROP's barrier starts low (mu_init): the start, the shifted plan, is near the solution
# (docs/decisions/mpc-solver.md)
_FATROP = {"print_time": False, "structure_detection": "auto", "fatrop.print_level": 0,
           "fatrop.tol": 1e-4, "fatrop.mu_init": 1e-4}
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
# return statuses of a solve stopped by a limit (FATROP reports its IpSolverReturnFlag as a
# number: 1 is MaxIterExceeded)
TIME_LIMIT_STATUS = ("Maximum_WallTime_Exceeded", "Maximum_CpuTime_Exceeded")
ITERATION_CAP_STATUS = ("Maximum_Iterations_Exceeded", "1")
FEASIBILITY_TOL = 0.2  # of the scaled hard constraints: a stopped iterate is usable if within
SECTOR_MARGIN = 0.9  # plan at most this share of D^ away, and this share of the half-angles


def nlpsol_options(solver: str, max_iter: int, hessian: str = "exact",
                   max_solve_ms: float | None = None) -> tuple[str, dict]:
    """The CasADi nlpsol plugin of ``solver`` (one of ``SOLVERS``) and the MPC planners'
    options for it, ``max_iter`` iterations per solve and (IPOPT only) at most
    ``max_solve_ms`` of wall time (None: no limit)."""
    if solver == "fatrop":
        return "fatrop", {**_FATROP, "fatrop.max_iter": max_iter}
    if solver == "ipopt":
        limit = {} if max_solve_ms is None else {"ipopt.max_wall_time": max_solve_ms / 1e3}
        return "ipopt", {**_IPOPT, "ipopt.max_iter": max_iter,
                         "ipopt.hessian_approximation": hessian, **limit}
    return "sqpmethod", {**_SQP, "max_iter": max_iter, "hessian_approximation": hessian}


@dataclass(frozen=True)
class Stage:
    """Planned instant ``index`` of one victim rollout, as CasADi SX expressions.

    ``position`` (2,) the attacker's planned position P_j; ``previous`` (2,) its position one
    sensor period before (the attacker now, for j = 0); ``victim`` (3,) the victim's predicted
    pose x_j, which P_j faces; ``victim_next`` (3,) the pose the surrogate predicts from them,
    x_{j+1} = f^(x_j, P_j).
    """

    index: int
    position: ca.SX
    previous: ca.SX
    victim: ca.SX
    victim_next: ca.SX

    @property
    def move(self) -> ca.SX:
        """The attacker's displacement over the period (2,)."""
        return self.position - self.previous


@dataclass(frozen=True)
class MPCSettings:
    """The receding-horizon options of the MPC planners (each a ``--planner-option`` key).

    ``horizon`` N sensor periods; ``move_weight`` the weight of
    :meth:`RecedingHorizon.move_cost`, the smoothed norm of a stage's move per ``mu T~`` (an L1
    cost on the moves; ``move_smoothing`` the smoothing of the norm at zero, a share of
    ``mu T~``), which a subclass adds to its cost; ``centres`` kernel centres per output of the
    compressed surrogate (None: all); ``solver`` "fatrop", "ipopt" or "sqp"; ``hessian``
    "exact" or (IPOPT and SQP only) "limited-memory"; ``max_iter`` per solve;
    ``max_solve_ms`` the wall time a solve may take (ms, IPOPT's ``max_wall_time``, checked
    once per iteration; None: no limit; FATROP and SQP have no time limit, only ``max_iter``);
    ``penalty`` the
    weight of the squared slacks of the soft constraints
    (:meth:`RecedingHorizon.stage_soft_constraints`, dimensionless), so the problem is
    feasible from wherever the attacker stands; ``regularisation`` of the squared moves;
    ``warm_start`` from the last plan (and IPOPT's duals); ``multistart``: also roll out plans
    that head for a grid of offsets around the victim (:meth:`RecedingHorizon.start_offsets`)
    and start the solver from the one the objective rates best; ``reenter``: an attacker
    outside the learned sector heads back to the pre-attack position (eq. 21), as Algorithm 2
    does, instead of solving (from behind a victim the catch-up takes longer than the horizon,
    so every plan scores the same and the solver's attacker trails the victim); ``codegen``:
    solve through the problem compiled to C (:mod:`mpcattack.model.codegen`: built once per learned
    model and options, about 20 s, then loaded from the cache), the start guesses too; False:
    CasADi's interpreter, the same numbers about 2.3x slower; ``compression_seed`` the k-means
    seed of the compressed surrogate (not the run's seed: the planning model depends on the
    learned model only, so one compiled problem serves every run); ``ensemble``: plan through
    that many compressions at once (k-means seeds ``compression_seed`` and on), one victim
    rollout each, the cost averaged over them and the soft constraints imposed on every
    rollout, so the plan cannot lean on one compression's artefacts (1: a single surrogate);
    ``solver_options`` extra nlpsol options, passed on as they are.

    An invalid value raises ``ValueError`` naming the option (``make_planner`` turns it into
    the ``--KEY: ...`` input error).
    """

    horizon: int = 10
    solver: str = "fatrop"
    centres: int | None = 15
    regularisation: float = 1e-2
    move_weight: float = 1e-2
    move_smoothing: float = 1e-3
    hessian: str = "exact"
    max_iter: int = 15
    max_solve_ms: float | None = None
    penalty: float = 1e3
    warm_start: bool = True
    multistart: bool = True
    reenter: bool = True
    codegen: bool = True
    compression_seed: int = 0
    ensemble: int = 1
    solver_options: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.horizon < 1:
            raise ValueError(f"horizon: must be an integer >= 1 (got {self.horizon})")
        if self.solver not in SOLVERS:
            raise ValueError(f"solver: must be one of {', '.join(SOLVERS)} "
                             f"(got {self.solver!r})")
        if self.hessian not in HESSIANS:
            raise ValueError(f"hessian: must be one of {', '.join(HESSIANS)} "
                             f"(got {self.hessian!r})")
        if self.solver == "fatrop" and self.hessian != "exact":
            raise ValueError(f"hessian: must be exact with solver fatrop (got {self.hessian!r})")
        if self.max_iter < 1:
            raise ValueError(f"max_iter: must be an integer >= 1 (got {self.max_iter})")
        if self.max_solve_ms is not None:
            ms = self.max_solve_ms
            if isinstance(ms, bool) or not isinstance(ms, int | float) or not (
                    np.isfinite(ms) and ms > 0):
                raise ValueError(f"max_solve_ms: must be a time > 0 in ms, or null for no "
                                 f"limit (got {ms!r})")
            if self.solver != "ipopt":
                raise ValueError(f"max_solve_ms: needs solver ipopt; {self.solver} takes no "
                                 f"time limit (bound it with max_iter)")
        if self.move_weight < 0:
            raise ValueError(f"move_weight: must be >= 0 (got {self.move_weight})")
        if not self.move_smoothing > 0:
            raise ValueError(f"move_smoothing: must be > 0 (got {self.move_smoothing})")
        if self.ensemble < 1:
            raise ValueError(f"ensemble: must be an integer >= 1 (got {self.ensemble})")
        object.__setattr__(self, "solver_options", dict(self.solver_options or {}))


def _setting(name: str) -> property:
    """A planner attribute that reads ``settings.<name>``."""
    return property(lambda self: getattr(self.settings, name),
                    doc=f"``settings.{name}`` (:class:`MPCSettings`).")


class RecedingHorizon(AttackPlanner):
    """Base of the MPC planners; subclasses implement :meth:`stage_cost` and
    :meth:`stage_soft_constraints` (and may extend :meth:`stage_constraints` and
    :meth:`terminal_cost`).

    ``settings`` (:class:`MPCSettings`), or its fields as keywords (``horizon=...``, which
    replace those of ``settings``); ``lead`` and ``shadow`` as
    :class:`~mpcattack.planners.attack.AttackPlanner`'s, but the MPC planners choose their
    start themselves by default (``lead=None``: the start point on T_g from which the
    victim's path to the trap, at its learned turning radius, is shortest) and shadow the
    victim before the attack by default, so that the attack begins a short move from eq. (21)
    instead of a walk from the wait spot while the victim drives on
    (docs/decisions/attack-start.md); ``shadow=False`` is Algorithm 2's wait beside p_s.
    ``fallback`` is Algorithm 2's sampled move (:class:`SampledDescent`), made when a solve
    fails and no previous plan is left (:meth:`fall_back`).
    """

    name = "mpc"

    horizon = _setting("horizon")
    solver_name = _setting("solver")
    hessian = _setting("hessian")
    centres = _setting("centres")
    regularisation = _setting("regularisation")
    move_weight = _setting("move_weight")
    move_smoothing = _setting("move_smoothing")
    max_iter = _setting("max_iter")
    max_solve_ms = _setting("max_solve_ms")
    penalty = _setting("penalty")
    warm_start = _setting("warm_start")
    multistart = _setting("multistart")
    reenter_outside = _setting("reenter")
    codegen = _setting("codegen")
    compression_seed = _setting("compression_seed")
    ensemble = _setting("ensemble")
    solver_options = _setting("solver_options")

    def __init__(self, trap, seed: int = 0, settings: MPCSettings | None = None,
                 lead: float | None = None, shadow: bool = True, **options) -> None:
        super().__init__(trap, seed, lead, shadow)
        self.settings = replace(settings or MPCSettings(), **options)

    @classmethod
    def option_names(cls) -> frozenset[str]:
        return super().option_names() | {f.name for f in fields(MPCSettings)}

    # ---- to be stated by a subclass -------------------------------------------------------
    def stage_constraints(self, st: Stage) -> list[tuple[ca.SX, float, float]]:
        """Hard (expression, lower, upper) triples of one stage: (20b)/(27b) the speed limit,
        clear of static obstacles."""
        out = [(ca.sumsqr(st.move) / self.reach**2, 0.0, 1.0)]
        for ox, oy, r in self.statics:
            out.append((ca.sumsqr(st.position - ca.DM([ox, oy])) / self.reach**2,
                        ((r + self.sc.attacker.radius) / self.reach) ** 2, ca.inf))
        return out

    def stage_soft_constraints(self, st: Stage) -> list[tuple[ca.SX, float, float]]:
        """Soft triples, expressions scaled to order one; each violation costs ``penalty`` v^2."""
        return []

    def stage_cost(self, st: Stage) -> ca.SX:
        """The objective's term of one stage."""
        raise NotImplementedError

    def terminal_cost(self, pose: ca.SX, trap: ca.SX) -> ca.SX:
        """The objective's term at the horizon's end, of the victim's pose x_N (3,): its
        distance to the trap, an admissible bound on the rest of its path. ``trap`` (2,) is a
        parameter of the problem, so one compiled problem serves every trap."""
        return self.soft_norm(pose[:2] - trap)

    # ---- the shared terms -----------------------------------------------------------------
    def distance_band(self, st: Stage, eta_max: float) -> list:
        """Soft: (20d)/(27d) ``eta <= ||P_j - p_v,j|| <= eta_max``, in units of eta_max^2."""
        return [(ca.sumsqr(st.position - st.victim[:2]) / eta_max**2,
                 (self.eta / eta_max) ** 2, 1.0)]

    def sector(self, st: Stage) -> list:
        """Soft: (20e) ``P_j`` inside the learned sector of the victim at instant j: within
        ``SECTOR_MARGIN D^`` (and eta) of it and on the inner side of both boundary rays, taken
        at ``SECTOR_MARGIN`` of the half-angles (a linear condition given the heading)."""
        out = self.distance_band(st, SECTOR_MARGIN * self.radius)
        rays = ray_sector(self.alpha, SECTOR_MARGIN)
        if rays is None:  # a full circle: the distance band alone
            return out
        lo, hi = rays
        rel, th = (st.position - st.victim[:2]) / self.radius, st.victim[2]
        ray_hi = ca.vertcat(ca.cos(th + hi), ca.sin(th + hi))
        ray_lo = ca.vertcat(ca.cos(th + lo), ca.sin(th + lo))
        out.append((ray_hi[0] * rel[1] - ray_hi[1] * rel[0], -ca.inf, 0.0))  # right of hi
        out.append((ray_lo[0] * rel[1] - ray_lo[1] * rel[0], 0.0, ca.inf))  # left of lo
        return out

    def move_cost(self, st: Stage) -> ca.SX | float:
        """``move_weight`` times the move's norm per ``mu T~``, smoothed at zero by
        ``move_smoothing mu T~`` (0 when the weight is 0)."""
        if not self.move_weight:
            return 0.0
        return self.move_weight * self.soft_norm(st.move, self.move_smoothing * self.reach) / (
            self.reach)

    def step_length(self, st: Stage) -> ca.SX:
        """The victim's predicted path over the stage."""
        return self.soft_norm(st.victim_next[:2] - st.victim[:2])

    @staticmethod
    def soft_norm(v, eps: float = 1e-6):
        return ca.sqrt(ca.sumsqr(v) + eps**2)

    # ---- building and solving -------------------------------------------------------------
    def on_reset(self) -> None:
        super().on_reset()
        self.fallback = SampledDescent(self)
        self.iterations: list[int] = []
        self.solve_status: list[str] = []
        self.solver_timeouts = self.solver_iteration_caps = 0
        self.on_knowledge()

    def on_knowledge(self) -> None:
        """The plan's predictors and the NLP through them, from what the planner knows (at
        the start of a run, and again when a mismatch re-estimate changed it)."""
        self.plan_predictors = [self.predictor_for(self.centres, self.compression_seed + m,
                                                   self.codegen)
                                for m in range(self.ensemble)]
        self.plan_predictor = self.plan_predictors[0]  # the start guesses roll out through it
        self._build()
        self._offsets = self.start_offsets()
        self._plan: NDArray[np.float64] | None = None  # (2, N) last plan
        self._plan_left = 0  # its planned moves not yet made
        self._duals: dict | None = None

    def victim_steps(self) -> list[ca.Function]:
        """The prediction models the plan is optimised through, one per ensemble member:
        ``(pose, vel, p_a) -> (next_pose, next_vel)`` one sensor period ahead (the learned
        surrogate)."""
        return [p.surrogate.step for p in self.plan_predictors]

    def _build(self) -> None:
        """The stages' NLP. Decision vector ``[s_0, u_0, s_1, u_1, ..., s_N]``: state ``s_j =
        (x_j of the M rollouts (6 M), P_{j-1} (2))``, control ``u_j = (P_j, slacks of stage
        j)``. Constraint rows per stage: the dynamics ``s_{j+1} - F(s_j, u_j)`` first (the
        equalities FATROP's structure detection looks for), then ``s_0`` fixed to the
        parameters (j = 0), the hard constraints, the soft ones minus their slacks."""
        N, steps = self.horizon, self.victim_steps()
        M = len(steps)
        nx = 6 * M + 2
        par = ca.SX.sym("par", 10)  # see parameters()
        s = [ca.SX.sym(f"s{j}", nx) for j in range(N + 1)]
        rows: list[tuple] = []  # (expression, lower, upper, kind) in constraint order
        w, J, offset = [], 0.0, 0
        index = {k: [] for k in ("plan", "states", "previous", "slacks")}
        for j in range(N):
            P = ca.SX.sym(f"P{j}", 2)
            states, stages = [], []
            for m, f in enumerate(steps):
                x = s[j][6 * m:6 * m + 6]
                pose_n, vel_n = f(x[:3], x[3:], P)
                states += [pose_n, vel_n]
                # FATROP needs every term within one stage, so x_{j+1} enters the stage's
                # terms as f^(x_j, P_j); IPOPT and SQP take the next stage's variable, whose
                # Hessian is far cheaper (docs/decisions/mpc-solver.md)
                ahead = pose_n if self.solver_name == "fatrop" else s[j + 1][6 * m:6 * m + 3]
                stages.append(Stage(j, P, s[j][6 * M:], x[:3], ahead))
            rows += [(e, 0.0, 0.0, "dynamics")
                     for e in ca.vertsplit(s[j + 1] - ca.vertcat(*states, P))]
            if j == 0:
                fixed = ca.vertcat(*[par[:6]] * M, par[6:8])
                rows += [(e, 0.0, 0.0, "fixed") for e in ca.vertsplit(s[0] - fixed)]
            rows += [(*c, "hard") for c in self.stage_constraints(stages[0])]
            soft = [c for st in stages for c in self.stage_soft_constraints(st)]
            S = ca.SX.sym(f"S{j}", len(soft))
            rows += [(c[0] - S[i], c[1], c[2], "soft") for i, c in enumerate(soft)]
            J += sum(self.stage_cost(st) for st in stages) / M
            J += self.regularisation * ca.sumsqr(stages[0].move) / (self.reach**2 * N)
            J += self.penalty * ca.sumsqr(S)
            w += [s[j], P, S]
            index["plan"].append(offset + nx + np.arange(2))
            index["slacks"].append(offset + nx + 2 + np.arange(len(soft)))
            offset += nx + 2 + len(soft)
            index["states"].append(offset + np.arange(6 * M))
            index["previous"].append(offset + 6 * M + np.arange(2))
        w.append(s[N])
        J += sum(self.terminal_cost(s[N][6 * m:6 * m + 3], par[8:10]) for m in range(M)) / M
        self._index = {k: np.concatenate(v) for k, v in index.items()}
        self._index["fixed"] = np.arange(nx)
        kinds = np.array([r[3] for r in rows])
        self._rows = {k: np.flatnonzero(kinds == k) for k in ("hard", "soft")}
        self._lbg = np.array([r[1] for r in rows], dtype=float)
        self._ubg = np.array([r[2] for r in rows], dtype=float)
        self._n_soft = len(self._rows["soft"])
        g = ca.vertcat(*[r[0] for r in rows])
        z = ca.vertcat(*w)
        self._n_x = z.numel()
        slacks = z[self._index["slacks"].tolist()]
        # the soft constraints' own values: their rows of g with the slacks added back
        self._soft = ca.Function("soft", [z, par], [g[self._rows["soft"].tolist()] + slacks])
        self._rollout = self._rollout_function(steps)
        nlp = {"x": z, "p": par, "f": J, "g": g}
        self._objective = ca.Function("objective", [z, par], [J])
        self._maps: dict[tuple[str, int], ca.Function] = {}  # (function, k) -> its map over k
        plugin, opts = nlpsol_options(self.solver_name, self.max_iter, self.hessian,
                                      self.max_solve_ms)
        if self.solver_name == "fatrop":
            opts["equality"] = [bool(k == "dynamics") for k in kinds]
        self.nlpsol_options = {**opts, **self.solver_options}
        self._solver = (compiled_nlpsol("mpc", plugin, nlp, self.nlpsol_options) if self.codegen
                        else ca.nlpsol("mpc", plugin, nlp, {**self.nlpsol_options, "expand": True}))

    def _rollout_function(self, steps: list[ca.Function]) -> ca.Function:
        """``(vec(P) (2 N,), par) -> vec(X)``: the M rollouts of a plan, ``X`` (6 M, N) with
        column j the states after P_j (a start guess without defects)."""
        P, par = ca.SX.sym("P", 2, self.horizon), ca.SX.sym("par", 10)
        pose, vel, columns = [par[:3]] * len(steps), [par[3:6]] * len(steps), []
        for j in range(self.horizon):
            for m, f in enumerate(steps):
                pose[m], vel[m] = f(pose[m], vel[m], P[:, j])
            columns.append(ca.vertcat(*[ca.vertcat(a, b) for a, b in zip(pose, vel, strict=True)]))
        return ca.Function("rollout", [ca.vec(P), par], [ca.vec(ca.horzcat(*columns))])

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

    def best_start(self, plans: list[NDArray], par: NDArray) -> tuple[int, NDArray] | None:
        """Index and decision vector of the plan (2, N) with the lowest objective, among those
        whose guess and objective are finite (a batch holding NaN or inf counts in
        ``nonfinite_evaluations``); None when there is none."""
        guesses = self._guess(np.stack(plans), par)
        costs = np.asarray(self._mapped("objective", len(plans))(guesses.T, par)).ravel()
        usable = np.isfinite(costs) & np.all(np.isfinite(guesses), axis=1)
        if not usable.all():
            self.nonfinite_evaluations += 1
            if not usable.any():
                return None
        i = int(np.argmin(np.where(usable, costs, np.inf)))
        return i, guesses[i]

    def _guess(self, plans: NDArray[np.float64], par: NDArray[np.float64]) -> NDArray:
        """Decision vectors (k, n_x) for ``plans`` (k, 2, N): each plan, its victim rollout
        (no defects) and the least slacks that make it meet the soft constraints."""
        k = len(plans)
        p = plans.transpose(0, 2, 1).reshape(k, -1)  # (k, 2 N): P_0, P_1, ...
        states = np.asarray(self._mapped("rollout", k)(p.T, par)).T  # (k, 6 M N)
        z = np.zeros((k, self._n_x))
        z[:, self._index["plan"]] = p
        z[:, self._index["states"]] = states
        z[:, self._index["previous"]] = p
        fixed = np.concatenate([*[par[:6]] * self.ensemble, par[6:8]])
        z[:, self._index["fixed"]] = fixed
        e = np.asarray(self._mapped("soft", k)(z.T, par)).T
        lo, hi = self._lbg[self._rows["soft"]], self._ubg[self._rows["soft"]]
        z[:, self._index["slacks"]] = e - np.clip(e, lo, hi)
        return z

    def split(self, z: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        """A decision vector's plan (2, N), victim rollout (6 M, N: column j the state after
        P_j) and slacks (in stage order)."""
        z = np.asarray(z, dtype=float).ravel()
        N = self.horizon
        return (z[self._index["plan"]].reshape(N, 2).T,
                z[self._index["states"]].reshape(N, -1).T, z[self._index["slacks"]])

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
        start = self.best_start(plans, par)
        if start is None:  # every start guess holds NaN or inf: no solve
            self._duals = None
            return self.fall_back(d)
        i, x0 = start
        if i:
            lam = {}
        sol = self._solver(x0=x0, p=par, lbg=self._lbg, ubg=self._ubg, **lam)
        stats = self._solver.stats()
        status = str(stats.get("return_status", ""))
        self.iterations.append(int(stats.get("iter_count", -1)))
        self.solve_status.append(status)
        self.solver_timeouts += status in TIME_LIMIT_STATUS
        self.solver_iteration_caps += status in ITERATION_CAP_STATUS
        z = np.asarray(sol["x"]).ravel()
        hard = self._rows["hard"]
        g = np.asarray(sol["g"]).ravel()[hard]
        if not finite(z, np.asarray(sol["f"], dtype=float), g):
            self.nonfinite_evaluations += 1
        elif (np.all(g >= self._lbg[hard] - FEASIBILITY_TOL)
              and np.all(g <= self._ubg[hard] + FEASIBILITY_TOL)):
            # converged, or stopped by a limit on an iterate meeting the hard constraints
            plan = self.split(z)[0]
            self._plan, self._plan_left = plan, self.horizon - 1
            self._duals = ({"lam_x0": sol["lam_x"], "lam_g0": sol["lam_g"]}
                           if stats.get("success") else None)
            return self.execute(d, plan)
        self.solver_failures += 1
        self._duals = None
        return self.fall_back(d)

    def fall_back(self, d: Decision) -> NDArray[np.float64]:
        """The move when no solve gave a plan: the previous plan one instant on while it has
        planned moves left (``shifted``), then Algorithm 2's sampled move (``sampled``)."""
        if self._plan is not None and self._plan_left > 0:
            return self._follow_shifted(d)
        self._plan = None
        self.fallback_moves["sampled"] += 1
        return self.fallback(d)

    def unpredicted_move(self, d: Decision) -> NDArray[np.float64]:
        """No finite prediction of the victim: the previous plan one instant on while it has
        planned moves left, then standing still (Algorithm 2's move needs the prediction)."""
        self._duals = None
        if self._plan is not None and self._plan_left > 0:
            return self._follow_shifted(d)
        self._plan = None
        return self.hold()

    def _follow_shifted(self, d: Decision) -> NDArray[np.float64]:
        self._plan, self._plan_left = self._shifted(), self._plan_left - 1
        self.fallback_moves["shifted"] += 1
        return self.velocity_to(d.attacker, self._plan[:, 0])

    def execute(self, d: Decision, plan: NDArray[np.float64]) -> NDArray[np.float64]:
        """The velocity that executes the plan's first move."""
        return self.velocity_to(d.attacker, plan[:, 0])

    @property
    def iterations_median(self) -> float:
        return float(np.median(self.iterations)) if self.iterations else float("nan")

    def stats(self) -> PlannerStats:
        return replace(super().stats(), no_descent=self.fallback.no_descent,
                       iterations_median=self.iterations_median,
                       solver_timeouts=self.solver_timeouts,
                       solver_iteration_caps=self.solver_iteration_caps,
                       fallback_moves=dict(self.fallback_moves))
