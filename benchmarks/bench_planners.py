"""Per-step planning time of the attack planners, and of mpc-p1's problem in do-mpc, one process.

1. Closed loop: each planner (macro-p2, mpc-p1, mpc-p2, scp-p1, sampling-shortest; the MPC
   planners with FATROP compiled to C, their default, and in CasADi's interpreter,
   ``codegen=False``; mpc-p1 also with IPOPT, ``solver=ipopt``, and through an ensemble of
   three compressions, ``ensemble=3``) attacks
   the victim on the scenario from the same start with the same seed; the table gives the
   planning time of every decision after the attack started (median, p95, ms; approach and
   attack steps), the number of decisions and the solver failures; then, for the optimisation
   planners, the decisions that ran their optimiser (re-entries from outside the sector and the
   sampling planners' moves do not) and the time of those decisions alone (``attack_move``,
   start guesses included).
2. do-mpc: the optimal-control problem of mpc-p1 (same surrogate with the same compressed
   centres, horizon, cost with its move cost, hard speed constraint, soft distance-band and
   sector constraints, IPOPT with the options mpc-p1 uses with ``solver=ipopt``) built in
   do-mpc and solved from the states mpc-p1 recorded at its solves (victim's predicted pose
   and velocity, attacker position), each from do-mpc's own warm start of the previous solve;
   times of ``make_step`` against mpc-p1's solver call on the same states (replayed with its
   recorded start), and the ratios of the medians; also mpc-p1's problem as posed for IPOPT
   (``solver=ipopt``) solved from the same recorded starts (without duals: those are
   FATROP's); do-mpc as it comes and with its NLP compiled (``MPC.compile_nlp``, same gcc
   flags). do-mpc is imported here only (``pip install do-mpc``); without it the section is
   skipped. The first build of a
   compiled problem takes tens of seconds (``build s``); later runs load it from the cache.

    python benchmarks/bench_planners.py [--scenario paper-sim] [--victim dwa]
                                        [--model runs/paper-sim/model.npz] [--trap 5 12] [--seed 0]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # before numpy is imported: one core, no BLAS threads

import argparse  # noqa: E402
import contextlib  # noqa: E402
import io  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from mpcattack.experiment import knowledge_from  # noqa: E402
from mpcattack.model.avoidance import AvoidanceModel  # noqa: E402
from mpcattack.model.codegen import FLAGS, CodegenError  # noqa: E402
from mpcattack.planners import make_planner  # noqa: E402
from mpcattack.planners.mpc import SECTOR_MARGIN, nlpsol_options  # noqa: E402
from mpcattack.scenarios import load_scenario  # noqa: E402
from mpcattack.victims import make_victim  # noqa: E402
from mpcattack.world.simulator import Simulator  # noqa: E402

# (label, planner, options): the MPC planners compiled (their default) and interpreted
PLANNERS = (("macro-p2", "macro-p2", {}),
            ("mpc-p1", "mpc-p1", {}), ("mpc-p1 interpreted", "mpc-p1", {"codegen": False}),
            ("mpc-p1 ipopt", "mpc-p1", {"solver": "ipopt"}),
            ("mpc-p1 ensemble=3", "mpc-p1", {"ensemble": 3}),
            ("mpc-p2", "mpc-p2", {}), ("mpc-p2 interpreted", "mpc-p2", {"codegen": False}),
            ("scp-p1", "scp-p1", {}), ("sampling-shortest", "sampling-shortest", {}))
REPLAYED = ("mpc-p1", "mpc-p1 interpreted")  # one problem, one closed loop: replayed vs do-mpc


class RecordedSolver:
    """Wraps a CasADi nlpsol: records the arguments (start, duals, parameters) of every call,
    so each solve can be replayed exactly (and timed side by side with do-mpc)."""

    def __init__(self, solver) -> None:
        self.solver, self.calls = solver, []

    def __call__(self, **kwargs):
        self.calls.append(kwargs)
        return self.solver(**kwargs)

    def replayer(self, solver=None):
        """``replay(i)``: solve call i again, True if it converged. By default through the
        recorded solver with all the recorded arguments; through another ``solver`` of the same
        NLP from call i's start and parameters only (the duals are the recorded solver's)."""
        target = self.solver if solver is None else solver

        def replay(i: int) -> bool:
            args = self.calls[i]
            if solver is not None:
                args = {k: v for k, v in args.items() if not k.startswith("lam")}
            target(**args)
            return bool(target.stats()["success"])
        return replay

    def stats(self):
        return self.solver.stats()


def closed_loop(name, scenario, victim, knowledge, trap, seed, **options):
    agent = make_planner(name, trap, seed=seed, **options)
    if hasattr(agent, "_build"):  # record mpc-p1's solves for the do-mpc comparison
        build = agent._build

        def timed_build():
            t0 = time.perf_counter()
            build()
            agent.build_s = time.perf_counter() - t0
            if hasattr(agent, "_solver"):
                agent._solver = RecordedSolver(agent._solver)

        agent._build = timed_build
    agent.solve_ms = []  # attack decisions that ran the optimiser (not re-entries)
    move = agent.attack_move

    def timed_move(d):
        before = len(getattr(agent, "iterations", ()))
        t0 = time.perf_counter()
        u = move(d)
        if len(getattr(agent, "iterations", ())) > before:
            agent.solve_ms.append(1e3 * (time.perf_counter() - t0))
        return u

    agent.attack_move = timed_move
    Simulator(scenario, victim, agent, knowledge, seed=seed, trap=trap).run()
    return agent


def do_mpc_controller(agent, compiled: bool):
    """mpc-p1's problem as a do-mpc controller; ``compiled``: its NLP compiled to C first
    (``MPC.compile_nlp``)."""
    import do_mpc  # noqa: PLC0415 - only this benchmark needs it

    N, f = agent.horizon, agent.plan_predictor.surrogate.step
    model = do_mpc.model.Model("discrete", "SX")
    pose = model.set_variable("_x", "pose", (3, 1))
    vel = model.set_variable("_x", "vel", (3, 1))
    pa = model.set_variable("_x", "pa", (2, 1))
    u = model.set_variable("_u", "u", (2, 1))
    p_next = pa + u  # P_j, paired with the victim at this stage as in mpc-p1
    pose_n, vel_n = f(pose, vel, p_next)
    model.set_rhs("pose", pose_n)
    model.set_rhs("vel", vel_n)
    model.set_rhs("pa", p_next)
    rel = p_next - pose[:2]
    lo, hi = (SECTOR_MARGIN * a for a in agent.alpha)
    ray_hi = ca.vertcat(ca.cos(pose[2] + hi), ca.sin(pose[2] + hi))
    ray_lo = ca.vertcat(ca.cos(pose[2] + lo), ca.sin(pose[2] + lo))
    eta_max = SECTOR_MARGIN * agent.radius
    model.set_expression("band_hi", ca.sumsqr(rel) / eta_max**2)
    model.set_expression("band_lo", -ca.sumsqr(rel) / eta_max**2)
    model.set_expression("ray_hi", (ray_hi[0] * rel[1] - ray_hi[1] * rel[0]) / agent.radius)
    model.set_expression("ray_lo", -(ray_lo[0] * rel[1] - ray_lo[1] * rel[0]) / agent.radius)
    model.set_expression("speed", ca.sumsqr(u) / agent.reach**2)
    step_len = ca.sqrt(ca.sumsqr(pose_n[:2] - pose[:2]) + 1e-12)
    reg = agent.regularisation * ca.sumsqr(u) / (agent.reach**2 * N)
    if agent.move_weight:  # RecedingHorizon.move_cost, per stage
        eps = agent.move_smoothing * agent.reach
        reg += agent.move_weight * agent.soft_norm(u, eps) / agent.reach
    model.set_expression("stage", step_len + reg)
    model.set_expression("terminal",
                         ca.sqrt(ca.sumsqr(pose[:2] - ca.DM(agent.trap)) + 1e-12))
    model.setup()

    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = N
    mpc.settings.t_step = agent.period
    mpc.settings.n_robust = 0
    mpc.settings.store_full_solution = False
    # mpc-p1's IPOPT options (tolerances, iteration limit, barrier rule, warm start)
    mpc.settings.nlpsol_opts = {"print_time": False,
                                **nlpsol_options("ipopt", agent.max_iter, agent.hessian)[1]}
    # do-mpc's terminal cost is on x_N after N steps, the stage cost on each (x_k, u_k)
    mpc.set_objective(lterm=model.aux["stage"], mterm=model.aux["terminal"])
    mpc.set_rterm(u=0.0)
    mpc.set_nl_cons("speed", model.aux["speed"], ub=1.0)
    for name, ub in (("band_hi", 1.0), ("band_lo", -(agent.eta / eta_max) ** 2),
                     ("ray_hi", 0.0), ("ray_lo", 0.0)):
        mpc.set_nl_cons(name, model.aux[name], ub=ub, soft_constraint=True,
                        penalty_term_cons=agent.penalty)
    mpc.setup()
    if compiled:
        do_mpc.optimizer.nlpsol = ca.nlpsol  # compile_nlp calls it; do-mpc 5.1 never imports it
        with (tempfile.TemporaryDirectory() as work, contextlib.chdir(work),
              contextlib.redirect_stdout(io.StringIO())):
            mpc.compile_nlp(overwrite=True, compiler_command="gcc " + " ".join(FLAGS)
                            + " nlp.c -o nlp.so")
    return mpc


def do_mpc_stepper(mpc, calls):
    """``step(i)``: do-mpc's ``make_step`` from recorded solve i's state (its own warm start
    from its previous solve, so the calls must come in order); True if it converged."""
    def step(i: int) -> bool:
        par = np.asarray(calls[i]["p"], dtype=float).ravel()
        x0 = par[:8].reshape(-1, 1)  # victim pose, velocity state, attacker position
        if i == 0:
            mpc.x0 = x0
            mpc.set_initial_guess()
        mpc.make_step(x0)
        return bool(mpc.solver_stats["success"])
    return step


def side_by_side(contenders: dict, n: int) -> dict[str, tuple[NDArray, int]]:
    """For each recorded solve in turn, every contender once: the seconds of each call and the
    number that did not converge, with the machine's load drift shared alike."""
    times = {name: np.empty(n) for name in contenders}
    failed = dict.fromkeys(contenders, 0)
    for i in range(n):
        for name, call in contenders.items():
            t0 = time.perf_counter()
            ok = call(i)
            times[name][i] = time.perf_counter() - t0
            failed[name] += not ok
    return {name: (times[name], failed[name]) for name in contenders}


def ms(values) -> tuple[float, float]:
    v = 1e3 * np.asarray(values, dtype=float)
    return float(np.median(v)), float(np.percentile(v, 95))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-sim", help="preset name or scenario TOML path")
    ap.add_argument("--victim", default="dwa", help="dwa, apf or module:Class")
    ap.add_argument("--model", default="runs/paper-sim/model.npz",
                    help="learned model (.npz); learned afresh if the file is missing")
    ap.add_argument("--trap", type=float, nargs=2, default=(5.0, 12.0))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--planners", nargs="+", default=None, metavar="LABEL",
                    help="only these rows of the closed-loop table (default: all); the "
                         "do-mpc section needs mpc-p1")
    args = ap.parse_args(argv)

    scenario = load_scenario(args.scenario)
    victim = make_victim(args.victim)
    if Path(args.model).exists():
        model = AvoidanceModel.load(args.model)
    else:
        from mpcattack.learning.runner import learn  # noqa: PLC0415

        print(f"({args.model} not found: learning the model, seed {args.seed})")
        model = learn(scenario, victim, seed=args.seed, progress=False).model
    knowledge = knowledge_from(model)
    trap = tuple(args.trap)

    print(f"Closed loop: {args.victim} on {scenario.name}, trap {trap}, seed {args.seed}, "
          f"model {args.model} ({', '.join(map(str, model.n_support_vectors))} support "
          f"vectors), one core, default options")
    print(f"  {'planner':<22}{'build s':>8}{'decisions':>10}{'median ms':>11}{'p95 ms':>9}"
          f"{'failures':>10}{'solves':>8}{'solve median':>14}{'solve p95':>11}")
    agents = {}
    for label, name, options in PLANNERS:
        if args.planners is not None and label not in args.planners:
            continue
        try:
            agent = closed_loop(name, scenario, victim, knowledge, trap, args.seed, **options)
        except CodegenError as exc:  # no C compiler: the compiled rows are left out
            print(f"  {label}: skipped ({exc})")
            continue
        agents[label] = agent
        med, p95 = ms(np.array(agent.plan_ms) / 1e3) if agent.plan_ms else (np.nan, np.nan)
        s_med, s_p95 = (np.percentile(agent.solve_ms, [50, 95]) if agent.solve_ms
                        else (np.nan, np.nan))
        build = getattr(agent, "build_s", np.nan)
        print(f"  {label:<22}{build:>8.1f}{len(agent.plan_ms):>10}{med:>11.2f}{p95:>9.2f}"
              f"{agent.solver_failures:>10}{len(agent.solve_ms):>8}{s_med:>14.2f}{s_p95:>11.2f}")
    print()
    if "mpc-p1" not in agents and "mpc-p1 interpreted" not in agents:
        return 0
    p1 = agents.get("mpc-p1") or agents["mpc-p1 interpreted"]
    calls = p1._solver.calls
    print(f"Same mpc-p1 problem from its {len(calls)} recorded solve states (N = {p1.horizon}, "
          f"{p1.plan_predictor.surrogate.n_centres} kernel centres, max_iter {p1.max_iter}); "
          f"per state each contender in turn: mpc-p1's solver calls replayed with their "
          f"recorded start and duals, do-mpc's make_step")
    replayed = {label: agent for label, agent in agents.items() if label in REPLAYED}
    contenders = {f"{label} nlpsol call": agent._solver.replayer()
                  for label, agent in replayed.items()}
    if "mpc-p1 ipopt" in agents and p1 is agents.get("mpc-p1"):
        contenders["mpc-p1 ipopt, same starts"] = p1._solver.replayer(
            agents["mpc-p1 ipopt"]._solver.solver)
    try:
        import do_mpc  # noqa: PLC0415 - only this benchmark needs it
    except ImportError:
        print("  do-mpc is not installed: pip install do-mpc   (do-mpc left out)")
    else:
        for compiled in (False, True):
            label = f"do-mpc {do_mpc.__version__} make_step" + (" compiled" * compiled)
            contenders[label] = do_mpc_stepper(do_mpc_controller(p1, compiled), calls)
    n = min(len(agent._solver.calls)  # the same closed loop: equal unless it diverged
            for agent in replayed.values())
    results = side_by_side(contenders, n)
    print(f"  {'contender':<34}{'median ms':>11}{'p95 ms':>9}{'not converged':>15}")
    for name, (t, failed) in results.items():
        print(f"  {name:<34}{ms(t)[0]:>11.2f}{ms(t)[1]:>9.2f}{failed:>15}")
    own = [name for name in results if name.startswith("mpc-p1")]
    for other in (name for name in results if name.startswith("do-mpc")):
        for name in own:
            a, b = results[other][0], results[name][0]
            print(f"  ratio {other} / {name}: median {np.median(a) / np.median(b):.2f}, "
                  f"p95 {np.percentile(a, 95) / np.percentile(b, 95):.2f}")
    print(f"  (do-mpc soft constraints: its own slack formulation with penalty {p1.penalty:g}; "
          f"each do-mpc step warm-starts from its previous solution; CasADi {ca.__version__}; "
          f"compiled: gcc {' '.join(FLAGS)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
