"""What a bad-input CLI call must look like, shared by the CLI test files."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def check_error(code: int, out: str, err: str, expected: list[str]) -> None:
    """Exit 2, nothing on stdout, one stderr line ``mpcattack: error: ...`` holding every
    piece of ``expected``, no traceback."""
    assert code == 2
    assert out == ""
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1 and err.endswith("\n"), err
    assert lines[0].startswith("mpcattack: error: ")
    for piece in expected:
        assert piece in lines[0], (piece, lines[0])


def run_cli(args: list[str], cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    """``python -m mpcattack ARGS`` in a real process, the repository on its path."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT),
                                                        os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "mpcattack", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)
