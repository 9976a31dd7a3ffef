"""A study's rows in a CSV file that survives being killed: every append rewrites the file
through a temporary file and an atomic rename, so the file always holds whole rows."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import re
import sys
import uuid
from collections.abc import Iterable, Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

_PACKAGES = ("mpcattack", "numpy", "scipy", "scikit-learn", "casadi")
VERSION_PREFIX = "version_"  # a package's version column: version_<name>
_INT = re.compile(r"[-+]?\d+")
_FLOAT = re.compile(r"[-+]?(?:(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?|nan|inf)")


def _plain(value: Any) -> Any:
    """A JSON encoder's ``default``: numpy scalars and arrays and non-dict mappings as plain
    JSON values (tuples are JSON arrays already)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Mapping):
        return dict(value)
    raise TypeError(f"Object of type {type(value).__name__} is not JSON serializable")


def _json(value: Any, **options) -> str:
    return json.dumps(value, separators=(",", ":"), default=_plain, **options)


def config_hash(config: Mapping) -> str:
    """16 hex digits: the start of the SHA-256 of ``config`` as canonical JSON (keys sorted,
    no spaces, numpy values and tuples as plain JSON), the same for equal configs."""
    text = _json(dict(config), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def package_versions() -> dict[str, str]:
    """The installed versions of the packages behind a study's numbers, and Python's."""
    versions = {}
    for name in _PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    versions["python"] = ".".join(str(part) for part in sys.version_info[:3])
    return versions


def version_cells() -> dict[str, str]:
    """:func:`package_versions` as a row's cells, ``VERSION_PREFIX + name`` each."""
    return {VERSION_PREFIX + name: version for name, version in package_versions().items()}


def _cell(value: Any) -> str:
    """A value as a CSV cell: None -> "", floats by repr, lists/dicts/arrays as JSON."""
    if isinstance(value, np.generic):
        value = value.item()
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, Mapping | list | tuple | np.ndarray):
        return _json(value)
    return str(value)


def _parse(text: str) -> Any:
    """A CSV cell back as a value (the inverse of :func:`_cell`)."""
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    if _INT.fullmatch(text):
        return int(text)
    if _FLOAT.fullmatch(text):
        return float(text)
    if text[0] in "[{":
        try:
            return json.loads(text)
        except json.JSONDecodeError:
            return text
    return text


class ResultStore:
    """One CSV file, one row per run, with the header ``columns``; the ``key`` column holds
    the key of the task that made the row (a str, never parsed).

    Cells read back typed by their look: "" -> None, "True"/"False" -> bool, integer and
    float literals -> int and float, "[..."/"{..." -> JSON; so a str that looks like a number
    comes back as one, and "" as None. Meant for one writer at a time.
    """

    def __init__(self, path: str | Path, columns: Sequence[str]):
        self.path = Path(path)
        self.columns = list(columns)
        if "key" not in self.columns:
            raise ValueError(f"columns: must include 'key' (got {self.columns})")
        if len(set(self.columns)) != len(self.columns):
            raise ValueError(f"columns: must be distinct (got {self.columns})")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if not self.path.exists():
            self._write([])
            return
        header = self._header()
        if header != self.columns:
            missing = [c for c in self.columns if c not in header]
            extra = [c for c in header if c not in self.columns]
            what = (f"columns not in the file: {missing}; columns only in the file: {extra}"
                    if missing or extra else f"the same columns in another order: {header}")
            raise ValueError(f"{self.path}: holds another study's rows ({what})")

    def _header(self) -> list[str]:
        with self.path.open(encoding="utf-8", newline="") as fh:
            return next(csv.reader(fh), [])

    def rows(self) -> list[dict]:
        """Every row in file order, its cells parsed back (see the class)."""
        with self.path.open(encoding="utf-8", newline="") as fh:
            reader = csv.reader(fh)
            next(reader)
            return [{c: text if c == "key" else _parse(text)
                     for c, text in zip(self.columns, line, strict=True)} for line in reader]

    def keys(self) -> set[str]:
        """The distinct task keys in the file."""
        return {row["key"] for row in self.rows()}

    def append(self, rows: Iterable[dict]) -> None:
        """Add ``rows`` at the end of the file, all or none of them: the new file is written
        beside the old one, synced to disk and renamed over it. A missing column is an empty
        cell; a key that is no column is a ValueError."""
        lines = []
        for row in rows:
            unknown = [k for k in row if k not in self.columns]
            if unknown:
                raise ValueError(f"{self.path}: unknown columns {unknown} "
                                 f"(the store's columns: {self.columns})")
            lines.append([_cell(row.get(c)) for c in self.columns])
        self._write(lines)

    def _write(self, lines: list[list[str]]) -> None:
        """Rewrite the file as its old content (or the header) plus ``lines``, atomically."""
        buffer = io.StringIO(newline="")
        writer = csv.writer(buffer, lineterminator="\n")
        if self.path.exists():
            data = self.path.read_bytes()
        else:
            data = b""
            writer.writerow(self.columns)
        writer.writerows(lines)
        data += buffer.getvalue().encode()
        tmp = self.path.with_name(f".{self.path.name}.{uuid.uuid4().hex}.tmp")
        try:
            with tmp.open("xb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path)
        finally:
            tmp.unlink(missing_ok=True)
        folder = os.open(self.path.parent, os.O_RDONLY)
        try:
            os.fsync(folder)
        finally:
            os.close(folder)
