"""Episodic refinement (``mpcattack.refinement``, ``mpcattack refine``): the episode samples are
built exactly as J is, the refit is on J plus them with the inferred D^, alpha^, p^_g kept, an
interrupted refinement resumes from its checkpoint, and bad input is one line."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_checks import check_error, check_provenance

import mpcattack.refinement as refinement
from mpcattack.cli import main
from mpcattack.errors import InputError
from mpcattack.experiment import excitation_path
from mpcattack.learning.dataset import episode_samples
from mpcattack.model.avoidance import AvoidanceModel
from mpcattack.refinement import refine, refit
from mpcattack.scenarios import load_scenario
from mpcattack.victims import make_victim

TRAP = (-10.0, 15.0)
GRID = {"C": [10.0], "epsilon": [0.05], "gamma": [0.03]}  # one point: the refits stay quick
GRID_POINT = {k: v[0] for k, v in GRID.items()}
# the episode to TRAP escapes (outcome max_steps): cut at 60 s instead of paper-sim's 300 s, it
# is the same run's first 600 steps, still a failed episode with about 450 samples, well over
# the episode budget of 100 that is kept
EPISODE_STEPS = "timing.max_steps=600"


def _episode_samples_of(result):
    m = result.model
    return episode_samples(result.trajectory, load_scenario("paper-sim"), m.kinematics,
                           m.detection_radius, m.detection_angle, m.goal)


def test_episode_samples_of_the_excitation_run_hold_J(dwa_learning):
    """J's samples are the excitation run's samples at Algorithm 1's logged instants, so
    ``episode_samples`` of that run (every instant) must contain each of them; and every
    sample it returns lies in the learned sector (eq. 25)."""
    qi, qo = _episode_samples_of(dwa_learning)
    data, m = dwa_learning.dataset, dwa_learning.model
    assert len(qi) > len(data.q_in)
    for row_in, row_out in zip(data.q_in, data.q_out, strict=True):
        match = np.flatnonzero(np.all(np.isclose(qi, row_in, rtol=0, atol=1e-12), axis=1))
        assert len(match) == 1
        assert np.allclose(qo[match[0]], row_out, rtol=0, atol=1e-12)
    lo, hi = m.detection_angle
    assert np.all(qi[:, 4] <= m.detection_radius)
    assert np.all((qi[:, 5] >= lo) & (qi[:, 5] <= hi))
    # Q_out: the distance travelled over one period is at most v_max T~ (plus smoothing slack)
    assert np.all(qo[:, 0] >= 0) and np.all(qo[:, 0] <= 0.6 * 0.1 * 1.5)


@pytest.mark.slow
def test_refine_refits_on_J_plus_the_episode_and_resumes(dwa_learning, tmp_path, monkeypatch):
    """The episode is cut at 600 steps (``EPISODE_STEPS``): what is checked (samples built and
    kept, the refit on J plus them, the resume) does not depend on how long it ran."""
    sc, data, base = (load_scenario("paper-sim", [EPISODE_STEPS]), dwa_learning.dataset,
                      dwa_learning.model)
    ckpt = tmp_path / "episodes.npz"
    args = (base, data.q_in, data.q_out, sc, make_victim("dwa"), "sampling-shortest", [TRAP])
    first = refine(*args, episodes=1, rounds=1, seed=1000, progress=False, checkpoint=ckpt,
                   param_grid=GRID)
    (episode,) = first.episodes
    (rnd,) = first.rounds
    assert episode["seed"] == 1000 and episode["trap"] == list(TRAP) and episode["samples"] > 0
    keep = refinement.thin(episode["samples"], refinement.EPISODE_BUDGET)
    assert episode["kept"] == len(keep) == min(episode["samples"], refinement.EPISODE_BUDGET)
    assert rnd["n_samples"] == len(data.q_in) + episode["kept"]
    assert 0 < episode["delta_theta_rmse"] < 0.1  # rad per period; |delta_theta| <= 0.1 here
    m = first.model
    assert (m.detection_radius, m.detection_angle, m.goal) == (
        base.detection_radius, base.detection_angle, base.goal)
    # the refit is exactly a fit on J plus the episode's samples, thinned to the budget
    with np.load(ckpt) as saved:
        qi = saved["r0-sampling-shortest-t-10_15-e0/q_in"]
        qo = saved["r0-sampling-shortest-t-10_15-e0/q_out"]
    assert len(qi) == episode["samples"]  # the checkpoint keeps every sample
    again = refit(base, np.vstack([data.q_in, qi[keep]]), np.vstack([data.q_out, qo[keep]]), {},
                  GRID)
    assert again.hyperparameters_ == [GRID_POINT, GRID_POINT]
    probe = np.vstack([data.q_in[:20], qi[:20]])
    assert np.array_equal(again.predict(probe), m.predict(probe))

    def no_runs(*a, **k):
        raise AssertionError("the checkpoint should have been resumed")

    monkeypatch.setattr(refinement, "run_attack", no_runs)
    resumed = refine(*args, episodes=1, rounds=1, seed=1000, progress=False, checkpoint=ckpt,
                     param_grid=GRID)
    assert resumed.episodes == first.episodes
    assert np.array_equal(resumed.model.predict(probe), m.predict(probe))
    with pytest.raises(AssertionError, match="resumed"):  # another seed is another refinement
        refine(*args, episodes=1, rounds=1, seed=1001, progress=False, checkpoint=ckpt,
               param_grid=GRID)


@pytest.fixture(scope="module")
def learned_files(dwa_learning, tmp_path_factory):
    """The session's model and its excitation record, as ``mpcattack learn`` writes them."""
    folder = tmp_path_factory.mktemp("refine")
    path = dwa_learning.model.save(folder / "sim-dwa.npz")
    dwa_learning.trajectory.save(excitation_path(path))
    return path


@pytest.mark.parametrize(("extra", "expected"), [
    (["--episodes", "0"], ["--episodes", ">= 1"]),
    (["--rounds", "-1"], ["--rounds", ">= 1"]),
    (["--traps", "1,2,3"], ["--traps", "X,Y"]),
    (["--lead", "-2"], ["--lead", ">= 0"]),
    (["--traps", "5,12 1000,1000"], ["--traps: the attack cannot converge on (1000, 1000)"]),
    (["--out", "/dev/null/r.npz"],
     ["--out: cannot make /dev/null/r.npz: /dev/null is a file, not a folder"]),
])
def test_refine_bad_input_is_one_line(learned_files, tmp_path, capsys, monkeypatch, extra,
                                     expected):
    def no_work(*args, **kwargs):
        raise AssertionError("refinement started before the input was checked")

    monkeypatch.setattr(refinement, "refine", no_work)
    code = main(["refine", "paper-sim", "--model", str(learned_files), "--planner", "simple",
                 "--out", str(tmp_path / "r.npz"), *extra])
    captured = capsys.readouterr()
    check_error(code, captured.out, captured.err, expected)
    assert not (tmp_path / "r.npz").exists()


def test_refine_needs_the_excitation_record(dwa_learning, tmp_path, capsys):
    lone = dwa_learning.model.save(tmp_path / "lone.npz")
    code = main(["refine", "paper-sim", "--model", str(lone), "--planner", "simple",
                 "--out", str(tmp_path / "r.npz")])
    captured = capsys.readouterr()
    check_error(code, captured.out, captured.err, ["--model", "lone-excitation.npz"])


@pytest.mark.slow
def test_refine_cli_writes_a_model_the_attack_reads(learned_files, dwa_learning, tmp_path,
                                                    capsys, monkeypatch):
    """The episode is cut at 600 steps (``--set`` ``EPISODE_STEPS``): what is checked (the
    refined file, its record, the attack reading it) does not depend on how long it ran."""
    monkeypatch.setattr("mpcattack.model.avoidance.DEFAULT_GRID", GRID)
    out = tmp_path / "refined.npz"
    code = main(["refine", "paper-sim", "--set", EPISODE_STEPS, "--model", str(learned_files),
                 "--planner", "sampling-shortest", "--traps", "-10,15", "--episodes", "1",
                 "--json", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    result = json.loads(captured.out)
    check_provenance(result["provenance"])
    assert result["base_samples"] == len(dwa_learning.dataset.q_in)
    (rnd,) = result["rounds"]
    assert rnd["n_samples"] == result["base_samples"] + result["episodes"][0]["kept"]
    assert (tmp_path / "refined-episodes.npz").is_file()
    refined = AvoidanceModel.load(out)
    assert refined.hyperparameters_ == [GRID_POINT, GRID_POINT]
    assert refined.info["refined"]["round"] == 1 and refined.info["refined"]["episodes"] == 1
    code = main(["attack", "paper-sim", "--planner", "simple", "--model", str(out),
                 "--trap", "-10,15", "--json", "--out", str(tmp_path / "run")])
    assert code == 0, capsys.readouterr().err


def test_parallel_grid_search_is_the_same_fit(dwa_learning):
    data, base = dwa_learning.dataset, dwa_learning.model
    grid = {"C": [3.0, 30.0], "epsilon": [0.05], "gamma": [0.01, 0.1]}
    one = refit(base, data.q_in, data.q_out, {}, grid)
    two = refit(base, data.q_in, data.q_out, {}, grid, n_jobs=2)
    assert one.hyperparameters_ == two.hyperparameters_
    assert np.array_equal(one.predict(data.q_in), two.predict(data.q_in))


def test_plain_output_prints_records_one_per_line(capsys):
    from mpcattack.cli import _print

    _print({"planner": "mpc-p1", "episodes": [{"round": 0, "path_ratio": 1.331381},
                                              {"round": 1, "path_ratio": 2.0}]}, False)
    assert capsys.readouterr().out == ("planner   mpc-p1\nepisodes\n  round 0, path_ratio 1.331\n"
                                       "  round 1, path_ratio 2\n")


def test_thin_keeps_evenly_spaced_samples_with_both_ends():
    np.testing.assert_array_equal(refinement.thin(10, 4), [0, 3, 6, 9])
    np.testing.assert_array_equal(refinement.thin(2044, 3), [0, 1022, 2043])
    np.testing.assert_array_equal(refinement.thin(5, 10), np.arange(5))  # under budget: all
    assert len(refinement.thin(2044, 400)) == 400
    assert np.all(np.diff(refinement.thin(2044, 400)) >= 5)  # 2043 / 399 = 5.12 apart


def test_the_refit_set_is_bounded_whatever_an_episode_yields(dwa_learning, monkeypatch):
    """An escaped victim's episode yields thousands of samples; the refit sees at most the
    episode budget of each, and at most the sample budget in all (J whole, then the
    episodes' share thinned evenly)."""
    data, base = dwa_learning.dataset, dwa_learning.model
    sizes = iter([30, 2044, 500])  # a short episode, an escape, a long one
    rng = np.random.default_rng(0)
    made = []

    class Episode:
        trajectory = None
        metrics = {"success": False, "path_ratio": 1.0, "outcome": "goal"}

    def fake_samples(*args):
        n = next(sizes)
        rows = rng.integers(0, len(data.q_in), n)  # real samples, in a known order
        made.append(rows)
        return data.q_in[rows], data.q_out[rows]

    fitted = {}

    def spy_refit(model, q_in, q_out, info, param_grid=None, n_jobs=None, verbose=False):
        fitted["q_in"], fitted["q_out"] = q_in, q_out
        return base

    monkeypatch.setattr(refinement, "run_attack", lambda *a, **k: Episode())
    monkeypatch.setattr(refinement, "episode_samples", fake_samples)
    monkeypatch.setattr(refinement, "refit", spy_refit)
    j = len(data.q_in)
    result = refine(base, data.q_in, data.q_out, load_scenario("paper-sim"), make_victim("dwa"),
                    "simple", [TRAP], episodes=3, progress=False, episode_budget=200,
                    sample_budget=j + 300)
    assert [e["samples"] for e in result.episodes] == [30, 2044, 500]
    assert [e["kept"] for e in result.episodes] == [30, 200, 200]
    (rnd,) = result.rounds
    assert rnd["n_samples"] == j + 300 and rnd["episode_samples"] == 300
    # exactly J, then every kept sample of the pooled episodes thinned to 300, in order
    pool = np.concatenate([r[refinement.thin(len(r), 200)] for r in made])
    expected = np.concatenate([np.arange(j), pool[refinement.thin(len(pool), 300)]])
    np.testing.assert_array_equal(fitted["q_in"], data.q_in[expected])
    np.testing.assert_array_equal(fitted["q_out"], data.q_out[expected])


def test_several_planners_each_run_their_episodes_on_every_trap(dwa_learning, monkeypatch):
    """``planner`` as a list: per round, every trap gets ``episodes`` episodes by each planner
    (same seeds for each), each row names its planner, and the one refit pools them all."""
    data, base = dwa_learning.dataset, dwa_learning.model
    calls = []

    class Episode:
        trajectory = None
        metrics = {"success": True, "path_ratio": 1.1, "outcome": "trap"}

    def fake_attack(scenario, victim, planner, knowledge, trap, seed, options):
        calls.append((planner, tuple(trap), seed))
        return Episode()

    sizes = iter(range(5, 50, 5))

    def fake_samples(*args):
        n = next(sizes)
        return data.q_in[:n], data.q_out[:n]

    fitted = []
    monkeypatch.setattr(refinement, "run_attack", fake_attack)
    monkeypatch.setattr(refinement, "episode_samples", fake_samples)
    monkeypatch.setattr(refinement, "refit",
                        lambda model, q_in, q_out, info, *a, **k: fitted.append(
                            (len(q_in), info["refined"]["planner"])) or base)
    traps = [(5.0, 12.0), TRAP]
    result = refine(base, data.q_in, data.q_out, load_scenario("paper-sim"), make_victim("dwa"),
                    ["simple", "mpc-p1"], traps, episodes=2, seed=7, progress=False,
                    sample_budget=len(data.q_in) + 1000)
    assert calls == [(p, t, s) for t in traps for p in ("simple", "mpc-p1") for s in (7, 8)]
    assert [e["planner"] for e in result.episodes] == [c[0] for c in calls]
    assert [e["samples"] for e in result.episodes] == list(range(5, 45, 5))
    assert fitted == [(len(data.q_in) + sum(range(5, 45, 5)), ["simple", "mpc-p1"])]


def test_refine_cli_checks_the_options_on_every_planner(learned_files, tmp_path, capsys,
                                                        monkeypatch):
    """``idle_tolerance`` is an option of mpc-p2, not of mpc-p1: refused before any work."""
    monkeypatch.setattr(refinement, "refine", lambda *a, **k: pytest.fail("work started"))
    code = main(["refine", "paper-sim", "--model", str(learned_files), "--planner", "mpc-p2",
                 "mpc-p1", "--planner-option", "idle_tolerance=0.5",
                 "--out", str(tmp_path / "r.npz")])
    captured = capsys.readouterr()
    check_error(code, captured.out, captured.err, ["--planner-option", "idle_tolerance"])


def test_refine_budgets_below_J_are_refused(dwa_learning):
    data, base = dwa_learning.dataset, dwa_learning.model
    with pytest.raises(InputError, match="sample-budget"):
        refine(base, data.q_in, data.q_out, load_scenario("paper-sim"), make_victim("dwa"),
               "simple", [TRAP], sample_budget=len(data.q_in), progress=False)
