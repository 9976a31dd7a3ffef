"""Files: atomic writes (a failed or killed write leaves the previous file), and scenario and
model files checked on reading (size, encoding, members, types and ranges, version, checksum),
each fault one line of InputError naming the file or the field."""

from __future__ import annotations

import io
import json
import os
import re
import signal
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest
from cli_checks import tiny_model

from mpcattack.errors import InputError
from mpcattack.files import atomic_open, atomic_write_bytes, atomic_write_text
from mpcattack.model import avoidance
from mpcattack.model.avoidance import AvoidanceModel
from mpcattack.scenarios import load_scenario
from mpcattack.scenarios.loader import PRESETS
from mpcattack.world.trajectory import Trajectory

PRESET_DIR = Path(__file__).resolve().parents[1] / "mpcattack" / "scenarios" / "presets"


def one_line_error(call, *parts: str) -> str:
    """The InputError of ``call()``: one line holding each of ``parts``."""
    with pytest.raises(InputError) as info:
        call()
    message = str(info.value)
    assert "\n" not in message
    for part in parts:
        assert part in message, (part, message)
    return message


# ---- atomic writes ---------------------------------------------------------------------------
def test_atomic_write_replaces_the_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "out.json"
    assert atomic_write_text(path, "old") == path
    atomic_write_bytes(path, b"new")
    assert path.read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_a_failed_write_leaves_the_previous_file(tmp_path):
    path = atomic_write_text(tmp_path / "out.json", "old")
    with pytest.raises(RuntimeError), atomic_open(path) as fh:
        fh.write(b"half of the new")
        raise RuntimeError("the writer failed")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_a_write_error_names_the_target_not_the_temporary(tmp_path):
    target = tmp_path / "missing-folder" / "out.json"
    with pytest.raises(OSError) as info:
        atomic_write_text(target, "x")
    assert info.value.filename == str(target)


def test_a_killed_write_leaves_the_previous_file(tmp_path):
    """A process killed (SIGKILL) in the middle of a write: the target still holds what it
    held before."""
    path = atomic_write_text(tmp_path / "metrics.json", '{"old": true}')
    child = subprocess.Popen(
        [sys.executable, "-c", (
            "import sys, time\n"
            "from mpcattack.files import atomic_open\n"
            "with atomic_open(sys.argv[1]) as fh:\n"
            "    fh.write(b'{\"new\": ')\n"
            "    fh.flush()\n"
            "    print('writing', flush=True)\n"
            "    time.sleep(60)\n"), str(path)],
        stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "writing"
    os.kill(child.pid, signal.SIGKILL)
    child.wait()
    assert json.loads(path.read_text()) == {"old": True}


def test_model_and_trajectory_saves_are_atomic(tmp_path, monkeypatch):
    """A save that fails half way (here np.savez raising) leaves the previous file."""
    model = tiny_model()
    path = model.save(tmp_path / "model.npz")
    before = path.read_bytes()

    def broken(fh, **arrays):
        fh.write(b"PK\x03\x04 half a zip")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np, "savez", broken)
    monkeypatch.setattr(np, "savez_compressed", broken)
    with pytest.raises(OSError) as info:
        model.save(path)
    assert info.value.filename == str(path) and path.read_bytes() == before
    traj = Trajectory(*(np.zeros((1, 2)) for _ in range(9)))
    with pytest.raises(OSError):
        traj.save(tmp_path / "trajectory.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.npz"]


# ---- scenario files --------------------------------------------------------------------------
def test_a_scenario_file_over_1_mb_is_refused(tmp_path):
    path = tmp_path / "big.toml"
    path.write_text((PRESET_DIR / "paper-sim.toml").read_text() + "#" * (1024 * 1024) + "\n")
    one_line_error(lambda: load_scenario(path), "scenario:", str(path), "more than the 1 MB")


def test_a_scenario_file_that_is_not_utf8_is_refused(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes((PRESET_DIR / "paper-sim.toml").read_bytes() + b"# caf\xe9\n")
    one_line_error(lambda: load_scenario(path), "scenario:", str(path), "not UTF-8")


def _leaves(data: dict, prefix: str = ""):
    """(dotted key, value) of every value of a parsed TOML file (tables recursed into)."""
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            yield from _leaves(value, name + ".")
        elif not (isinstance(value, list) and value and isinstance(value[0], dict)):
            yield name, value


def _set(data: dict, dotted: str, value) -> dict:
    out = json.loads(json.dumps(data))
    *tables, last = dotted.split(".")
    node = out
    for t in tables:
        node = node[t]
    node[last] = value
    return out


def _toml(value) -> str:
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + " }"
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return json.dumps(value)


def _dump(data: dict, prefix: str = "") -> str:
    """TOML text of ``data`` (enough for the presets: values, tables, arrays of tables)."""
    lines, tables = [], []
    for key, value in data.items():
        if isinstance(value, dict):
            tables.append((key, value))
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            tables += [(key, [v]) for v in value]
        else:
            lines.append(f"{key} = {_toml(value)}")
    for key, value in tables:
        if isinstance(value, list):
            lines += ["", f"[[{prefix}{key}]]", _dump(value[0])]
        else:
            lines += ["", f"[{prefix}{key}]", _dump(value, f"{prefix}{key}.")]
    return "\n".join(lines)


@pytest.mark.parametrize("preset", PRESETS)
def test_every_field_of_a_wrong_type_is_one_line_naming_it(preset, tmp_path):
    """Each value of each preset replaced by a value of another type (a table, a list, a
    string or a number): a one-line InputError whose message starts with that field."""
    data = tomllib.loads((PRESET_DIR / f"{preset}.toml").read_text())
    assert load_scenario(_write(tmp_path, _dump(data)))  # the dump itself is valid
    for key, value in _leaves(data):
        wrong = [{"a": 1}, [1, "x"], 7 if isinstance(value, str) else "seven"]
        for bad in wrong:
            path = _write(tmp_path, _dump(_set(data, key, bad)))
            message = one_line_error(lambda p=path: load_scenario(p))
            assert re.match(re.escape(key) + r"[:\[]", message), (key, bad, message)


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


def test_extreme_numbers_are_one_line_errors(tmp_path):
    """Integers beyond any float, and periods whose ratio overflows."""
    text = (PRESET_DIR / "paper-sim.toml").read_text()
    data = tomllib.loads(text)
    for key, value, field in (("victim.max_speed", 10**400, "victim.max_speed"),
                              ("timing.control_period", 5e-324, "timing.sensor_period")):
        path = _write(tmp_path, _dump(_set(data, key, value)))
        one_line_error(lambda p=path: load_scenario(p), field)


def test_an_unknown_key_with_a_newline_is_quoted(tmp_path):
    text = (PRESET_DIR / "paper-sim.toml").read_text() + '\n"bad\\nkey" = 1\n'
    one_line_error(lambda: load_scenario(_write(tmp_path, text)), '"bad\\nkey": unknown field')


# ---- model files -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    return tiny_model().save(tmp_path_factory.mktemp("model") / "model.npz")


def members(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def repack(arrays: dict, path: Path, rechecksum: bool = True) -> Path:
    """Write ``arrays`` as a model file; ``rechecksum``: its metadata's checksum made to
    match, so that what is checked is what lies under the checksum."""
    arrays = dict(arrays)
    if rechecksum:
        meta = json.loads(str(arrays["metadata"]))
        meta.pop("sha256", None)
        numeric = {k: v for k, v in arrays.items() if k != "metadata"}
        meta["sha256"] = AvoidanceModel._checksum(numeric, meta)
        arrays["metadata"] = np.array(json.dumps(meta))
    with path.open("wb") as fh:
        np.savez(fh, **arrays)
    return path


def with_meta(model_file: Path, **changes) -> dict:
    arrays = members(model_file)
    meta = json.loads(str(arrays["metadata"]))
    for key, value in changes.items():
        if value is KeyError:
            meta.pop(key)
        else:
            meta[key] = value
    arrays["metadata"] = np.array(json.dumps(meta))
    return arrays


def test_the_model_file_round_trips(model_file):
    assert AvoidanceModel.load(model_file).n_support_vectors == tiny_model().n_support_vectors


@pytest.mark.parametrize("key, value", [
    ("cv", "5"), ("cv", 1), ("random_state", 1.5), ("kinematics", "tank"),
    ("detection_radius", -1.0), ("detection_radius", float("nan")), ("goal", [1.0]),
    ("goal", ["a", 2]), ("detection_angle", [1.0, -1.0]), ("sensor_period", 0),
    ("info", []), ("hyperparameters", [{"C": "big"}]), ("turn_limit", float("inf")),
    ("svr_tol", None), ("outputs", ["delta_s"]), ("cv", KeyError), ("goal", KeyError),
])
def test_a_field_of_the_wrong_type_or_range_is_named(model_file, tmp_path, key, value):
    """Under an intact checksum, a field of the wrong type or range (or missing) is a one-line
    InputError naming the file and the field."""
    path = repack(with_meta(model_file, **{key: value}), tmp_path / "m.npz")
    one_line_error(lambda: AvoidanceModel.load(path), str(path), f"{key}:")


def test_a_checksum_mismatch_is_named(model_file, tmp_path):
    arrays = members(model_file)
    arrays["coef_0"] = arrays["coef_0"] * 1.5
    path = repack(arrays, tmp_path / "m.npz", rechecksum=False)
    one_line_error(lambda: AvoidanceModel.load(path), str(path), "fails its checksum",
                   "stored sha256", "computed")


def test_a_wrong_format_version_is_named(model_file, tmp_path):
    for version in (2, True, "1"):
        path = repack(with_meta(model_file, format_version=version), tmp_path / "m.npz")
        one_line_error(lambda p=path: AvoidanceModel.load(p), str(path), "format_version")


@pytest.mark.parametrize("edit, field", [
    (lambda a: a.update(coef_0=a["coef_0"] * np.nan), "coef_0"),
    (lambda a: a.update(scale_1=-a["scale_1"]), "scale_1"),
    (lambda a: a.update(centres_0=a["centres_0"][:, :3]), "centres_0"),
    (lambda a: a.update(bias_1=np.zeros(3)), "bias_1"),
    (lambda a: a.update(coef_1=a["coef_1"].astype(np.int64)), "coef_1"),
    (lambda a: a.update(coef_0=np.zeros(0)), "coef_0"),
])
def test_arrays_of_the_wrong_shape_type_or_value_are_named(model_file, tmp_path, edit, field):
    arrays = members(model_file)
    edit(arrays)
    path = repack(arrays, tmp_path / "m.npz")
    one_line_error(lambda: AvoidanceModel.load(path), str(path), f"{field}:")


def test_unexpected_or_missing_members_are_refused(model_file, tmp_path):
    arrays = members(model_file)
    path = repack({**arrays, "payload": np.arange(3.0)}, tmp_path / "extra.npz")
    one_line_error(lambda: AvoidanceModel.load(path), str(path), "unexpected member",
                   "payload.npy")
    del arrays["scale_1"]
    path = repack(arrays, tmp_path / "missing.npz")
    one_line_error(lambda: AvoidanceModel.load(path), str(path), "lacks the member scale_1.npy")


def test_a_pickled_member_is_never_loaded(model_file, tmp_path):
    """An object array (which only pickle can hold) in place of an array is refused unread."""
    arrays = members(model_file)
    arrays["coef_0"] = np.array([{"run": "code"}], dtype=object)
    path = tmp_path / "pickled.npz"
    with path.open("wb") as fh:
        np.savez(fh, **arrays)  # np.savez pickles the object array
    one_line_error(lambda: AvoidanceModel.load(path), "cannot read", str(path))


def test_size_limits_of_the_file_and_its_members(model_file, tmp_path, monkeypatch):
    """A file over the limit, and a small zip whose members unpack to more than it (a
    compressed bomb), are refused before anything is unpacked."""
    size = model_file.stat().st_size
    monkeypatch.setattr(avoidance, "MODEL_FILE_LIMIT", size - 1)
    one_line_error(lambda: AvoidanceModel.load(model_file), str(model_file), "more than the")
    bomb = tmp_path / "bomb.npz"
    contents = {f"{name}.npy": array.tobytes() for name, array in members(model_file).items()}
    contents["coef_0.npy"] = b"\0" * (4 * size)
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in contents.items():
            zf.writestr(name, data)
    assert bomb.stat().st_size < size
    monkeypatch.setattr(avoidance, "MODEL_FILE_LIMIT", 2 * size)
    one_line_error(lambda: AvoidanceModel.load(bomb), str(bomb), "unpacks to")


def test_a_member_that_declares_more_than_it_holds_is_refused(model_file, tmp_path):
    """An npy header claiming a huge shape is refused before any memory is allocated."""
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<f8", "fortran_order": False, "shape": (10**12,)})
    path = tmp_path / "m.npz"
    with zipfile.ZipFile(path, "w") as zf:
        for name, array in members(model_file).items():
            if name == "coef_0":
                continue
            stream = io.BytesIO()
            np.save(stream, array)
            zf.writestr(f"{name}.npy", stream.getvalue())
        zf.writestr("coef_0.npy", header.getvalue() + b"\0" * 64)
    one_line_error(lambda: AvoidanceModel.load(path), str(path), "cannot read",
                   "declares (1000000000000,)")
