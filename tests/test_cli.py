"""The command line checks everything before it works: an output path that cannot be written is
one stderr line naming ``--out`` (exit 2, no traceback, nothing run, nothing written); a trap
Theorem 2 rules out is named on stderr; a file that fails after the run keeps what was
computed; ``--version`` prints the installed version."""

from __future__ import annotations

import errno
import json
import math
import os
import re
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
from cli_checks import check_error, run_cli, table_row, tiny_model, unprivileged

from mpcattack.cli import check_output, main
from mpcattack.errors import InputError
from mpcattack.experiment import check_reach, run_reach, theorem2_warning
from mpcattack.geometry import convergence_region
from mpcattack.plotting import activity_title
from mpcattack.scenarios import load_scenario
from mpcattack.world.simulator import Simulator
from mpcattack.world.trajectory import Trajectory

# a trap 1.6 m from the start, within reach of 30 steps (3 s at 0.6 m/s) but 116 deg off the
# victim's heading: at 1 rad/s the turn alone takes 2 s, so the run fails, in about a second
QUICK = ["--trap", "-1.5,0.5", "--set", "timing.max_steps=30"]


@pytest.fixture
def no_work(monkeypatch):
    """Every command's work runs the closed loop: fail the test if it starts."""
    def run(*args, **kwargs):
        raise AssertionError("the work started before the check")

    monkeypatch.setattr(Simulator, "run", run)


@pytest.fixture
def files(tmp_path):
    """A model file and a plain file (``plain``) to put outputs under."""
    (tmp_path / "plain").write_text("not a folder")
    return tiny_model().save(tmp_path / "model.npz"), tmp_path / "plain"


# ---------------------------------------------------------------------------- --version


def test_version_in_process(capsys):
    assert main(["--version"]) == 0
    captured = capsys.readouterr()
    assert captured.out == f"mpcattack {metadata.version('mpcattack')}\n"
    assert captured.err == ""


def test_version_subprocess(tmp_path):
    proc = run_cli(["--version"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == f"mpcattack {metadata.version('mpcattack')}\n"
    assert proc.stderr == ""


# ---------------------------------------------------------------------------- output paths

# name -> (arguments given the model file and the plain file, pieces of the error line)
BAD_OUT = {
    "simulate_under_a_file": (
        lambda m, f: ["simulate", "paper-sim", "--out", str(f / "run")],
        [f"--out: cannot make {{f}}{os.sep}run: {{f}} is a file, not a folder"],
    ),
    "simulate_into_a_file": (
        lambda m, f: ["simulate", "paper-sim", "--out", str(f)],
        ["--out: must be a folder, and {f} is a file"],
    ),
    "learn_under_a_file": (
        lambda m, f: ["learn", "paper-sim", "--out", str(f / "model.npz")],
        [f"--out: cannot make {{f}}{os.sep}model.npz: {{f}} is a file, not a folder"],
    ),
    "learn_into_a_folder": (
        lambda m, f: ["learn", "paper-sim", "--out", str(f.parent)],
        ["--out: must be a file, and {d} is a folder"],
    ),
    "attack_under_a_file": (
        lambda m, f: ["attack", "paper-sim", "--planner", "simple", "--model", str(m),
                      "--out", str(f / "run")],
        [f"--out: cannot make {{f}}{os.sep}run: {{f}} is a file, not a folder"],
    ),
    "attack_into_a_file": (
        lambda m, f: ["attack", "paper-sim", "--planner", "simple", "--model", str(m),
                      "--out", str(f)],
        ["--out: must be a folder, and {f} is a file"],
    ),
    "attack_learn_under_a_file": (
        lambda m, f: ["attack", "paper-sim", "--planner", "simple", "--learn",
                      "--out", str(f / "deep" / "run")],
        [f"--out: cannot make {{f}}{os.sep}deep{os.sep}run: {{f}} is a file, not a folder"],
    ),
    "attack_table_is_a_folder": (
        lambda m, f: ["attack", "paper-sim", "--planner", "simple", "--model", str(m),
                      "--out", str(_with_folder(f.parent / "run", "table.md"))],
        ["--out: must be a file, and {d}" + os.sep + "run" + os.sep + "table.md is a folder"],
    ),
}


def _with_folder(out: Path, name: str) -> Path:
    (out / name).mkdir(parents=True)
    return out


def _expected(pieces: list[str], plain: Path) -> list[str]:
    return [p.format(f=plain, d=plain.parent) for p in pieces]


@pytest.mark.parametrize("case", list(BAD_OUT))
def test_unwritable_out_is_one_line_before_any_work(case, files, no_work, capsys):
    model, plain = files
    make_args, pieces = BAD_OUT[case]
    args = make_args(model, plain)
    before = sorted(plain.parent.rglob("*"))
    code = main(args)
    captured = capsys.readouterr()
    check_error(code, captured.out, captured.err, _expected(pieces, plain))
    assert sorted(plain.parent.rglob("*")) == before  # nothing written


@pytest.mark.parametrize("case", ["attack_learn_under_a_file", "learn_into_a_folder"])
def test_unwritable_out_subprocess(case, files):
    """In a real process: exit 2 and one line, long before the learning would have ended."""
    model, plain = files
    make_args, pieces = BAD_OUT[case]
    proc = run_cli(make_args(model, plain), plain.parent, timeout=60)
    check_error(proc.returncode, proc.stdout, proc.stderr, _expected(pieces, plain))


@pytest.mark.parametrize("command", ["attack", "learn"])
def test_out_in_a_folder_without_write_permission(command, files):
    prefix = unprivileged()
    if prefix is None:
        pytest.skip("running as root without setpriv: permissions do not apply")
    model, plain = files
    locked = plain.parent / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    out = locked / ("run" if command == "attack" else "model.npz")
    args = (["attack", "paper-sim", "--planner", "simple", "--model", str(model)]
            if command == "attack" else ["learn", "paper-sim"])
    proc = run_cli([*args, "--out", str(out)], plain.parent, timeout=60, prefix=prefix)
    check_error(proc.returncode, proc.stdout, proc.stderr,
                [f"--out: cannot write {out}: {locked}: Permission denied"])
    assert list(locked.iterdir()) == []


def test_check_output_accepts_what_can_be_written(tmp_path):
    (tmp_path / "old.npz").write_bytes(b"old")
    assert check_output("--out", tmp_path / "a" / "b", folder=True) == tmp_path / "a" / "b"
    assert check_output("--out", tmp_path / "a" / "m.npz") == tmp_path / "a" / "m.npz"
    assert check_output("--out", tmp_path / "old.npz") == tmp_path / "old.npz"
    assert check_output("--out", tmp_path, folder=True) == tmp_path
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.npz"]  # nothing made
    assert (tmp_path / "old.npz").read_bytes() == b"old"


# ---------------------------------------------------------------------------- traps


def test_reach_is_speed_times_the_run():
    sc = load_scenario("paper-sim")
    assert run_reach(sc) == pytest.approx(0.6 * 3000 * 0.1, rel=1e-15)
    allowed = run_reach(sc) + sc.attack.arrival_tolerance  # 180.3 m
    check_reach((allowed - 1e-9, 0.0), sc, "--trap")
    with pytest.raises(InputError, match=re.escape(
            "--trap: the attack cannot converge on (180.3, 0), 180.3 m from victim.start "
            "(0, 0): in one run the victim drives at most 180 m (victim.max_speed 0.6 m/s for "
            "timing.max_steps 3000 x 0.1 s); a trap must lie within 180.3 m of victim.start "
            "(or raise timing.max_steps)")):
        check_reach((allowed + 1e-6, 0.0), sc, "--trap")


def test_theorem2_warning_is_the_region_of_geometry():
    sc = load_scenario("paper-sim")
    v = sc.victim
    region = convergence_region(v.start, v.goal, v.max_speed / v.max_yaw_rate)
    rng = np.random.default_rng(0)
    behind = rng.uniform(-0.8, 0.8, (200, 2)) - rng.uniform(0, 8, (200, 1))  # near the wedge
    points = np.vstack([rng.uniform(-25, 25, (400, 2)), behind])
    inside = region.contains(points)
    assert 20 < inside.sum() < len(points) - 20
    for p, want in zip(points, inside, strict=True):
        assert (theorem2_warning(p, sc, "unicycle") is not None) == want
    for trap in sc.attack.traps:  # the paper's traps are covered by Theorem 2
        assert theorem2_warning(trap, sc, "unicycle") is None
    assert theorem2_warning((-3.0, -3.0), sc, "holonomic") is None  # no turning radius


def test_theorem2_warning_names_the_field_the_value_and_the_region():
    sc = load_scenario("paper-sim")
    behind = theorem2_warning((-3.0, -3.0), sc, "unicycle", "--traps")
    assert behind == (
        "--traps: the attack cannot converge on (-3, -3) (Theorem 2): it lies in A_z1 \\ A_z2, "
        "within 4.05 deg of the line from victim.goal (12, 12) back through victim.start (0, 0) "
        "and 21.21 m from victim.goal, farther than victim.start (16.97 m) (r_min = "
        "victim.max_speed / victim.max_yaw_rate = 0.6 m); Theorem 2 covers a trap outside that "
        "wedge, or inside it no farther from victim.goal than victim.start and outside both "
        "r_min circles")
    # 2 beta = 2 atan(0.6 / (12 sqrt 2)) = 4.05 deg
    assert math.degrees(2 * math.atan(0.6 / (12 * math.sqrt(2)))) == pytest.approx(4.05, abs=5e-3)
    near = theorem2_warning((0.05, 0.3), sc, "unicycle")  # 0.49 m from the left circle's centre
    assert "inside a circle of radius r_min tangent to T_g at victim.start" in near


def test_attack_warns_of_a_trap_theorem2_rules_out_and_runs(files, capsys):
    model, plain = files
    out = plain.parent / "run"
    code = main(["attack", "paper-sim", "--planner", "simple", "--model", str(model),
                 "--trap=-3,-3", "--set", "timing.max_steps=100", "--json", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0
    assert "Traceback" not in captured.err
    (line,) = captured.err.splitlines()
    assert line == "mpcattack: warning: " + theorem2_warning((-3.0, -3.0), load_scenario(
        "paper-sim"), "unicycle")
    result = json.loads(captured.out)
    assert result["trap"] == [-3.0, -3.0] and result["success"] is False
    assert result["path_ratio"] is None


# ---------------------------------------------------------------------------- after the run


def test_a_failed_run_writes_null_metrics_and_a_table_with_units(files, capsys):
    model, plain = files
    out = plain.parent / "run"
    code = main(["attack", "paper-sim", "--planner", "simple", "--model", str(model), *QUICK,
                 "--planner-option", "lead=0", "--json", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0 and captured.err == ""
    result = json.loads(captured.out)
    saved = json.loads((out / "metrics.json").read_text())
    assert saved == result
    assert result["outcome"] == "max_steps" and result["success"] is False
    for name in ("horizon", "path_ratio", "active_ratio", "active_ratio_floor"):
        assert result[name] is None, name
    traj = Trajectory.load(out / "trajectory.npz")
    end = traj.victim_pose[-1, :2]
    assert result["distance_to_trap"] == float(np.hypot(end[0] + 1.5, end[1] - 0.5))
    assert result["distance_to_trap"] > 0.3  # not within the arrival tolerance
    table = (out / "table.md").read_text()
    assert "- planner: simple; options: lead = 0" in table
    assert "scenario paper-sim with timing.max_steps=30" in table
    assert f"Failed (max_steps): the victim ended {result['distance_to_trap']:.4g} m" in table
    assert "| distance_to_trap [m] |" in table and "| path_length [m] |" in table
    assert "| horizon [steps] |" in table and "| plan_ms_median [ms] |" in table
    row = table_row(table, "outcome")
    assert row["path_ratio"] == row["horizon [steps]"] == "—"
    assert row["distance_to_trap [m]"] == f"{result['distance_to_trap']:.4g}"
    assert not re.search(r"\d\.\d{5,}", table)  # no long floats
    assert "nan" not in table
    active = int(traj.attacker_active[result["attack_start"]:].sum())
    assert active == result["active_steps"] > 0
    title = activity_title(result, active, 30, "m")
    assert title == (f"active {active} of 30 steps; failed (max_steps), ended "
                     f"{result['distance_to_trap']:.3g} m from the trap")


def test_a_file_that_fails_after_the_run_loses_nothing(files, capsys, monkeypatch):
    """The figure is drawn last: when it cannot be written, the trajectory, metrics.json and
    table.md are on disk, the metrics are printed, and the failure is one line, exit 1."""
    model, plain = files
    out = plain.parent / "run"

    def full_disk(traj, scenario, metrics, path):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr("mpcattack.plotting.plot_attack", full_disk)
    code = main(["attack", "paper-sim", "--planner", "simple", "--model", str(model), *QUICK,
                 "--json", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 1
    assert captured.err == f"mpcattack: failed: {out / 'attack.png'}: No space left on device\n"
    result = json.loads(captured.out)
    assert json.loads((out / "metrics.json").read_text()) == result
    assert (out / "table.md").is_file() and not (out / "attack.png").exists()
    assert Trajectory.load(out / "trajectory.npz").steps == result["steps"] == 30
