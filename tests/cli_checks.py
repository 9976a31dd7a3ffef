"""Helpers shared by the CLI test files: what a bad-input call must look like, a real process
run (or several side by side), a quick stand-in model, a row of a markdown table."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from parallel import in_threads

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


def run_cli(args: list[str], cwd: Path, timeout: float = 120,
            prefix: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    """``python -m mpcattack ARGS`` in a real process, the repository on its path; ``prefix``
    runs it under another command (see :func:`unprivileged`)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT),
                                                        os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([*prefix, sys.executable, "-m", "mpcattack", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


def run_clis(calls: dict[str, tuple[list[str], Path]]) -> dict[str, subprocess.CompletedProcess]:
    """``run_cli(args, cwd)`` of each named call, as many at once as there are cores
    (``parallel.in_threads``): each is still a process of its own, and most of its 2 s is the
    interpreter's start-up and imports, which a second core halves."""
    names = list(calls)
    return dict(zip(names, in_threads(lambda name: run_cli(*calls[name]), names), strict=True))


def unprivileged() -> tuple[str, ...] | None:
    """A prefix under which file permissions apply (root ignores them): nothing for a user,
    ``setpriv`` without the capabilities that override them for root; None if there is none."""
    if os.geteuid() != 0:
        return ()
    if shutil.which("setpriv") is None:
        return None
    return ("setpriv", "--bounding-set=-dac_override,-dac_read_search")


def tiny_model(**meta):
    """A small fitted ``AvoidanceModel`` with D^, alpha^ and p^_g of paper-sim: a quick stand-in
    for runs that stop before planning, or plan with a planner that reads no model (simple)."""
    import numpy as np

    from mpcattack.model.avoidance import AvoidanceModel

    rng = np.random.default_rng(0)
    q_in = rng.uniform(-1.0, 1.0, (30, 6))
    q_out = np.column_stack([0.05 + 0.01 * q_in[:, 1], 0.1 * np.sin(q_in[:, 5])])
    info = {"detection_radius": 2.4, "detection_angle": (-1.1, 1.1), "goal": (12.0, 12.0)}
    info.update(meta)
    return AvoidanceModel(param_grid={"C": [1.0], "epsilon": [0.05], "gamma": [0.1]},
                          kinematics="unicycle", sensor_period=0.1, **info).fit(q_in, q_out)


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


def table_row(table: str, first: str) -> dict[str, str]:
    """The data row of the one-row markdown table in ``table`` whose header starts with
    ``first``, keyed by header."""
    lines = table.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith(f"| {first} |"))
    names, values = ([c.strip() for c in lines[k].strip("|").split("|")] for k in (i, i + 2))
    assert lines[i + 1] == "|" + " --- |" * len(names)
    return dict(zip(names, values, strict=True))
