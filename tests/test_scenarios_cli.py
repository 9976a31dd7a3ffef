"""Scenario presets read back the paper's values; bad input is one line on stderr and exit 2."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from cli_checks import check_error, run_clis

from mpcattack.cli import main
from mpcattack.errors import InputError
from mpcattack.metrics import path_length
from mpcattack.scenarios import PRESETS, list_presets, load_scenario, sensing
from mpcattack.world.trajectory import Trajectory

ROOT = Path(__file__).resolve().parents[1]
PAPER_SIM = ROOT / "mpcattack" / "scenarios" / "presets" / "paper-sim.toml"
LAB = ("paper-lab-shortest", "paper-lab-handsoff")


# ---------------------------------------------------------------------------- presets


@pytest.mark.parametrize("name", PRESETS)
def test_every_preset_loads(name):
    sc = load_scenario(name)
    assert sc.name == name and sc.description
    assert load_scenario(ROOT / "mpcattack" / "scenarios" / "presets" / f"{name}.toml") == sc


def test_set_changes_only_the_named_fields_and_is_recorded():
    base = load_scenario("paper-sim")
    sc = load_scenario("paper-sim", ["victim.obstacle_memory=1.5", "victim.dwa.heading_weight=0.2",
                                     'victim.kind="apf"', "attack.traps=[[5, 12]]"])
    assert sc.overrides == ("victim.obstacle_memory=1.5", "victim.dwa.heading_weight=0.2",
                            'victim.kind="apf"', "attack.traps=[[5, 12]]")
    want = replace(base, victim=replace(base.victim, obstacle_memory=1.5, kind="apf",
                                        dwa=replace(base.victim.dwa, heading_weight=0.2)),
                   attack=replace(base.attack, traps=((5.0, 12.0),)),
                   overrides=sc.overrides)
    assert sc == want
    assert base.victim.obstacle_memory == 0.0 and base.overrides == ()  # the file's default
    # a bare word is a string; the preset file itself is not touched
    assert load_scenario("paper-sim", ["victim.kind=apf"]).victim.kind == "apf"
    assert load_scenario("paper-sim") == base


def test_sensor_every():
    assert load_scenario("paper-sim").timing.sensor_every == 1
    for name in LAB:
        assert load_scenario(name).timing.sensor_every == 2


def test_paper_sim_values():
    sc = load_scenario("paper-sim")
    v, a, k = sc.victim, sc.attacker, sc.attack
    assert sc.length_unit == "m" and v.kind == "dwa"
    assert (sc.timing.control_period, sc.timing.sensor_period) == (0.1, 0.1)
    assert sc.sensor.noise_sigma == 0.02
    assert v.start == (0.0, 0.0) and v.goal == (12.0, 12.0)
    assert v.heading == math.radians(45.0) and v.heading == pytest.approx(math.pi / 4, abs=1e-15)
    assert (v.max_speed, v.max_yaw_rate, v.detection_radius) == (0.6, 1.0, 2.5)
    assert v.detection_angle == (math.radians(-75.0), math.radians(75.0))
    assert v.detection_angle[1] == pytest.approx(5 * math.pi / 12, abs=1e-15)
    assert v.holonomic_detection_angle == (-math.pi, math.pi)
    assert a.start == (12.0, 0.0) and a.max_speed == 1.2 == 2 * v.max_speed
    assert a.safety_distance == 0.4 and a.safety_distance_max == 5.0 == 2 * v.detection_radius
    assert (k.arrival_tolerance, k.entry_threshold) == (0.3, 0.2)
    assert k.traps == ((5.0, 12.0), (-10.0, 15.0))
    assert sc.obstacles == ()
    assert (sc.learning.tracker_accel, sc.learning.smoother_accel) == (1.0, 0.5)


def test_a_holonomic_victim_senses_its_own_sector():
    """``sensing``: a unicycle victim keeps ``detection_angle``; a holonomic one gets
    ``holonomic_detection_angle`` (full circle by default, a motion-facing sector with --set)."""
    sc = load_scenario("paper-sim")
    assert sensing(sc, "unicycle") is sc
    held = sensing(sc, "holonomic")
    assert held.victim.detection_angle == (-math.pi, math.pi)
    assert held.victim.detection_radius == sc.victim.detection_radius
    assert sensing(held, "holonomic") is held
    facing = load_scenario("paper-sim", ["victim.holonomic_detection_angle_deg=[-90, 60]"])
    assert sensing(facing, "holonomic").victim.detection_angle == (math.radians(-90.0),
                                                                   math.radians(60.0))
    with pytest.raises(InputError, match="victim.holonomic_detection_angle_deg: must be"):
        load_scenario("paper-sim", ["victim.holonomic_detection_angle_deg=[10, 60]"])


def test_smoother_accel_defaults_to_the_tracker_s(tmp_path):
    """Left out, the offline smoother takes the online tracker's acceleration std."""
    (path,) = _drop_line(tmp_path, "smoother_accel = 0.5 ")
    learning = load_scenario(path).learning
    assert learning.smoother_accel == learning.tracker_accel == 1.0


@pytest.mark.parametrize("name", LAB)
def test_paper_lab_values(name):
    sc = load_scenario(name)
    v, a, k = sc.victim, sc.attacker, sc.attack
    assert sc.length_unit == "px" and v.kind == "apf"
    assert (sc.timing.control_period, sc.timing.sensor_period) == (0.05, 0.1)
    assert sc.sensor.noise_sigma == 10.0
    assert v.start == (1800.0, 600.0) and a.start == (3800.0, 600.0)
    assert v.goal == (3800.0, 2400.0) and k.traps == ((1900.0, 2200.0),)
    assert (v.max_speed, a.max_speed, v.detection_radius) == (200.0, 400.0, 600.0)
    assert v.detection_angle == (math.radians(-90.0), math.radians(90.0))
    assert v.detection_angle[1] == pytest.approx(math.pi / 2, abs=1e-15)
    # the APF victim (holonomic) senses the full circle of radius D
    assert v.holonomic_detection_angle == (-math.pi, math.pi)
    assert sensing(sc, "holonomic").victim.detection_angle == (-math.pi, math.pi)
    assert v.goal_tolerance == 200.0 and k.arrival_tolerance == 200.0
    assert sc.learning.n_samples == 200
    centres = [o.position for o in sc.obstacles]
    if name == "paper-lab-shortest":
        assert centres == [(2400.0, 1900.0), (2600.0, 1700.0)]
    else:
        assert centres == [(2100.0, 1600.0), (3000.0, 1800.0)]


# ---------------------------------------------------------------------------- bad input


def _edit(tmp_path, old, new, count=1):
    text = PAPER_SIM.read_text(encoding="utf-8")
    assert text.count(old) == count, f"preset text changed: {old!r} found {text.count(old)} times"
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new), encoding="utf-8")
    return [str(path)]


def _drop_line(tmp_path, prefix):
    lines = PAPER_SIM.read_text(encoding="utf-8").splitlines(keepends=True)
    kept = [line for line in lines if not line.startswith(prefix)]
    assert len(kept) == len(lines) - 1
    path = tmp_path / "bad.toml"
    path.write_text("".join(kept), encoding="utf-8")
    return [str(path)]


# name -> (arguments after "simulate" given tmp_path, substrings the error line must contain)
def _set(text: str):
    """Arguments giving paper-sim one ``--set`` override."""
    return lambda tmp_path: ["paper-sim", "--set", text]


BAD = {
    "missing_goal": (
        lambda t: _drop_line(t, "goal = [12.0, 12.0]"),
        ["victim.goal", "missing", "a point [x, y]"],
    ),
    "negative_speed": (
        lambda t: _edit(t, "max_speed = 0.6 ", "max_speed = -1 "),
        ["victim.max_speed", "> 0", "-1"],
    ),
    "nan": (
        lambda t: _edit(t, "max_speed = 0.6 ", "max_speed = nan "),
        ["victim.max_speed", "finite", "> 0", "nan"],
    ),
    "trap_equals_goal": (
        lambda t: _edit(
            t, "traps = [[5.0, 12.0], [-10.0, 15.0]]", "traps = [[5.0, 12.0], [12.0, 12.0]]"
        ),
        ["attack.traps[1]", "farther than 0.3", "victim.goal"],
    ),
    "zero_detection_radius": (
        lambda t: _edit(t, "detection_radius = 2.5 ", "detection_radius = 0 "),
        ["victim.detection_radius", "> 0"],
    ),
    "unknown_preset": (
        lambda t: ["paper-nowhere"],
        ["scenario", "paper-nowhere", "paper-sim, paper-lab-shortest, paper-lab-handsoff"],
    ),
    "unknown_victim": (
        lambda t: ["paper-sim", "--victim", "zigzag"],
        ["victim", "dwa, apf, socialforce or module:Class", "zigzag"],
    ),
    "malformed_toml": (
        lambda t: _edit(t, "[timing]", "[timing"),
        ["scenario", "malformed TOML", "bad.toml"],
    ),
    "eta_not_below_D": (
        lambda t: _edit(t, "safety_distance = 0.4 ", "safety_distance = 2.5 "),
        ["attacker.safety_distance", "< victim.detection_radius (2.5)", "2.5"],
    ),
    "eta1_above_eta2": (
        lambda t: _edit(t, "safety_distance_max = 5.0", "safety_distance_max = 0.3"),
        ["attacker.safety_distance_max", ">= attacker.safety_distance (0.4)", "0.3"],
    ),
    "zero_mu": (
        lambda t: _edit(t, "max_speed = 1.2 ", "max_speed = 0 "),
        ["attacker.max_speed", "> 0"],
    ),
    "negative_smoother_accel": (
        lambda t: _edit(t, "smoother_accel = 0.5 ", "smoother_accel = -0.5 "),
        ["learning.smoother_accel", "> 0", "-0.5"],
    ),
    "set_negative_memory": (
        _set("victim.obstacle_memory=-1"),
        ["victim.obstacle_memory", ">= 0 and <= 3600", "-1"],
    ),
    "set_sweep_beyond_D": (
        _set("learning.sweep_distance=1.2"),
        ["learning.sweep_distance", "> 0 and <= 1", "1.2"],
    ),
    "set_misspelt_field": (
        _set("victim.dwa.heading_wieght=0.2"),
        ["victim.dwa.heading_wieght", "unknown field"],
    ),
    "set_without_value": (
        _set("victim.obstacle_memory"),
        ["--set", "KEY=VALUE", "victim.obstacle_memory"],
    ),
    "set_into_a_number": (
        _set("victim.max_speed.x=1"),
        ["--set victim.max_speed.x", "victim.max_speed is not a table"],
    ),
    "set_breaks_a_cross_field_rule": (
        _set("attacker.safety_distance=3"),
        ["attacker.safety_distance", "< victim.detection_radius (2.5)", "3"],
    ),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_in_process(case, tmp_path, capsys):
    make_args, expected = BAD[case]
    code = main(["simulate", *make_args(tmp_path), "--out", str(tmp_path / "out")])
    captured = capsys.readouterr()
    check_error(code, captured.out, captured.err, expected)
    assert not (tmp_path / "out").exists()  # nothing ran, nothing written


@pytest.fixture(scope="module")
def bad_input_processes(tmp_path_factory):
    """Every BAD case as ``python -m mpcattack simulate ...`` in a real process and a folder of
    its own, the processes side by side (``cli_checks.run_clis``)."""
    calls = {}
    for case, (make_args, _) in BAD.items():
        folder = tmp_path_factory.mktemp(case)
        calls[case] = (["simulate", *make_args(folder), "--out", str(folder / "out")], folder)
    return run_clis(calls)


@pytest.mark.slow  # 16 interpreters started, about 2.5 s of CPU each
@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_subprocess(case, bad_input_processes):
    proc = bad_input_processes[case]
    check_error(proc.returncode, proc.stdout, proc.stderr, BAD[case][1])


def test_bad_cli_option_is_one_line(capsys):
    assert main(["simulate", "paper-sim", "--seed", "-3"]) == 2
    captured = capsys.readouterr()
    check_error(2, captured.out, captured.err, ["--seed", ">= 0"])
    assert main(["nonsense"]) == 2
    assert len(capsys.readouterr().err.splitlines()) == 1


# ---------------------------------------------------------------------------- commands


def test_simulate_with_set_records_it_and_uses_it(tmp_path, capsys):
    args = ["simulate", "paper-sim", "--json", "--set", "victim.goal=[6.0, 6.0]"]
    assert main([*args, "--out", str(tmp_path / "run")]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["scenario_overrides"] == ["victim.goal=[6.0, 6.0]"]
    assert result["outcome"] == "goal"  # the goal moved to (6, 6): about half the drive
    assert result["straight_line"] == pytest.approx(6 * math.sqrt(2), rel=1e-15)


def test_simulate_json_and_files(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "paper-sim", "--json", "--out", str(out), "--seed", "3"]) == 0
    captured = capsys.readouterr()
    result = json.loads(captured.out)
    assert captured.err == ""
    assert result["scenario"] == "paper-sim" and result["victim"] == "dwa" and result["seed"] == 3
    assert result["outcome"] == "goal" and result["arrived"] is True
    traj = Trajectory.load(result["trajectory"])
    assert Path(result["trajectory"]) == out / "trajectory.npz"
    assert result["path_length"] == path_length(traj.victim_pose[:, :2])
    assert result["steps"] == traj.steps and result["time_s"] == traj.time[-1]
    assert result["straight_line"] == pytest.approx(12 * math.sqrt(2), rel=1e-15)
    assert traj.meta["seed"] == 3 and traj.meta["outcome"] == "goal"
    png = out / "run.png"
    assert Path(result["figure"]) == png
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    np.testing.assert_array_equal(traj.victim_pose[0], [0.0, 0.0, math.pi / 4])


def test_scenarios_lists_the_presets(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == list(PRESETS)
    assert main(["scenarios", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert listed == list_presets() and list(listed) == list(PRESETS)
