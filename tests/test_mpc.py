"""MPC planners: constraints of the executed move, warm start, and the fallback on failure."""

from __future__ import annotations

import numpy as np
import pytest

from mpcattack.errors import InputError
from mpcattack.experiment import knowledge_from
from mpcattack.geometry import pre_attack_position
from mpcattack.planners import make_planner
from mpcattack.planners.attack import Decision
from mpcattack.scenarios import load_scenario
from mpcattack.tracking import VictimEstimate

pytestmark = pytest.mark.slow
SC = load_scenario("paper-sim")
TRAP = (5.0, 12.0)


def planner(dwa_learning, name="mpc-p1", **options):
    """A planner reset on paper-sim with the session's learned model. The MPC planners solve
    through CasADi's interpreter (``codegen=False``) unless ``codegen`` is given: what these
    tests check does not depend on the compiled path, and test_codegen.py shows that a
    compiled problem plans exactly as the interpreted one (same moves, iterations, plans)."""
    if name.startswith("mpc-"):
        options.setdefault("codegen", False)
    p = make_planner(name, TRAP, seed=0, **options)
    p.reset(SC, knowledge_from(dwa_learning.model))
    return p


def decision(p, attacker_offset=(1.0, -0.6), heading=np.pi / 4, step=0):
    """A victim at the entry point heading along T_g, the attacker at a body-frame offset."""
    pose = np.array([8.5, 8.5, heading])
    vel = np.array([0.6, 0.0, 0.0])
    c, s = np.cos(heading), np.sin(heading)
    off = np.array([c * attacker_offset[0] - s * attacker_offset[1],
                    s * attacker_offset[0] + c * attacker_offset[1]])
    nxt, nvel = p.predictor.step(pose, vel, pose[:2] + off)
    return Decision(step, VictimEstimate(pose, vel), nxt[0], nvel[0], pose[:2] + off)


@pytest.mark.parametrize("name", ["mpc-p1", "mpc-p2", "scp-p1"])
def test_first_move_respects_mu_and_eta(dwa_learning, name):
    p = planner(dwa_learning, name)
    T = SC.timing.sensor_period
    for k, offset in enumerate([(1.0, -0.6), (0.7, -0.3), (1.6, -1.2), (0.6, 0.0)]):
        d = decision(p, offset, step=k)
        u = p.attack_move(d)
        assert np.hypot(*u) <= SC.attacker.max_speed * (1 + 1e-9)
        landed = d.attacker + u * T
        # the move lands at least eta from where the victim will be when it lands
        assert np.hypot(*(landed - d.next_pose[:2])) >= SC.attacker.safety_distance - 1e-6


def test_warm_start_cuts_iterations(dwa_learning):
    """The same decisions solved with and without the shifted previous solution and its duals:
    warm starts need fewer IPOPT iterations in total (counted, not timed). FATROP takes a
    primal start only, and from the shifted plan it needs more iterations, not fewer
    (docs/results/mpc.md, session 13)."""
    totals = {}
    for warm in (True, False):
        p = planner(dwa_learning, max_iter=100, warm_start=warm, solver="ipopt")
        d = decision(p)
        for k in range(8):
            u = p.attack_move(d)
            pose, vel = p.predictor.step(d.next_pose, d.next_vel, d.attacker + u * 0.1)
            d = Decision(k + 1, VictimEstimate(d.next_pose, d.next_vel), pose[0], vel[0],
                         d.attacker + u * 0.1)
        totals[warm] = sum(p.iterations[1:])  # the first solve is cold in both
    assert totals[True] < totals[False]


@pytest.mark.parametrize("name, options", [("mpc-p1", {}), ("mpc-p2", {})])
def test_attacker_outside_the_sector_reenters_without_solving(dwa_learning, name, options):
    """From behind the victim (outside A^_d) the move heads for the eq. (21) pre-attack
    position at full speed, is counted as a re-entry, and no NLP is solved (mpc-p2 may also
    wait outside, as P2 allows: ``reenter=False``)."""
    p = planner(dwa_learning, name, **options)
    d = decision(p, attacker_offset=(-1.5, 0.3))
    assert not p.in_sector(d.next_pose, d.attacker)
    u = p.attack_move(d)
    target = pre_attack_position(d.next_pose[:2], float(d.next_pose[2]), p.radius, p.alpha,
                                 p.start, p.goal, p.trap)
    assert np.hypot(*(target - d.attacker)) > SC.attacker.max_speed * SC.timing.sensor_period
    np.testing.assert_allclose(u, SC.attacker.max_speed * (target - d.attacker)
                               / np.hypot(*(target - d.attacker)))
    assert (p.reentries, p.iterations, p.solver_failures) == (1, [], 0)
    assert len(p.attack_move(decision(p))) == 2 and len(p.iterations) == 1  # inside: solves


def test_infeasible_step_falls_back_and_is_counted(dwa_learning):
    """An attacker inside a static obstacle's exclusion disc cannot meet the hard obstacle
    constraint in one move: the solve fails, the sampling move is used, and it is counted."""
    p = planner(dwa_learning)
    d = decision(p)
    p.statics = np.array([[*d.attacker, 1.0]])  # the attacker stands in a 1 m obstacle
    p._build()
    u = p.attack_move(d)
    assert p.solver_failures == 1
    assert np.all(np.isfinite(u)) and np.hypot(*u) <= SC.attacker.max_speed * (1 + 1e-9)


class _LinearVictim:
    """A victim whose response is linear in the attacker's position: it drives at a constant
    velocity ``c`` and is pushed by ``K (p_v - p_a)`` per period, its heading fixed."""

    c = np.array([0.04, 0.045])
    K = np.array([[0.05, 0.01], [-0.01, 0.04]])


@pytest.mark.parametrize("solver, tight", [("fatrop", {"fatrop.tol": 1e-10}),
                                           ("ipopt", {"ipopt.tol": 1e-10,
                                                      "ipopt.acceptable_iter": 1000})])
def test_linear_victim_optimum_equals_a_hand_posed_convex_problem(dwa_learning, solver, tight):
    """With a linear victim (heading fixed), mpc-p1's open-loop optimum is the solution of the
    same problem posed by hand in cvxpy: path length + terminal distance + move regularisation
    (squares and the smoothed L1 move cost),
    the speed limit and the sector (a cone and two half-planes for a fixed heading). The soft
    constraints are made stiff (penalty 1e8) so that they act as the hand problem's hard ones;
    eta is inactive at the optimum (checked)."""
    import casadi as ca
    import cvxpy as cp

    from mpcattack.planners.mpc import SECTOR_MARGIN
    from mpcattack.planners.mpc_p1 import MPCP1

    lin = _LinearVictim()

    class LinearMPC(MPCP1):
        def victim_steps(self):
            pose, vel, pa = ca.SX.sym("pose", 3), ca.SX.sym("vel", 3), ca.SX.sym("pa", 2)
            push = ca.mtimes(ca.DM(lin.K), pose[:2] - pa)
            nxt = ca.vertcat(pose[:2] + ca.DM(lin.c) + push, pose[2])
            return [ca.Function("lin", [pose, vel, pa], [nxt, vel])]

    N = 6
    p = LinearMPC(TRAP, horizon=N, max_iter=500, centres=None, penalty=1e8, solver=solver,
                  solver_options=tight, codegen=False)
    p.reset(SC, knowledge_from(dwa_learning.model))
    pose0, vel0 = np.array([8.5, 8.5, np.pi / 4]), np.array([0.6, 0.0, 0.0])
    c, s = np.cos(pose0[2]), np.sin(pose0[2])
    pa0 = pose0[:2] + np.array([[c, -s], [s, c]]) @ [1.2, -0.6]  # 1.34 m at -27 deg: in A_d
    par = p.parameters(pose0, vel0, pa0)
    plan0 = np.tile(pa0[:, None], (1, N))
    sol = p._solver(x0=p._guess(plan0[None], par)[0], p=par, lbg=p._lbg, ubg=p._ubg)
    assert p._solver.stats()["success"]
    plan = p.split(sol["x"])[0]

    P = cp.Variable((2, N))
    x, prev, moves, cons = [pose0[:2]], pa0, [], []
    lo, hi = (SECTOR_MARGIN * a for a in p.alpha)
    th = pose0[2]
    r_hi, r_lo = (np.array([np.cos(th + a), np.sin(th + a)]) for a in (hi, lo))
    for j in range(N):
        rel = P[:, j] - x[j]
        cons += [cp.norm(P[:, j] - prev) <= p.reach,
                 cp.norm(rel) <= SECTOR_MARGIN * p.radius,
                 r_hi[0] * rel[1] - r_hi[1] * rel[0] <= 0,
                 r_lo[0] * rel[1] - r_lo[1] * rel[0] >= 0]
        x.append(x[-1] + lin.c + lin.K @ (x[-1] - P[:, j]))
        moves.append(P[:, j] - prev)
        prev = P[:, j]
    path = sum(cp.norm(x[j + 1] - x[j]) for j in range(N))
    reg = p.regularisation * sum(cp.sum_squares(u) for u in moves) / (p.reach**2 * N)
    eps = p.move_smoothing * p.reach  # the L1 move cost: sqrt(||u||^2 + eps^2) is a norm too
    reg += p.move_weight * sum(cp.norm(cp.hstack([u, [eps]])) for u in moves) / p.reach
    hand = cp.Problem(cp.Minimize(path + cp.norm(x[-1] - np.asarray(TRAP)) + reg), cons)
    hand.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    assert abs(float(sol["f"]) - hand.value) < 1e-6
    np.testing.assert_allclose(plan, P.value, atol=1e-4)
    victim = np.array([xj.value if hasattr(xj, "value") else xj for xj in x[:-1]])
    assert np.all(np.hypot(*(P.value.T - victim).T) > p.eta + 1e-3)  # eta inactive


def test_planning_surrogate_depends_on_the_model_and_compression_seed_only(dwa_learning):
    """Two run seeds plan through the same compressed surrogate (so one compiled problem
    serves both); another compression seed gives other k-means centres."""
    def centres(**options):
        p = make_planner("mpc-p1", TRAP, codegen=False, **options)
        p.reset(SC, knowledge_from(dwa_learning.model))
        return np.vstack([e.centres for e in p.plan_predictor.model.expansions_])

    a, b = centres(seed=0), centres(seed=7)
    assert a.shape == (30, 10) and np.array_equal(a, b)
    assert not np.allclose(a, centres(seed=0, compression_seed=1))


def test_mpc_p2_path_weight_adds_the_predicted_path_length(dwa_learning):
    """The objective of one plan with path_weight 1 minus with 0 is the length of the victim's
    rollout through the surrogate, summed here by hand; sector=True swaps the (27d) band (one
    soft constraint per instant) for mpc-p1's three (band to 0.9 D^ and both rays)."""
    costs, n_soft = {}, {}
    for weight, sector in ((0.0, False), (1.0, True)):
        p = planner(dwa_learning, "mpc-p2", path_weight=weight, sector=sector)
        d = decision(p)
        par = p.parameters(d.next_pose, d.next_vel, d.attacker)
        plan = p.initial_plan(d)
        x0 = p._guess(plan[None], par)[0]
        _, states, slacks = p.split(x0)
        costs[weight] = float(p._objective(x0, par)) - p.penalty * float(
            np.sum(slacks**2))  # slack penalties aside
        n_soft[sector] = p._n_soft
        track = np.vstack([d.next_pose[:2], states[:2].T])
    eps = 1e-6  # RecedingHorizon.soft_norm's smoothing
    length = np.sum(np.sqrt(np.sum(np.diff(track, axis=0) ** 2, axis=1) + eps**2))
    assert costs[1.0] - costs[0.0] == pytest.approx(length, rel=1e-9)
    assert (n_soft[False], n_soft[True]) == (p.horizon, 3 * p.horizon)


def test_ensemble_plans_through_the_mean_of_its_members(dwa_learning):
    """With ensemble=2 the NLP holds one victim rollout per compression (k-means seeds 0 and
    1): for one plan, each rollout is the one a single-surrogate planner with that compression
    seed predicts, the objective (slack penalties aside) is the mean of theirs, and every
    soft constraint is imposed on both rollouts."""
    def objective_and_states(p, plan, par):
        x0 = p._guess(plan[None], par)[0]
        _, states, slacks = p.split(x0)
        value = float(p._objective(x0, par)) - p.penalty * float(np.sum(slacks**2))
        return value, states.T

    ens = planner(dwa_learning, ensemble=2)
    d = decision(ens)
    par = ens.parameters(d.next_pose, d.next_vel, d.attacker)
    plan = ens.initial_plan(d)
    value, states = objective_and_states(ens, plan, par)
    singles = [planner(dwa_learning, compression_seed=m) for m in (0, 1)]
    results = [objective_and_states(p, plan, par) for p in singles]
    assert value == pytest.approx(np.mean([r[0] for r in results]), rel=1e-12)
    for m, (_, single_states) in enumerate(results):
        np.testing.assert_allclose(states[:, 6 * m: 6 * m + 6], single_states, rtol=0,
                                   atol=1e-12)
    assert not np.allclose(results[0][1], results[1][1])  # two different surrogates
    assert ens._n_soft == 2 * singles[0]._n_soft


def test_ensemble_must_be_positive():
    with pytest.raises(InputError, match=r"--ensemble: must be an integer >= 1 \(got 0\)"):
        make_planner("mpc-p1", TRAP, ensemble=0)


def test_move_cost_adds_the_smoothed_norms_of_the_moves(dwa_learning):
    """mpc-p1's objective of one plan with move_weight w minus with 0 is w times the sum of
    sqrt(||u_j||^2 + (s mu T~)^2) / (mu T~) over the plan's moves u_j, summed here by hand from
    the attacker's position now."""
    w, smoothing = 0.05, 0.1
    values = {}
    for weight in (0.0, w):
        p = planner(dwa_learning, move_weight=weight, move_smoothing=smoothing)
        d = decision(p)
        par = p.parameters(d.next_pose, d.next_vel, d.attacker)
        plan = p.initial_plan(d)
        values[weight] = float(p._objective(p._guess(plan[None], par)[0], par))
    moves = np.diff(np.column_stack([d.attacker, plan]), axis=1)
    eps = smoothing * p.reach
    by_hand = w * np.sum(np.sqrt(np.sum(moves**2, axis=0) + eps**2)) / p.reach
    assert by_hand > 2 * w * smoothing * p.horizon  # the moves count, not just the smoothing
    assert values[w] - values[0.0] == pytest.approx(by_hand, rel=1e-9)


def test_solver_and_hessian_are_checked():
    solvers = r"^--solver: must be one of fatrop, ipopt, sqp \(got 'x'\)"
    with pytest.raises(InputError, match=solvers):
        make_planner("mpc-p1", TRAP, solver="x")
    hessian = r"^--hessian: must be exact with solver fatrop \(got 'limited-memory'\)"
    with pytest.raises(InputError, match=hessian):
        make_planner("mpc-p2", TRAP, hessian="limited-memory")
    make_planner("mpc-p1", TRAP, solver="ipopt", hessian="limited-memory")  # IPOPT has one


def test_mpc_p2_rejects_negative_weights():
    with pytest.raises(InputError, match=r"^--idle_tolerance: must be in \[0, 1\], a share of mu "
                                         r"T~ \(got 1.5\)"):
        make_planner("mpc-p2", TRAP, idle_tolerance=1.5)
    with pytest.raises(InputError, match=r"--path_weight: must be >= 0 \(got -1.0\)"):
        make_planner("mpc-p2", TRAP, path_weight=-1.0)
    with pytest.raises(InputError, match=r"--move_weight: must be >= 0 \(got -0.1\)"):
        make_planner("mpc-p1", TRAP, move_weight=-0.1)
    with pytest.raises(InputError, match=r"--move_smoothing: must be > 0 \(got 0\)"):
        make_planner("mpc-p2", TRAP, move_smoothing=0)


def test_mpc_p2_short_planned_moves_are_executed_as_exactly_zero(dwa_learning):
    """A planned first move shorter than idle_tolerance * mu T~ is an idle step (zero velocity,
    counted); one just longer is executed as planned."""
    p = planner(dwa_learning, "mpc-p2", idle_tolerance=0.5)
    d = decision(p)
    plan = np.tile(d.attacker[:, None], (1, p.horizon))
    for share, idle in ((0.499, True), (0.501, False)):
        plan[:, 0] = d.attacker + share * p.reach * np.array([0.6, 0.8])
        before = p.idle_decisions
        u = p.execute(d, plan)
        if idle:
            assert np.array_equal(u, np.zeros(2)) and p.idle_decisions == before + 1
        else:
            np.testing.assert_allclose(u * p.period, plan[:, 0] - d.attacker, rtol=1e-12)
            assert p.idle_decisions == before
