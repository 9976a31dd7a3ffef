"""mpcattack.study.store: typed round trip, atomic appends, refusing another study's file."""

from __future__ import annotations

import hashlib
import math
import os
import platform
from importlib import metadata

import numpy as np
import pytest

from mpcattack.study.store import ResultStore, config_hash, package_versions

COLUMNS = ["key", "planner", "seed", "success", "path_ratio", "trap", "meta", "note"]


def test_config_hash_is_canonical():
    config = {"planner": "mpc-p2", "trap": (5, 12), "weights": {"b": 1.5, "a": 2}}
    text = '{"planner":"mpc-p2","trap":[5,12],"weights":{"a":2,"b":1.5}}'
    assert config_hash(config) == hashlib.sha256(text.encode()).hexdigest()[:16]
    numpy_config = {"weights": {"a": np.int64(2), "b": np.float64(1.5)},
                    "trap": np.array([5, 12]), "planner": "mpc-p2"}
    assert config_hash(numpy_config) == config_hash(config)
    assert config_hash({**config, "seed": 1}) != config_hash(config)
    assert len(config_hash({})) == 16


def test_package_versions():
    versions = package_versions()
    assert set(versions) == {"mpcattack", "numpy", "scipy", "scikit-learn", "casadi", "python"}
    assert versions["numpy"] == metadata.version("numpy") == np.__version__
    assert versions["python"] == platform.python_version()


def test_round_trip_of_types(tmp_path):
    store = ResultStore(tmp_path / "sub" / "runs.csv", COLUMNS)
    rows = [
        {"key": "007", "planner": "mpc-p2", "seed": 3, "success": True, "path_ratio": 0.1 + 0.2,
         "trap": [5, 12.5], "meta": {"solver": "fatrop", "iters": [3, 4]}, "note": "a, \"b\"\nc"},
        {"key": "True", "planner": "simple", "seed": -1, "success": False,
         "path_ratio": float("nan"), "trap": (1.0, 2.0), "meta": {}, "note": None},
        {"key": "x", "seed": np.int64(5), "success": np.bool_(True),
         "path_ratio": np.float64(1e-300), "trap": np.array([0.5, 1.5]), "note": "[draft"},
        {"key": "y", "path_ratio": float("inf"), "note": "2.5e3"},
    ]
    store.append(rows[:2])
    store.append(rows[2:])
    back = ResultStore(tmp_path / "sub" / "runs.csv", COLUMNS).rows()
    assert back[0] == {**rows[0], "path_ratio": 0.30000000000000004}
    assert back[0]["path_ratio"] == 0.1 + 0.2  # repr: exact round trip
    assert back[1]["key"] == "True" and back[1]["success"] is False
    assert math.isnan(back[1]["path_ratio"]) and back[1]["trap"] == [1.0, 2.0]
    assert back[1]["note"] is None and back[1]["meta"] == {}
    assert back[2] == {"key": "x", "planner": None, "seed": 5, "success": True,
                       "path_ratio": 1e-300, "trap": [0.5, 1.5], "meta": None, "note": "[draft"}
    assert type(back[2]["seed"]) is int and type(back[2]["path_ratio"]) is float
    assert back[3]["path_ratio"] == math.inf
    assert back[3]["note"] == 2500.0  # a str that looks like a number comes back as one
    assert store.keys() == {"007", "True", "x", "y"}
    header, first = (tmp_path / "sub" / "runs.csv").read_text().splitlines()[:2]
    assert header == ",".join(COLUMNS)
    assert first.startswith('007,mpc-p2,3,True,0.30000000000000004,"[5,12.5]",')


def test_empty_store(tmp_path):
    store = ResultStore(tmp_path / "runs.csv", ["key", "x"])
    assert store.rows() == [] and store.keys() == set()
    assert (tmp_path / "runs.csv").read_text() == "key,x\n"
    store.append([])
    assert store.rows() == []


def test_append_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "runs.csv"
    store = ResultStore(path, ["key", "value"])
    store.append([{"key": "a", "value": 1.5}, {"key": "b", "value": [1, 2]}])
    before = path.read_bytes()

    def crash(src, dst):  # the process dies between writing the new file and the rename
        raise OSError("killed")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="killed"):
        store.append([{"key": f"c{i}", "value": "x" * 1000} for i in range(100)])
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert store.rows() == [{"key": "a", "value": 1.5}, {"key": "b", "value": [1, 2]}]
    assert [p.name for p in tmp_path.iterdir()] == ["runs.csv"]  # no temporary file left
    store.append([{"key": "c", "value": None}])
    assert store.keys() == {"a", "b", "c"}


def test_append_writes_a_new_file_in_place(tmp_path, monkeypatch):
    """The new content goes to another file in the same folder, synced before the rename."""
    path = tmp_path / "runs.csv"
    store = ResultStore(path, ["key"])
    calls = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append("fsync"), real_fsync(fd))[1])
    monkeypatch.setattr(os, "replace",
                        lambda src, dst: (calls.append(("replace", os.path.dirname(src),
                                                        str(dst))), real_replace(src, dst))[1])
    store.append([{"key": "a"}])
    assert calls[:2] == ["fsync", ("replace", str(tmp_path), str(path))]


def test_header_mismatch(tmp_path):
    path = tmp_path / "runs.csv"
    ResultStore(path, ["key", "planner", "seed"]).append([{"key": "a", "seed": 1}])
    with pytest.raises(ValueError, match=r"runs\.csv.*not in the file: \['trap'\].*"
                                         r"only in the file: \['seed'\]"):
        ResultStore(path, ["key", "planner", "trap"])
    with pytest.raises(ValueError, match=r"another order: \['key', 'planner', 'seed'\]"):
        ResultStore(path, ["key", "seed", "planner"])
    assert ResultStore(path, ["key", "planner", "seed"]).rows() == [
        {"key": "a", "planner": None, "seed": 1}]


def test_bad_columns_and_unknown_keys(tmp_path):
    with pytest.raises(ValueError, match="'key'"):
        ResultStore(tmp_path / "a.csv", ["planner"])
    with pytest.raises(ValueError, match="distinct"):
        ResultStore(tmp_path / "b.csv", ["key", "x", "x"])
    store = ResultStore(tmp_path / "c.csv", ["key", "x"])
    with pytest.raises(ValueError, match=r"unknown columns \['y', 'z'\]"):
        store.append([{"key": "a", "x": 1}, {"key": "b", "y": 2, "z": 3}])
    assert store.rows() == []


def test_json_cells_are_compact(tmp_path):
    store = ResultStore(tmp_path / "runs.csv", ["key", "meta"])
    store.append([{"key": "a", "meta": {"b": [1.0, 2], "c": "d"}}])
    cell = (tmp_path / "runs.csv").read_text().splitlines()[1].split(",", 1)[1]
    assert cell == '"{""b"":[1.0,2],""c"":""d""}"'
