"""Files the toolkit writes and reads: atomic writes, and reads bounded in size.

Every result file (model, trajectory, metrics, table, figure, a study's run) is written through
:func:`atomic_open`: into a temporary file in the same folder, flushed to disk, then renamed
over the target, so a write that is killed or fails leaves the previous file (or none) in
place, never a truncated one.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

from mpcattack.errors import InputError

MB = 1024 * 1024


@contextmanager
def atomic_open(path: str | Path) -> Iterator[BinaryIO]:
    """A binary file to write ``path`` through: its content replaces ``path`` when the block
    ends without an exception (fsync, then ``os.replace``, then fsync of the folder), and is
    discarded otherwise. The folder must exist. An OSError of the write names ``path``, not
    the temporary file."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        with tmp.open("xb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        if exc.filename not in (None, str(tmp)):
            raise
        raise OSError(exc.errno, exc.strerror, str(path)) from exc
    finally:
        tmp.unlink(missing_ok=True)
    folder = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(folder)
    finally:
        os.close(folder)


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_open`); returns ``path``."""
    with atomic_open(path) as fh:
        fh.write(data)
    return Path(path)


def atomic_write_text(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (:func:`atomic_open`); returns ``path``."""
    return atomic_write_bytes(path, text.encode(encoding))


def check_size(path: str | Path, limit: int, field: str) -> int:
    """The size of the file ``path`` in bytes, or InputError naming ``field`` and the file when
    it is larger than ``limit`` bytes."""
    size = Path(path).stat().st_size
    if size > limit:
        raise InputError(f"{field}: {path} is {size / MB:.3g} MB, more than the "
                         f"{limit / MB:g} MB such a file may be")
    return size


def one_line(exc: BaseException) -> str:
    """An exception's message on one line (its whitespace runs as single spaces)."""
    return " ".join(str(exc).split())
