"""Fuzzing the two loaders: thousands of mutated scenario files (a shipped preset's TOML with
lines deleted, duplicated, swapped or inserted, values replaced by random strings, numbers,
arrays and tables, bytes cut or garbled) and mutated model files (the npz's bytes garbled, its
members replaced, added or removed, its JSON metadata edited with and without a matching
checksum) give a valid object or a one-line InputError naming the file or a field: never
another exception."""

from __future__ import annotations

import io
import json
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from cli_checks import tiny_model
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpcattack.errors import InputError
from mpcattack.model.avoidance import AvoidanceModel
from mpcattack.scenarios import Scenario, load_scenario
from mpcattack.scenarios.loader import PRESETS

pytestmark = pytest.mark.slow
PRESET_DIR = Path(__file__).resolve().parents[1] / "mpcattack" / "scenarios" / "presets"
PRESET_LINES = {name: (PRESET_DIR / f"{name}.toml").read_text().splitlines()
                for name in PRESETS}
_SEGMENT = r'(?:[A-Za-z0-9_-]+|"(?:[^"\\]|\\.)*")(?:\[\d+\])?'
FIELD = re.compile(rf"{_SEGMENT}(?:\.{_SEGMENT})*: ")  # a dotted field, then its message
FUZZ = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                       HealthCheck.data_too_large])

TOML_VALUES = st.one_of(
    st.integers(-10**40, 10**40).map(str),
    st.floats().map(lambda x: {"nan": "nan", "inf": "inf", "-inf": "-inf"}.get(repr(x),
                                                                               repr(x))),
    st.text(max_size=12).map(json.dumps),
    st.sampled_from(["true", "false"]),
    st.lists(st.integers(-20, 20) | st.floats(-30, 30), max_size=4).map(json.dumps),
    st.sampled_from(["[1, 2]", "[[1, 2], [3, 4]]", "[1, \"x\"]", "{}", "{ x = 1 }", "[]",
                     "1979-05-27", "07:32:00", "0x1F", "1e400", "-0.0", "5e-324",
                     "[[0, 0], [100, 100]]", "\"\"\"two\nlines\"\"\""]),
    st.text(max_size=10),  # not a TOML value at all
)


@st.composite
def mutated_scenario(draw) -> bytes:
    """A preset's text with one to five mutations, then maybe cut or garbled as bytes."""
    lines = list(PRESET_LINES[draw(st.sampled_from(PRESETS))])
    for _ in range(draw(st.integers(1, 5))):
        i = draw(st.integers(0, len(lines) - 1))
        op = draw(st.sampled_from(["delete", "duplicate", "value", "value", "value", "swap",
                                   "insert"]))
        if op == "delete":
            del lines[i]
        elif op == "duplicate":
            lines.insert(i, lines[i])
        elif op == "value":
            key, eq, _ = lines[i].partition("=")
            if eq:
                lines[i] = f"{key}= {draw(TOML_VALUES)}"
        elif op == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        else:
            key = draw(st.sampled_from(["name", "max_speed", "radius", "extra", "[victim]",
                                        "[[obstacles]]", "position", '"odd\\nkey"']))
            lines.insert(i, key if key.startswith("[") else f"{key} = {draw(TOML_VALUES)}")
        if not lines:
            lines = [""]
    data = "\n".join(lines).encode()
    if draw(st.integers(0, 9)) == 0:
        data = data[:draw(st.integers(0, len(data)))]
    if draw(st.integers(0, 19)) == 0:
        i = draw(st.integers(0, len(data)))
        data = data[:i] + draw(st.binary(min_size=1, max_size=4)) + data[i:]
    return data


def check_one_line(exc: InputError, path: Path) -> None:
    message = str(exc)
    assert message and "\n" not in message and "\r" not in message, message
    assert str(path) in message or FIELD.match(message), message


@settings(FUZZ, max_examples=2000)
@given(data=mutated_scenario())
def test_mutated_scenarios_load_or_fail_in_one_line(tmp_path_factory, data):
    path = tmp_path_factory.getbasetemp() / "fuzz-scenario.toml"
    path.write_bytes(data)
    try:
        scenario = load_scenario(path)
    except InputError as exc:
        check_one_line(exc, path)
    else:
        assert isinstance(scenario, Scenario)


# ---- model files -----------------------------------------------------------------------------
BASE = tiny_model()


def _saved() -> tuple[bytes, dict[str, np.ndarray]]:
    stream = io.BytesIO()
    arrays, meta = BASE._arrays(), BASE._metadata()
    meta["sha256"] = AvoidanceModel._checksum(arrays, meta)
    np.savez(stream, **arrays, metadata=np.array(json.dumps(meta, sort_keys=True)))
    return stream.getvalue(), {**arrays, "metadata": np.array(json.dumps(meta))}


MODEL_BYTES, MODEL_ARRAYS = _saved()
META_KEYS = sorted(json.loads(str(MODEL_ARRAYS["metadata"]))) + ["extra"]
JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-10**30, 10**30) | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner,
                                                                  max_size=3),
    max_leaves=6)
def _array(dtype: str, shape: tuple, fill: float) -> np.ndarray:
    with np.errstate(all="ignore"):  # NaN or inf cast to an integer, say
        return np.full(shape, fill).astype(dtype)


ARRAYS = st.builds(
    _array,
    st.sampled_from(["<f8", "<f4", "<i8", "?", "<c16", "<U3", ">f8"]),
    st.lists(st.integers(0, 12), max_size=3).map(tuple),
    st.sampled_from([0.0, 1.5, -2.0, np.nan, np.inf, 1e308]),
)


def _checksummed(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``arrays`` with the metadata's checksum made to match (when both can be read)."""
    try:
        meta = json.loads(str(arrays["metadata"]))
        meta.pop("sha256")
        numeric = {k: v for k, v in arrays.items() if k != "metadata"}
        with warnings.catch_warnings():  # a complex array's imaginary part is dropped
            warnings.simplefilter("ignore")
            meta["sha256"] = AvoidanceModel._checksum(numeric, meta)
    except (KeyError, TypeError, ValueError, AttributeError):
        return arrays
    return {**arrays, "metadata": np.array(json.dumps(meta))}


@st.composite
def mutated_model(draw) -> bytes:
    """The saved model's bytes garbled, or its members and metadata edited and repacked."""
    if draw(st.booleans()):
        data = bytearray(MODEL_BYTES)
        for _ in range(draw(st.integers(1, 4))):
            i = draw(st.integers(0, len(data) - 1))
            op = draw(st.sampled_from(["flip", "flip", "delete", "insert", "truncate",
                                       "duplicate"]))
            if op == "flip":
                data[i] ^= draw(st.integers(1, 255))
            elif op == "delete":
                del data[i:i + draw(st.integers(1, 64))]
            elif op == "insert":
                data[i:i] = draw(st.binary(min_size=1, max_size=16))
            elif op == "truncate":
                del data[i:]
            else:
                data[i:i] = data[i:i + draw(st.integers(1, 64))]
            if not data:
                break
        return bytes(data)
    arrays = dict(MODEL_ARRAYS)
    meta = json.loads(str(arrays["metadata"]))
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["meta", "meta", "meta", "array", "drop", "add", "text"]))
        if op == "meta" and isinstance(meta, dict):
            key = draw(st.sampled_from(META_KEYS))
            if draw(st.integers(0, 4)) == 0:
                meta.pop(key, None)
            else:
                meta[key] = draw(JSON_VALUES)
        elif op == "array":
            arrays[draw(st.sampled_from(sorted(set(arrays) - {"metadata"})))] = draw(ARRAYS)
        elif op == "drop":
            arrays.pop(draw(st.sampled_from(sorted(arrays))), None)
        elif op == "add":
            arrays[draw(st.sampled_from(["extra", "coef_2", "metadata2"]))] = draw(ARRAYS)
        else:
            meta = draw(st.sampled_from([None, [], "text", 7]))
    if "metadata" in arrays:
        arrays["metadata"] = np.array(json.dumps(meta))
    if draw(st.booleans()):
        arrays = _checksummed(arrays)
    stream = io.BytesIO()
    np.savez(stream, **arrays)
    return stream.getvalue()


Q_IN = np.random.default_rng(0).uniform(-1.0, 1.0, (4, 6))


@settings(FUZZ, max_examples=1000)
@given(data=mutated_model())
def test_mutated_models_load_or_fail_in_one_line(tmp_path_factory, data):
    path = tmp_path_factory.getbasetemp() / "fuzz-model.npz"
    path.write_bytes(data)
    try:
        model = AvoidanceModel.load(path)
    except InputError as exc:
        check_one_line(exc, path)
        assert str(path) in str(exc)
    else:
        assert model.predict(Q_IN).shape == (4, 2)


def test_the_unmutated_files_load(tmp_path):
    """Control: the files the mutations start from are valid."""
    path = tmp_path / "model.npz"
    path.write_bytes(MODEL_BYTES)
    assert AvoidanceModel.load(path).n_support_vectors == BASE.n_support_vectors
    for name in PRESETS:
        assert load_scenario(PRESET_DIR / f"{name}.toml").name == name
