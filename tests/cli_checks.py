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


def check_provenance(record: dict) -> None:
    """A provenance record (``mpcattack.provenance``): the versions of the packages behind the
    numbers, and each BLAS library with its kernel and threads, as threadpoolctl sees them."""
    import numpy as np
    from threadpoolctl import threadpool_info

    assert record["packages"]["numpy"] == np.__version__
    assert record["packages"]["mpcattack"] and record["packages"]["scikit-learn"]
    # libraries load as they are first used (scipy's BLAS with scipy.linalg), so the record
    # holds those loaded when it was made, numpy's among them
    seen = {(os.path.basename(p["filepath"]), p.get("architecture"))
            for p in threadpool_info() if p["user_api"] == "blas"}
    recorded = {(b["library"], b["architecture"]) for b in record["blas"]}
    numpy_blas = {lib for lib, _ in seen if "openblas64" in lib or "numpy" in lib}
    assert recorded and recorded <= seen
    assert numpy_blas <= {lib for lib, _ in recorded}, (numpy_blas, recorded)
    assert all(b["num_threads"] >= 1 for b in record["blas"])
    assert record["python"] and record["cpu"] and "environment" in record
