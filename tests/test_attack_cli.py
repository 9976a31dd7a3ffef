"""``mpcattack attack``: bad input is one stderr line and exit 2 (in process and in a real
subprocess); a good run prints the metrics as JSON and writes its trajectory and figure."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from cli_checks import check_error, check_provenance, run_cli, run_clis, tiny_model

from mpcattack.cli import _planner_options, build_parser, join_coordinates, main
from mpcattack.experiment import knowledge_from, parse_trap, run_attack
from mpcattack.metrics import attack_metrics
from mpcattack.model.avoidance import AvoidanceModel
from mpcattack.scenarios import load_scenario
from mpcattack.victims import make_victim
from mpcattack.world.trajectory import Trajectory

KEYS = {
    "success", "attack_start", "horizon", "path_length", "ideal_path", "path_ratio",
    "active_steps", "active_ratio", "attacker_travel", "min_distance", "eta_violations",
    "collisions", "plan_ms_median", "plan_ms_p95", "solver_failures", "planner", "victim", "trap",
    "seed", "provenance", "outcome", "distance_to_trap",
}


def _model_file(tmp_path: Path, **meta) -> Path:
    """A small fitted model (a quick stand-in: these runs stop before any planning)."""
    return tiny_model(**meta).save(tmp_path / "model.npz")


def _flip_byte(tmp_path: Path) -> Path:
    """A model file with one byte of array data flipped: the zip's CRC no longer matches."""
    path = _model_file(tmp_path)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    return path


def _truncate(tmp_path: Path) -> Path:
    path = _model_file(tmp_path)
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    return path


def _edit_array(tmp_path: Path) -> Path:
    """A valid zip whose coefficients were changed after saving: the checksum catches it."""
    path = _model_file(tmp_path)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["coef_0"] = arrays["coef_0"] + 1e-6
    with path.open("wb") as fh:
        np.savez(fh, **arrays)
    return path


def _bare_npy(tmp_path: Path) -> Path:
    path = tmp_path / "model.npz"
    with path.open("wb") as fh:
        np.save(fh, np.arange(3.0))
    return path


def _common(model: str | Path) -> list[str]:
    return ["paper-sim", "--planner", "simple", "--model", str(model)]


# name -> (arguments after "attack" given tmp_path, substrings the error line must contain)
BAD = {
    "unknown_planner": (
        lambda t: ["paper-sim", "--planner", "nope", "--model", "X"],
        ["--planner", "invalid choice", "nope", "sampling-shortest"],
    ),
    "no_model_no_learn": (
        lambda t: ["paper-sim", "--planner", "simple"],
        ["--model", "--learn"],
    ),
    "model_and_learn": (
        lambda t: [*_common("X"), "--learn"],
        ["--learn", "not allowed with", "--model"],
    ),
    "trap_is_goal": (
        lambda t: [*_common("X"), "--trap", "12,12"],
        ["--trap", "farther than 0.3", "victim.goal"],
    ),
    "trap_not_numbers": (
        lambda t: [*_common("X"), "--trap", "abc"],
        ["--trap", "two numbers", "abc"],
    ),
    "trap_three_numbers": (
        lambda t: [*_common("X"), "--trap", "1,2,3"],
        ["--trap", "two numbers", "1,2,3"],
    ),
    "trap_nan": (
        lambda t: [*_common("X"), "--trap", "nan,1"],
        ["--trap", "finite"],
    ),
    "trap_out_of_reach": (  # 1414 m away; 3000 steps of 0.1 s at 0.6 m/s drive 180 m
        lambda t: [*_common("X"), "--trap", "1000,1000"],
        ["--trap: the attack cannot converge on (1000, 1000), 1414 m from victim.start (0, 0)",
         "at most 180 m", "timing.max_steps 3000", "must lie within 180.3 m of victim.start"],
    ),
    "default_trap_out_of_reach": (  # 40 steps drive 2.4 m; the first trap is 13 m away
        lambda t: [*_common("X"), "--set", "timing.max_steps=40"],
        ["attack.traps[0]: the attack cannot converge on (5, 12)", "at most 2.4 m",
         "within 2.7 m of victim.start"],
    ),
    "negative_seed": (
        lambda t: [*_common("X"), "--seed", "-1"],
        ["--seed", ">= 0", "-1"],
    ),
    "missing_model_file": (
        lambda t: _common(t / "nowhere.npz"),
        ["model", "cannot read", "nowhere.npz"],
    ),
    "model_byte_flipped": (
        lambda t: _common(_flip_byte(t)),
        ["model", "cannot read", "model.npz"],
    ),
    "model_truncated": (
        lambda t: _common(_truncate(t)),
        ["model", "cannot read", "model.npz"],
    ),
    "model_array_edited": (
        lambda t: _common(_edit_array(t)),
        ["model", "checksum"],
    ),
    "model_is_bare_npy": (
        lambda t: _common(_bare_npy(t)),
        ["model", "cannot read"],
    ),
    "model_not_learned": (
        lambda t: _common(_model_file(t, goal=None, detection_radius=None)),
        ["model", "lacks goal, detection_radius"],
    ),
    "oracle_sibling_missing": (
        lambda t: [*_common(_model_file(t)), "--oracle"],
        ["--oracle", "model-oracle.npz"],
    ),
    "lead_negative": (
        lambda t: [*_common(_model_file(t)), "--lead", "-1"],
        ["--lead", "must be a finite number >= 0"],
    ),
    "codegen_for_a_sampling_planner": (
        lambda t: [*_common(_model_file(t)), "--no-codegen"],
        ["--codegen", "not an option of planner simple"],
    ),
    "planner_option_not_key_value": (
        lambda t: [*_common("X"), "--planner-option", "nokey"],
        ["--planner-option", "KEY=VALUE", "nokey"],
    ),
    "planner_option_unknown": (
        lambda t: [*_common("X"), "--planner-option", "foo=1"],
        ["--planner-option foo", "not an option of planner simple"],
    ),
    "planner_option_bad_value": (
        lambda t: ["paper-sim", "--planner", "sampling-handsoff", "--model", "X",
                   "--planner-option", "idle_rule=x"],
        ["--planner-option idle_rule", "must be one of algorithm3, alternate", "'x'"],
    ),
    "planner_option_and_its_flag": (
        lambda t: [*_common("X"), "--lead", "1", "--planner-option", "lead=2"],
        ["--planner-option lead", "also given as its own flag"],
    ),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_in_process(case, tmp_path, capsys):
    make_args, expected = BAD[case]
    code = main(["attack", *make_args(tmp_path), "--out", str(tmp_path / "out")])
    captured = capsys.readouterr()
    check_error(code, captured.out, captured.err, expected)
    assert not (tmp_path / "out").exists()  # nothing ran, nothing written


# a real process per case costs 1-3 s (numpy, scikit-learn, CasADi imports): one case per
# kind of check (argparse, option logic, trap validation, model file, oracle sibling)
SUBPROCESS = ("unknown_planner", "no_model_no_learn", "trap_is_goal", "trap_out_of_reach",
              "model_byte_flipped", "oracle_sibling_missing")


@pytest.fixture(scope="module")
def bad_input_processes(tmp_path_factory):
    """Each SUBPROCESS case as ``python -m mpcattack attack ...`` in a real process and a
    folder of its own, the processes side by side (``cli_checks.run_clis``): case -> (the
    finished process, its folder)."""
    folders = {case: tmp_path_factory.mktemp(case) for case in SUBPROCESS}
    calls = {case: (["attack", *BAD[case][0](folder), "--out", str(folder / "out")], folder)
             for case, folder in folders.items()}
    return {case: (proc, folders[case]) for case, proc in run_clis(calls).items()}


@pytest.mark.slow  # six interpreters started, about 2.5 s of CPU each
@pytest.mark.parametrize("case", SUBPROCESS)
def test_bad_input_subprocess(case, bad_input_processes):
    proc, folder = bad_input_processes[case]
    check_error(proc.returncode, proc.stdout, proc.stderr, BAD[case][1])
    assert not (folder / "out").exists()


def test_damaged_model_files_are_input_errors(tmp_path):
    """The library call behind the CLI lines above (a damaged zip used to escape as
    zipfile.BadZipFile, a bare .npy as TypeError)."""
    from mpcattack.errors import InputError

    for name, make in [("flip", _flip_byte), ("trunc", _truncate), ("npy", _bare_npy)]:
        folder = tmp_path / name
        folder.mkdir()
        with pytest.raises(InputError, match=r"^model: cannot read"):
            AvoidanceModel.load(make(folder))


# ---------------------------------------------------------------------------- negative traps


def test_negative_trap_parses():
    sc = load_scenario("paper-sim")
    for argv in (["attack", "paper-sim", "--planner", "simple", "--trap", "-10,15", "--seed", "1"],
                 ["attack", "paper-sim", "--trap", "-10,15", "--planner", "simple"],
                 ["attack", "paper-sim", "--planner", "simple", "--trap=-10,15"]):
        args = build_parser().parse_args(join_coordinates(argv))
        assert args.trap == "-10,15" and args.planner == "simple"
        assert parse_trap(args.trap, sc) == (-10.0, 15.0)
    assert parse_trap("-0.5,-2e1", sc) == (-0.5, -20.0)
    assert parse_trap(None, sc) == (5.0, 12.0)  # the scenario's first trap


def test_negative_trap_passes_trap_validation(capsys):
    """With a negative trap and no model, the error is the missing model: the trap parsed."""
    code = main(["attack", "paper-sim", "--planner", "simple", "--trap", "-10,15"])
    check_error(code, *capsys.readouterr(), ["--model"])


def test_negative_trap_passes_trap_validation_subprocess(tmp_path):
    proc = run_cli(["attack", "paper-sim", "--planner", "simple", "--trap", "-10,15"], tmp_path)
    check_error(proc.returncode, proc.stdout, proc.stderr, ["--model"])


# ---------------------------------------------------------------------------- good runs


@pytest.fixture(scope="module")
def model_file(dwa_learning, tmp_path_factory):
    """The session's learned model and its oracle sibling, as ``mpcattack learn`` writes them."""
    folder = tmp_path_factory.mktemp("model")
    path = dwa_learning.model.save(folder / "sim-dwa.npz")
    dwa_learning.oracle_model.save(folder / "sim-dwa-oracle.npz")
    return path


def _check_outputs(result: dict, out: Path, scenario) -> Trajectory:
    missing = KEYS - set(result)
    assert not missing, missing
    traj_path, png = out / "trajectory.npz", out / "attack.png"
    assert Path(result["trajectory"]) == traj_path and Path(result["figure"]) == png
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    saved = json.loads((out / "metrics.json").read_text())
    assert saved.keys() == result.keys()
    check_provenance(saved["provenance"])
    traj = Trajectory.load(traj_path)
    assert result["steps"] == traj.steps
    # a run that failed has no horizon (nor path or active ratio), only how it ended
    assert result["horizon"] == (traj.steps - result["attack_start"] if result["success"]
                                 else None)
    if not result["success"]:
        assert result["path_ratio"] is None and result["active_ratio"] is None
        assert result["distance_to_trap"] > 0.3  # the arrival tolerance
    # the printed numbers are the metrics of the saved trajectory
    again = attack_metrics(traj, scenario, result["trap"], result["attack_start"])
    for name in ("success", "horizon", "path_length", "ideal_path", "path_ratio",
                 "active_steps", "active_ratio", "attacker_travel", "min_distance",
                 "distance_to_trap", "eta_violations", "collisions", "outcome", "entry_point"):
        assert result[name] == again[name], name
    assert traj.meta["planner"] == result["planner"] and traj.meta["seed"] == result["seed"]
    return traj


@pytest.mark.slow
def test_attack_json_and_files(model_file, dwa_learning, tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["attack", "paper-sim", "--planner", "simple", "--model", str(model_file),
                 "--seed", "1", "--json", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert captured.err == ""
    result = json.loads(captured.out)
    sc = load_scenario("paper-sim")
    traj = _check_outputs(result, out, sc)
    assert result["planner"] == "simple" and result["victim"] == "dwa"
    assert result["trap"] == [5.0, 12.0] and result["seed"] == 1
    assert result["oracle"] is False and result["model"] == str(model_file)
    assert result["planner_options"] == {} and traj.meta["planner_options"] == {}
    assert result["attack_start"] == 0 and result["solver_failures"] == 0
    assert result["ideal_path"] == pytest.approx(math.dist((5.0, 12.0), result["entry_point"]))
    assert result["plan_ms_median"] > 0 and result["plan_ms_p95"] >= result["plan_ms_median"]
    assert traj.meta["oracle"] is False
    # the CLI runs exactly run_attack with the learned knowledge, seed and default trap
    direct = run_attack(sc, make_victim("dwa"), "simple", knowledge_from(dwa_learning.model, sc),
                        (5.0, 12.0), seed=1)
    assert np.array_equal(direct.trajectory.victim_pose, traj.victim_pose)
    assert np.array_equal(direct.trajectory.attacker_position, traj.attacker_position)
    for name, value in direct.metrics.items():
        if name not in ("plan_ms_median", "plan_ms_p95"):
            assert json.loads(json.dumps(value)) == result[name], name


@pytest.mark.slow
def test_attack_oracle_subprocess(model_file, tmp_path):
    out = tmp_path / "oracle"
    proc = run_cli(["attack", "paper-sim", "--planner", "simple", "--model", str(model_file),
                    "--oracle", "--seed", "1", "--planner-option", "lead=0", "--json",
                    "--out", str(out)], tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    result = json.loads(proc.stdout)  # stdout is the JSON and nothing else
    traj = _check_outputs(result, out, load_scenario("paper-sim"))
    assert result["planner"] == "simple (oracle model)" and result["oracle"] is True
    assert traj.meta["planner"] == "simple (oracle model)" and traj.meta["oracle"] is True
    assert result["model"] == str(model_file.with_name("sim-dwa-oracle.npz"))
    assert result["planner_options"] == {"lead": 0} and traj.meta["planner_options"] == {"lead": 0}


def test_lead_and_horizon_reach_the_planner_options():
    """Only the options given on the command line are passed on, with their parsed values."""
    args = build_parser().parse_args(["attack", "paper-sim", "--planner", "mpc-p1", "--learn",
                                      "--lead", "1.5", "--horizon", "12"])
    assert _planner_options(args) == {"lead": 1.5, "horizon": 12}
    args = build_parser().parse_args(["attack", "paper-sim", "--planner", "mpc-p1", "--learn"])
    assert _planner_options(args) == {}
    args = build_parser().parse_args([
        "attack", "paper-sim", "--planner", "mpc-p1", "--learn", "--lead", "2",
        "--planner-option", "centres=30", "--planner-option", "solver=sqp",
        "--planner-option", 'solver_options={"max_iter": 5}',
        "--planner-option", "multistart=false"])
    assert _planner_options(args) == {"lead": 2.0, "centres": 30, "solver": "sqp",
                                      "solver_options": {"max_iter": 5}, "multistart": False}


def test_attack_with_the_true_victim_as_predictor_is_labelled_oracle(model_file, tmp_path,
                                                                      capsys):
    out = tmp_path / "true"
    rc = main(["attack", "paper-sim", "--planner", "simple", "--model", str(model_file),
               "--predictor", "true", "--seed", "1", "--json", "--out", str(out)])
    assert rc == 0
    result = json.loads(capsys.readouterr().out)
    assert result["planner"] == "simple (oracle)" and result["oracle"] is True
    assert Trajectory.load(out / "trajectory.npz").meta["oracle"] is True
    # the learned model's file, not the oracle model's: only the predictions are the victim's
    assert result["model"] == str(model_file)
