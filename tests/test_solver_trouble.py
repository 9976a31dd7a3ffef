"""Solver trouble: the MPC planners' time limit and iteration cap, the fallback chain, and NaN
or inf in a prediction, a start guess or a solver result: counted, answered with a fallback
move, and never sent to the world."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from mpcattack.errors import InputError
from mpcattack.experiment import knowledge_from, run_attack
from mpcattack.model.prediction import Predictor
from mpcattack.planners import make_planner
from mpcattack.planners.attack import Decision
from mpcattack.planners.mpc import MPCSettings, RecedingHorizon
from mpcattack.planners.simple import SimpleAttack
from mpcattack.scenarios import load_scenario, sensing
from mpcattack.tracking import VictimEstimate
from mpcattack.victims import make_victim
from mpcattack.world.simulator import Simulator

pytestmark = pytest.mark.slow
SC = sensing(load_scenario("paper-sim"), "unicycle")
TRAP = (5.0, 12.0)


class SpySolver:
    """Stands in for a planner's nlpsol: calls it, records each solve's return status (read
    from the solver itself, apart from the planner's own counting) and replaces the result's
    x by NaN on the solves ``poison`` picks (by solve index)."""

    def __init__(self, solver, poison=lambda i: False):
        self.solver, self.poison = solver, poison
        self.status: list[str] = []
        self.poisoned = 0

    def __call__(self, **kwargs):
        sol = dict(self.solver(**kwargs))
        self.status.append(str(self.solver.stats()["return_status"]))
        if self.poison(len(self.status) - 1):
            self.poisoned += 1
            sol["x"] = sol["x"] * np.nan
        return sol

    def stats(self):
        return self.solver.stats()


@pytest.fixture
def spy(monkeypatch):
    """The SpySolver of every MPC planner built while the test runs (``spies``), poisoning
    the solves ``spy.poison`` picks."""
    spies: list[SpySolver] = []
    build = RecedingHorizon._build

    def spied(self):
        build(self)
        self._solver = SpySolver(self._solver, spied.poison)
        spies.append(self._solver)

    spied.poison = lambda i: False
    spied.spies = spies
    monkeypatch.setattr(RecedingHorizon, "_build", spied)
    return spied


def attack(dwa_learning, **options):
    options.setdefault("codegen", False)
    return run_attack(SC, make_victim("dwa"), "mpc-p1", knowledge_from(dwa_learning.model),
                      TRAP, seed=0, planner_options=options)


def assert_finite_run(result):
    traj = result.trajectory
    assert traj.meta["outcome"] in ("trap", "goal", "max_steps")
    assert np.all(np.isfinite(traj.attacker_velocity))
    assert np.all(np.isfinite(traj.attacker_position))


def test_time_limit_always_hit_completes_and_counts_every_timeout(dwa_learning, spy):
    """IPOPT with 0.001 ms per solve: every solve stops at the limit; the run ends with every
    move finite, and ``solver_timeouts`` equals the solves IPOPT reports as timed out."""
    result = attack(dwa_learning, solver="ipopt", max_solve_ms=0.001)
    (solver,) = spy.spies
    timed_out = solver.status.count("Maximum_WallTime_Exceeded")
    assert timed_out == len(solver.status) > 20
    m = result.metrics
    assert m["solver_timeouts"] == timed_out and m["solver_iteration_caps"] == 0
    assert sum(m["fallback_moves"].values()) == m["solver_failures"]
    assert m["nonfinite_evaluations"] == 0
    assert_finite_run(result)


def test_iteration_cap_always_hit_completes_and_counts_every_cap(dwa_learning, spy):
    """FATROP with one iteration per solve: every solve stops at the cap (FATROP's return
    flag 1); a stopped iterate that breaks the hard constraints is a failure answered by the
    fallback chain, each move counted by kind."""
    result = attack(dwa_learning, max_iter=1)
    (solver,) = spy.spies
    assert Counter(solver.status) == {"1": len(solver.status)}
    m = result.metrics
    assert m["solver_iteration_caps"] == len(solver.status) and m["solver_timeouts"] == 0
    assert sum(m["fallback_moves"].values()) == m["solver_failures"] > 0
    assert_finite_run(result)


def test_nan_solver_results_fall_back_and_are_counted(dwa_learning, spy):
    """Every third solve returns x = NaN: each is counted as a non-finite evaluation and a
    failed solve and answered with a fallback move."""
    spy.poison = lambda i: i % 3 == 1
    result = attack(dwa_learning)
    (solver,) = spy.spies
    m = result.metrics
    assert solver.poisoned > 10
    assert m["nonfinite_evaluations"] == solver.poisoned
    assert m["solver_failures"] >= solver.poisoned
    assert sum(m["fallback_moves"].values()) == m["solver_failures"]
    assert m["fallback_moves"]["shifted"] > 0
    assert_finite_run(result)


def test_nan_predictions_fall_back_and_are_counted(dwa_learning, monkeypatch):
    """The surrogate's one-step prediction of the victim (one attacker position) returns NaN
    on every fifth call: each such call counts once in ``nonfinite_evaluations`` and is
    answered with the fallback move (the shifted plan, or standing still), never a NaN move."""
    step, calls = Predictor.step, Counter()

    def flaky(self, pose, vel, p_a):
        poses, vels = step(self, pose, vel, p_a)
        if np.atleast_2d(p_a).shape[0] == 1:
            calls["single"] += 1
            if calls["single"] % 5 == 0:
                calls["nan"] += 1
                return poses * np.nan, vels
        return poses, vels

    monkeypatch.setattr(Predictor, "step", flaky)
    result = attack(dwa_learning)
    m = result.metrics
    assert calls["nan"] > 10
    assert m["nonfinite_evaluations"] == calls["nan"]
    assert sum(m["fallback_moves"].values()) == calls["nan"] + m["solver_failures"]
    assert_finite_run(result)


def planner(dwa_learning, **options):
    p = make_planner("mpc-p1", TRAP, seed=0, codegen=False, **options)
    p.reset(SC, knowledge_from(dwa_learning.model))
    return p


def follow(p, n):
    """n decisions of a victim from the entry point heading along T_g, the attacker making
    each move and the victim moving as predicted; (decision, move, plan after it) each."""
    pose, vel = np.array([8.5, 8.5, np.pi / 4]), np.array([0.6, 0.0, 0.0])
    attacker = pose[:2] + np.array([1.1, 0.3])
    out = []
    for k in range(n):
        nxt, nvel = p.predictor.step(pose, vel, attacker)
        d = Decision(k, VictimEstimate(pose, vel), nxt[0], nvel[0], attacker)
        u = p.attack_move(d)
        out.append((d, u, None if p._plan is None else p._plan.copy()))
        attacker = attacker + u * SC.timing.sensor_period
        pose, vel = nxt[0], nvel[0]
    return out


def test_fallback_chain_shifts_the_plan_while_it_lasts_then_samples(dwa_learning, spy):
    """After one solved plan of N = 4 instants, every solve fails: the attacker follows that
    plan's three remaining moves, then takes Algorithm 2's sampled move."""
    spy.poison = lambda i: i >= 1
    p = planner(dwa_learning, horizon=4)
    steps = follow(p, 5)
    plan = steps[0][2]
    for k, (d, u, _) in enumerate(steps[1:4], start=1):  # the k-th planned position
        np.testing.assert_allclose(d.attacker + u * SC.timing.sensor_period, plan[:, k])
    assert p.fallback_moves == {"shifted": 3, "sampled": 1, "hold": 0}
    assert p.solver_failures == 4 and p.nonfinite_evaluations == 4
    assert p.stats().fallback_moves == p.fallback_moves


def test_start_guesses_all_nan_skip_the_solve(dwa_learning, spy):
    """Start guesses that all evaluate to NaN are counted once and answered by the fallback
    move, without a solve."""
    p = planner(dwa_learning)
    guess = p._guess
    p._guess = lambda plans, par: guess(plans, par) * np.nan
    ((_, u, _),) = follow(p, 1)
    assert np.all(np.isfinite(u)) and spy.spies[0].status == []
    assert p.nonfinite_evaluations == 1 and p.fallback_moves["sampled"] == 1


def test_a_non_finite_move_never_reaches_the_world(dwa_learning):
    """An attack move of NaN is replaced by standing still and counted: the closed loop runs
    on (the world itself refuses a non-finite move)."""

    class NaNAttack(SimpleAttack):
        calls = 0

        def attack_move(self, d):
            NaNAttack.calls += 1
            return np.full(2, np.nan)

    agent = NaNAttack(TRAP)
    traj = Simulator(SC, make_victim("dwa"), agent, knowledge_from(dwa_learning.model),
                     seed=0, trap=np.array(TRAP)).run(200)
    assert NaNAttack.calls > 0
    assert agent.nonfinite_evaluations == NaNAttack.calls == agent.fallback_moves["hold"]
    assert np.all(np.isfinite(traj.attacker_velocity))


def test_time_limit_is_checked():
    assert MPCSettings(solver="ipopt", max_solve_ms=5).max_solve_ms == 5
    for bad in (0, -1.0, float("nan"), "fast", True):
        with pytest.raises(ValueError, match="max_solve_ms: must be a time > 0"):
            MPCSettings(solver="ipopt", max_solve_ms=bad)
    with pytest.raises(InputError, match="--max_solve_ms: needs solver ipopt; fatrop takes no"):
        make_planner("mpc-p1", TRAP, max_solve_ms=10.0)
