"""The diagnostic studies' helpers on hand-built inputs: the attack trace's geometry, the
learning-data summary's persistence and band counts, and the planner comparison's options
and scenario overrides."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_checks import check_provenance

from mpcattack.errors import InputError
from mpcattack.study import compare as compare_study
from mpcattack.study import excitation_data as data_study
from mpcattack.study import trace as trace_study
from mpcattack.study import tracker_error as tracker_study
from mpcattack.world.trajectory import Trajectory


def _run(poses, attacker) -> Trajectory:
    poses, attacker = np.asarray(poses, dtype=float), np.asarray(attacker, dtype=float)
    k = len(poses) - 1
    return Trajectory(
        time=np.arange(k + 1) * 0.1, victim_pose=poses, victim_control=np.zeros((k, 2)),
        attacker_position=attacker, attacker_velocity=np.zeros((k, 2)),
        attacker_active=np.zeros(k, dtype=bool), observation_step=np.zeros(0, dtype=np.int64),
        observation=np.zeros((0, 2)), trial=np.zeros(k + 1, dtype=np.int64),
    )


def test_trace_rows_are_the_hand_geometry():
    """Row 1: victim at the origin heading +y (90 deg), at heading 0 one 0.1 s step later
    (turn rate -pi/2 / 0.1 rad/s); attacker at (1, 1): sqrt(2) away, 45 deg to its right;
    trap (-2, 0): 90 deg to its left; goal (0, -3): straight behind. Row 2: victim at (1, 0)
    heading 0; attacker (1, -2): 2 away, 90 deg right; trap behind (180 deg); goal at
    (-1, -3) relative: atan2(-3, -1) = -108.43 deg."""
    traj = _run([(0, 0, np.pi / 2), (1, 0, 0.0), (1, 0, 0.0)], [(1, 1), (1, -2), (1, -2)])
    rows = trace_study.trace(traj, trap=(-2.0, 0.0), goal=(0.0, -3.0), dt=0.1, steps=[0, 1])
    assert rows.column("step").tolist() == [0, 1]
    np.testing.assert_allclose(rows.column("heading_deg"), [90.0, 0.0])
    np.testing.assert_allclose(rows.column("turn_rate"), [-np.pi / 2 / 0.1, 0.0])
    np.testing.assert_allclose(rows.column("attacker_distance"), [np.sqrt(2), 2.0])
    np.testing.assert_allclose(rows.column("attacker_bearing_deg"), [-45.0, -90.0])
    np.testing.assert_allclose(rows.column("trap_deg"), [90.0, 180.0])
    np.testing.assert_allclose(np.abs(rows.column("goal_deg")[0]), 180.0)
    np.testing.assert_allclose(rows.column("goal_deg")[1], np.degrees(np.arctan2(-3, -1)))


def test_trace_rejects_steps_outside_the_run():
    traj = _run([(0, 0, 0.0), (1, 0, 0.0)], [(2, 0), (2, 0)])
    with pytest.raises(InputError, match="steps: must lie in 0..0"):
        trace_study.trace(traj, (0, 0), (1, 1), 0.1, [1])


def test_persistence_of_a_pure_turn_rate_hold_and_of_a_known_residual():
    rng = np.random.default_rng(3)
    q = np.zeros((50, 6))
    q[:, 2] = rng.uniform(-1, 1, 50)  # v2, rad/s
    held = np.column_stack([np.zeros(50), 0.1 * q[:, 2]])
    s = data_study.persistence(q, held, period=0.1)
    assert s["correlation"] == pytest.approx(1.0)
    assert s["residual_std"] == pytest.approx(0.0, abs=1e-15)
    kick = rng.normal(0.0, 0.01, 50)
    s = data_study.persistence(q, held + np.column_stack([np.zeros(50), kick]), period=0.1)
    assert s["residual_std"] == pytest.approx(kick.std(), rel=1e-12)
    assert s["residual_max"] == pytest.approx(np.abs(kick).max(), rel=1e-12)
    assert s["delta_theta_std"] == pytest.approx((0.1 * q[:, 2] + kick).std(), rel=1e-12)


@pytest.mark.slow
def test_noise_split_pairs_inputs_and_labels_as_named():
    """A victim that turns away from the attacker's side (delta_theta = -0.05 sin(bearing));
    the 'estimated' labels have every sign flipped and the 'estimated' inputs are the true ones.
    Fitted on the flipped labels f^ predicts the opposite sign (MDA near 0) whichever inputs it
    has; on the true labels it predicts the right one (MDA near 1)."""
    from mpcattack.learning.dataset import Dataset

    rng = np.random.default_rng(5)
    n = 60
    q = np.column_stack([rng.uniform(-0.5, 0.5, n), np.full(n, 1.0), np.zeros(n), np.zeros(n),
                         rng.uniform(0.5, 2.0, n), rng.uniform(-2.5, 2.5, n)])
    true = np.column_stack([np.full(n, 0.1), -0.05 * np.sin(q[:, 5])])
    flipped = true * [1.0, -1.0]
    data = Dataset(q_in=q, q_out=flipped, q_in_true=q.copy(), q_out_true=true,
                   heading=np.zeros(n), heading_true=np.zeros(n),
                   displacement_true=np.zeros((n, 2)), rows=np.arange(n),
                   detection_radius=2.0, detection_angle=(-np.pi, np.pi),
                   goal=np.zeros(2), goal_covariance=np.eye(2), n_tracks=2)
    split = data_study.noise_split(data, folds=3)
    for x in ("estimated", "true"):
        assert split[(x, "estimated")] < 0.1
        assert split[(x, "true")] > 0.9


def test_band_counts_by_hand():
    """Bands [-30, -15), [-15, 0), [0, 15), [15, 30]: -20 in the first, -15 in the second,
    0 and 14.9 in the third, 29.9 and 30 in the last (numpy closes the last band), -40 in
    none."""
    got = data_study.counts([-20, -15.0, 0, 14.9, 29.9, 30, -40], [-30, -15, 0, 15, 30])
    assert got.tolist() == [1, 1, 2, 2]


def test_planner_options_are_common_or_scoped_to_one_planner():
    planners = ["sampling-shortest", "sampling-handsoff"]
    got = compare_study.options_by_planner(
        ["lead=3", "sampling-handsoff:idle_rule=alternate", "sampling-handsoff:lead=2"], planners)
    assert got == {"sampling-shortest": {"lead": 3},
                   "sampling-handsoff": {"lead": 2, "idle_rule": "alternate"}}
    assert compare_study.option_text(got) == (
        "; planner option idle_rule = 'alternate' (sampling-handsoff only)"
        "; planner option lead = 2 (sampling-handsoff only)"
        "; planner option lead = 3 (sampling-shortest only)")
    same = compare_study.options_by_planner(["lead=3"], planners)
    assert compare_study.option_text(same) == "; planner option lead = 3"
    assert compare_study.option_text({p: {} for p in planners}) == ""
    with pytest.raises(InputError, match="^--planner-option mpc-p1:lead: 'mpc-p1' is not one of"):
        compare_study.options_by_planner(["mpc-p1:lead=1"], planners)


def test_a_study_run_takes_the_set_overrides_and_records_them(dwa_learning, tmp_path):
    """``--set timing.max_steps=40``: 40 periods (4 s at 0.6 m/s) cannot bring the victim to its
    goal 17 m away, nor to the trap, so the run must end at the step limit, on step 40."""
    model = dwa_learning.model.save(tmp_path / "model.npz")
    out = tmp_path / "study"
    out.mkdir()
    args = ("paper-sim", "dwa", str(model), "sha", None, "simple", (5.0, 12.0), 0, out)
    got = compare_study.run_case(*args, overrides=("timing.max_steps=40",))
    assert "error" not in got and got["scenario_overrides"] == ["timing.max_steps=40"]
    assert got["outcome"] == "max_steps" and got["steps"] == 40
    check_provenance(got["provenance"])
    check_provenance(json.loads(next(out.glob("**/*.json")).read_text())["provenance"])
    full = compare_study.run_case(*args[:-1], tmp_path)  # no --set: the preset's 3000 steps
    assert full["scenario_overrides"] == [] and full["steps"] > 40



def _circle_run(speed: float, turn: float, n: int, dt: float = 0.1) -> Trajectory:
    """An exact unicycle on a circle (constant speed and turn rate), sensed without noise at
    every 0.1 s step."""
    t = np.arange(n + 1) * dt
    heading = np.pi / 4 + turn * t
    x = speed / turn * (np.sin(heading) - np.sin(np.pi / 4))
    y = -speed / turn * (np.cos(heading) - np.cos(np.pi / 4))
    control = np.tile([speed, turn], (n, 1))
    return Trajectory(
        time=t, victim_pose=np.column_stack([x, y, heading]), victim_control=control,
        attacker_position=np.zeros((n + 1, 2)), attacker_velocity=np.zeros((n, 2)),
        attacker_active=np.zeros(n, dtype=bool), observation_step=np.arange(n + 1),
        observation=np.column_stack([x, y]), trial=np.zeros(n + 1, dtype=np.int64),
    )


def test_tracker_error_vanishes_on_a_motion_the_filter_models_exactly():
    """A constant-turn unicycle sensed without noise: after the filter settles its heading and
    turn rate are the true ones, for any process noise; only the moving instants after the
    skip are scored."""
    from mpcattack.scenarios import load_scenario  # noqa: PLC0415

    sc = load_scenario("paper-sim")
    traj = _circle_run(speed=0.6, turn=0.4, n=300)
    for yaw in (3.0, 0.5):
        heading, turn, n = tracker_study.tracker_errors(traj, sc, yaw, 1.0, skip=100)
        assert n == 201
        assert heading < 1e-3 and turn < 1e-3


def test_tracker_error_needs_a_moving_victim():
    from mpcattack.scenarios import load_scenario  # noqa: PLC0415

    traj = _circle_run(speed=0.1, turn=0.4, n=50)  # below half of v_max = 0.6 throughout
    with pytest.raises(ValueError, match="moving"):
        tracker_study.tracker_errors(traj, load_scenario("paper-sim"), 1.0, 1.0)


def _study_run(seed: int, outcome: str, **metrics) -> dict:
    return {"planner": "mpc-p1", "trap": [5.0, 12.0], "seed": seed, "outcome": outcome,
            "success": outcome == "trap", **metrics}


def test_the_case_table_counts_failures_apart_and_takes_medians_over_successes():
    """Three runs reach the trap at path ratios 1.1, 1.2 and 1.9; two fail with no path ratio
    or horizon (null, as attack_metrics gives them) and end 3 and 7 m from the trap."""
    runs = [_study_run(0, "trap", path_ratio=1.1, horizon=90, distance_to_trap=0.2),
            _study_run(1, "trap", path_ratio=1.9, horizon=140, distance_to_trap=0.3),
            _study_run(2, "trap", path_ratio=1.2, horizon=100, distance_to_trap=0.1),
            _study_run(3, "goal", path_ratio=None, horizon=None, distance_to_trap=7.0),
            _study_run(4, "max_steps", path_ratio=None, horizon=None, distance_to_trap=3.0)]
    table = compare_study.case_table(runs, "paper-sim", "dwa", ["mpc-p1"], [(5.0, 12.0)])
    head, _, ok, failed = ([c.strip() for c in line.strip("|").split("|")]
                           for line in table.splitlines()[:4])
    ok, failed = dict(zip(head, ok, strict=True)), dict(zip(head, failed, strict=True))
    assert ok["case"] == "mpc-p1 (5,12), ours, successful runs" and ok["n"] == "3"
    assert ok["success"] == "3/5 (60%)" and ok["outcomes"] == "trap 3"
    assert ok["path_ratio"] == "1.2 (1.1-1.9)" and ok["horizon"] == "100 (90-140)"
    assert failed["case"] == "mpc-p1 (5,12), ours, failed runs" and failed["n"] == "2"
    assert failed["outcomes"] == "goal 1, max_steps 1"
    assert failed["path_ratio"] == failed["horizon"] == "—"
    assert failed["distance_to_trap"] == "5 (3-7)"
    lines = compare_study.failure_lines([3, 4], (("mpc-p1", {r["seed"]: r for r in runs}),))
    assert lines[1] == ("- mpc-p1 failed on 2/2 seeds (goal 1, max_steps 1): 3, 4; reentries —, "
                        "distance to trap 5 (3-7)")
