"""Per-step planning time of the attack planners, and of mpc-p1's problem in do-mpc, one process.

1. Closed loop: each planner (mpc-p1, mpc-p2, scp-p1 if it exists, sampling-shortest) attacks
   the victim on the scenario from the same start with the same seed; the table gives the
   planning time of every decision after the attack started (median, p95, ms; approach and
   attack steps), the number of decisions and the solver failures; then, for the optimisation
   planners, the decisions that ran their optimiser (re-entries from outside the sector and the
   sampling planners' moves do not) and the time of those decisions alone (``attack_move``,
   start guesses included).
2. do-mpc: the optimal-control problem of mpc-p1 (same surrogate with the same compressed
   centres, horizon, cost, hard speed constraint, soft distance-band and sector constraints,
   IPOPT with the same iteration limit) built in do-mpc and solved from the states mpc-p1
   recorded at its solves (victim's predicted pose and velocity, attacker position), each from
   do-mpc's own warm start of the previous solve; times of ``make_step`` against mpc-p1's solver
   call on the same states, and the ratio of the medians. do-mpc is imported here only
   (``pip install do-mpc``); without it the section is skipped.

    python benchmarks/bench_planners.py [--scenario paper-sim] [--victim dwa]
                                        [--model runs/models/sim-dwa.npz] [--trap 5 12] [--seed 0]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # before numpy is imported: one core, no BLAS threads

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402

from mpcattack.experiment import knowledge_from  # noqa: E402
from mpcattack.learning.model import AvoidanceModel  # noqa: E402
from mpcattack.planners import make_planner  # noqa: E402
from mpcattack.planners.mpc_p1 import SECTOR_MARGIN  # noqa: E402
from mpcattack.scenarios import load_scenario  # noqa: E402
from mpcattack.victims import make_victim  # noqa: E402
from mpcattack.world.simulator import Simulator  # noqa: E402

PLANNERS = ("mpc-p1", "mpc-p2", "scp-p1", "sampling-shortest")


class TimedSolver:
    """Wraps a CasADi nlpsol: records the parameter vector and the seconds of every call."""

    def __init__(self, solver) -> None:
        self.solver, self.calls = solver, []

    def __call__(self, **kwargs):
        t0 = time.perf_counter()
        out = self.solver(**kwargs)
        self.calls.append((np.asarray(kwargs["p"], dtype=float).ravel(),
                           time.perf_counter() - t0))
        return out

    def stats(self):
        return self.solver.stats()


def closed_loop(name, scenario, victim, knowledge, trap, seed):
    agent = make_planner(name, trap, seed=seed)
    if hasattr(agent, "_build"):  # record mpc-p1's solves for the do-mpc comparison
        build = agent._build

        def timed_build():
            build()
            if hasattr(agent, "_solver"):
                agent._solver = TimedSolver(agent._solver)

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


def do_mpc_times(agent, calls):
    """Seconds of do-mpc's ``make_step`` on mpc-p1's recorded states; None without do-mpc."""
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
    model.set_expression("stage", step_len + reg)
    model.set_expression("terminal",
                         ca.sqrt(ca.sumsqr(pose[:2] - ca.DM(agent.trap)) + 1e-12))
    model.setup()

    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = N
    mpc.settings.t_step = agent.period
    mpc.settings.n_robust = 0
    mpc.settings.store_full_solution = False
    mpc.settings.nlpsol_opts = {
        "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
        "ipopt.max_iter": agent.max_iter, "ipopt.tol": 1e-4, "ipopt.acceptable_tol": 1e-2,
        "ipopt.acceptable_iter": 2, "ipopt.mu_strategy": "adaptive",
    }
    # do-mpc's terminal cost is on x_N after N steps, the stage cost on each (x_k, u_k)
    mpc.set_objective(lterm=model.aux["stage"], mterm=model.aux["terminal"])
    mpc.set_rterm(u=0.0)
    mpc.set_nl_cons("speed", model.aux["speed"], ub=1.0)
    for name, ub in (("band_hi", 1.0), ("band_lo", -(agent.eta / eta_max) ** 2),
                     ("ray_hi", 0.0), ("ray_lo", 0.0)):
        mpc.set_nl_cons(name, model.aux[name], ub=ub, soft_constraint=True,
                        penalty_term_cons=agent.penalty)
    mpc.setup()

    times, failures = [], 0
    for i, (par, _) in enumerate(calls):
        x0 = np.concatenate([par[:3], par[3:6], par[6:8]]).reshape(-1, 1)
        if i == 0:
            mpc.x0 = x0
            mpc.set_initial_guess()
        t0 = time.perf_counter()
        mpc.make_step(x0)
        times.append(time.perf_counter() - t0)
        failures += not mpc.solver_stats["success"]
    return np.array(times), failures, do_mpc.__version__


def ms(values) -> tuple[float, float]:
    v = 1e3 * np.asarray(values, dtype=float)
    return float(np.median(v)), float(np.percentile(v, 95))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-sim", help="preset name or scenario TOML path")
    ap.add_argument("--victim", default="dwa", help="dwa, apf or module:Class")
    ap.add_argument("--model", default="runs/models/sim-dwa.npz",
                    help="learned model (.npz); learned afresh if the file is missing")
    ap.add_argument("--trap", type=float, nargs=2, default=(5.0, 12.0))
    ap.add_argument("--seed", type=int, default=0)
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
    print(f"  {'planner':<20}{'decisions':>10}{'median ms':>11}{'p95 ms':>9}{'failures':>10}"
          f"{'solves':>8}{'solve median':>14}{'solve p95':>11}")
    agents, notes = {}, []
    for name in PLANNERS:
        try:
            agent = closed_loop(name, scenario, victim, knowledge, trap, args.seed)
        except Exception as exc:  # noqa: BLE001 - a planner not in this tree yet is skipped
            notes.append(f"  {name}: skipped ({type(exc).__name__}: {exc})")
            continue
        agents[name] = agent
        med, p95 = ms(np.array(agent.plan_ms) / 1e3) if agent.plan_ms else (np.nan, np.nan)
        s_med, s_p95 = (np.percentile(agent.solve_ms, [50, 95]) if agent.solve_ms
                        else (np.nan, np.nan))
        print(f"  {name:<20}{len(agent.plan_ms):>10}{med:>11.2f}{p95:>9.2f}"
              f"{agent.solver_failures:>10}{len(agent.solve_ms):>8}{s_med:>14.2f}{s_p95:>11.2f}")
    for note in notes:
        print(note)
    print()

    p1 = agents.get("mpc-p1")
    if p1 is None:
        return 0
    calls = p1._solver.calls
    print(f"Same mpc-p1 problem from its {len(calls)} recorded solve states (N = {p1.horizon}, "
          f"{p1.plan_predictor.surrogate.n_centres} kernel centres, max_iter {p1.max_iter})")
    try:
        dm_times, dm_fail, version = do_mpc_times(p1, calls)
    except ImportError:
        print("  do-mpc is not installed: pip install do-mpc   (section skipped)")
        return 0
    own = np.array([s for _, s in calls])
    print(f"  {'solver':<28}{'median ms':>11}{'p95 ms':>9}{'not converged':>15}")
    own_fail = sum(not s.startswith("Solve_Succeeded") and "Acceptable" not in s
                   for s in p1.solve_status)
    print(f"  {'mpc-p1 nlpsol call':<28}{ms(own)[0]:>11.2f}{ms(own)[1]:>9.2f}{own_fail:>15}")
    print(f"  {'do-mpc ' + version + ' make_step':<28}{ms(dm_times)[0]:>11.2f}"
          f"{ms(dm_times)[1]:>9.2f}{dm_fail:>15}")
    print(f"  ratio do-mpc / mpc-p1: median {np.median(dm_times) / np.median(own):.2f}, "
          f"p95 {np.percentile(dm_times, 95) / np.percentile(own, 95):.2f}")
    print(f"  (do-mpc soft constraints: its own slack formulation with penalty {p1.penalty:g}; "
          f"each do-mpc step warm-starts from its previous solution; CasADi {ca.__version__})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
