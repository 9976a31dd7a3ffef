"""mpcattack.study.execution: interrupted studies resume without losing or repeating a task,
and every way of running gives the same rows."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from mpcattack.errors import InputError
from mpcattack.study.execution import Task, open_store, resume, run_tasks
from mpcattack.study.store import ResultStore

COLUMNS = ["key", "i", "part", "value"]
TASKS = [Task(f"t{i}", i) for i in range(8)]


def square(i: int) -> list[dict]:
    """Two rows per task: i squared and i / 3 (a float that needs all its digits)."""
    return [{"i": i, "part": 0, "value": i * i}, {"i": i, "part": 1, "value": i / 3}]


def expected(indices) -> list[dict]:
    return [{"key": f"t{i}", **row} for i in indices for row in square(i)]


def fails_at_3(i: int) -> list[dict]:
    if i == 3:
        raise ValueError("no solution for cell 3")
    return square(i)


class SolverError(Exception):
    """An exception that does not unpickle (its __init__ wants two arguments)."""

    def __init__(self, cell: int, reason: str):
        super().__init__(f"cell {cell}: {reason}")


def unpicklable_failure_at_3(i: int) -> list[dict]:
    if i == 3:
        raise SolverError(i, "infeasible")
    return square(i)


def pid_of(i: int) -> list[dict]:
    return [{"i": i, "value": os.getpid()}]


def store_at(tmp_path: Path, name: str = "runs.csv") -> ResultStore:
    return ResultStore(tmp_path / name, COLUMNS)


def test_in_process_rows_in_task_order(tmp_path):
    store = store_at(tmp_path)
    rows = run_tasks(square, TASKS[::-1], store, progress=False)
    assert rows == expected(range(7, -1, -1))
    assert store.rows() == expected(range(7, -1, -1))
    # a subset of the tasks gets its own rows back, in its order, and runs nothing
    assert run_tasks(fails_at_3, [TASKS[5], TASKS[3]], store, progress=False) == expected([5, 3])


def test_killed_study_resumes(tmp_path, capsys):
    """A study whose process dies in its 4th task (os._exit, no clean-up) keeps the first 3;
    the rerun runs the other 5 once each."""
    path = tmp_path / "runs.csv"
    script = textwrap.dedent(f"""
        import os, sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_study_execution import COLUMNS, TASKS, square
        from mpcattack.study.execution import run_tasks
        from mpcattack.study.store import ResultStore

        def dies_at_3(i):
            if i == 3:
                os._exit(9)
            return square(i)

        run_tasks(dies_at_3, TASKS, ResultStore({str(path)!r}, COLUMNS), progress=False)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 9, done.stderr
    store = store_at(tmp_path)
    assert store.rows() == expected(range(3))

    ran = []

    def counting(i):
        ran.append(i)
        return square(i)

    rows = run_tasks(counting, TASKS, store, desc="cells")
    assert ran == [3, 4, 5, 6, 7]
    assert rows == expected(range(8)) == store.rows()
    err = capsys.readouterr().err
    assert "cells: 100%" in err and "5/5" in err
    assert run_tasks(counting, TASKS, store, progress=False) == expected(range(8))
    assert ran == [3, 4, 5, 6, 7]


def test_keyboard_interrupt_keeps_finished_tasks(tmp_path):
    store = store_at(tmp_path)

    def interrupted_at_5(i):
        if i == 5:
            raise KeyboardInterrupt
        return square(i)

    with pytest.raises(KeyboardInterrupt):
        run_tasks(interrupted_at_5, TASKS, store, progress=False)
    assert store.rows() == expected(range(5))
    assert run_tasks(square, TASKS, store, progress=False) == expected(range(8))
    assert len(store.rows()) == 16


def test_jobs_2_gives_the_rows_of_jobs_1(tmp_path):
    serial = run_tasks(square, TASKS, store_at(tmp_path, "serial.csv"), progress=False)
    parallel_store = store_at(tmp_path, "parallel.csv")
    parallel = run_tasks(square, TASKS, parallel_store, jobs=2, progress=False)
    assert parallel == serial == expected(range(8))
    stored = parallel_store.rows()
    assert sorted(stored, key=lambda r: (r["i"], r["part"])) == serial
    pids = {row["value"] for row in run_tasks(pid_of, TASKS, store_at(tmp_path, "pids.csv"),
                                              jobs=2, progress=False)}
    assert os.getpid() not in pids  # the tasks ran in worker processes


def test_unpicklable_exception_from_a_worker(tmp_path):
    store = store_at(tmp_path)
    with pytest.raises(RuntimeError, match=r"task 't3' failed.*SolverError: cell 3: infeasible"
                       ) as info:
        run_tasks(unpicklable_failure_at_3, TASKS, store, jobs=2, progress=False)
    assert "in unpicklable_failure_at_3" in "".join(info.value.__cause__.__notes__)
    assert len(store.keys()) == 7


@pytest.mark.parametrize("jobs", [1, 2])
def test_failed_task_keeps_the_others(tmp_path, jobs):
    store = store_at(tmp_path)
    with pytest.raises(RuntimeError, match=r"task 't3' failed \(1 of 8 .*no solution") as info:
        run_tasks(fails_at_3, TASKS, store, jobs=jobs, progress=False)
    assert isinstance(info.value.__cause__, ValueError)
    others = [i for i in range(8) if i != 3]
    assert sorted(store.rows(), key=lambda r: (r["i"], r["part"])) == expected(others)
    assert run_tasks(square, TASKS, store, progress=False)[6:8] == expected([3])


def test_rows_with_another_key_are_a_task_failure(tmp_path):
    store = store_at(tmp_path)

    def wrong_key(i):
        return [{"key": "t0", "i": i}]

    with pytest.raises(RuntimeError, match=r"task 't1' failed.*sets key 't0'"):
        run_tasks(wrong_key, TASKS[:2], store, progress=False)
    assert store.rows() == [{"key": "t0", "i": 0, "part": None, "value": None}]


def test_bad_arguments(tmp_path):
    store = store_at(tmp_path)
    with pytest.raises(ValueError, match=r"repeated: \['t1'\]"):
        run_tasks(square, [TASKS[1], TASKS[2], TASKS[1]], store)
    with pytest.raises(ValueError, match="jobs"):
        run_tasks(square, TASKS, store, jobs=0)


def test_missing_dask_is_an_input_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    store = store_at(tmp_path)
    with pytest.raises(InputError, match=r'pip install "mpcattack\[cluster\]"'):
        run_tasks(square, TASKS, store, dask="local", jobs=2)
    assert store.rows() == []


@pytest.mark.slow
def test_dask_local_gives_the_rows_of_jobs_1(tmp_path):
    pytest.importorskip("distributed")
    serial = run_tasks(square, TASKS, store_at(tmp_path, "serial.csv"), progress=False)
    store = store_at(tmp_path, "dask.csv")
    assert run_tasks(square, TASKS, store, dask="local", jobs=2, progress=False) == serial
    assert sorted(store.rows(), key=lambda r: (r["i"], r["part"])) == serial
    # a scheduler given by its address: the tasks run in its worker processes
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://")
        pids = {row["value"] for row in run_tasks(pid_of, TASKS, store_at(tmp_path, "pids.csv"),
                                                  dask=address, progress=False)}
        assert len(cluster.workers) == 2
    assert pids and os.getpid() not in pids
    failing = store_at(tmp_path, "failing.csv")
    with pytest.raises(RuntimeError, match="task 't3' failed.*no solution") as info:
        run_tasks(fails_at_3, TASKS, failing, dask="local", jobs=2, progress=False)
    assert isinstance(info.value.__cause__, ValueError)
    assert failing.keys() == {f"t{i}" for i in range(8) if i != 3}


def test_resume_says_what_is_stored_and_what_it_ran(tmp_path, capsys):
    store = store_at(tmp_path)
    run_tasks(square, TASKS[:3], store, progress=False)
    rows, ran = resume(square, TASKS, store, desc="cells")
    assert rows == expected(range(8))
    assert ran.startswith("this invocation ran 5 of the 8 cells in ")
    assert ran.endswith(" min wall time (--jobs 1)")
    assert f"8 cells, 3 already in {tmp_path}" in capsys.readouterr().err
    _, again = resume(square, TASKS, store, desc="cells", jobs=2)
    assert again.startswith("this invocation ran 0 of the 8 cells") and "(--jobs 2)" in again


def test_open_store_names_the_option(tmp_path):
    store_at(tmp_path)
    assert open_store(tmp_path / "runs.csv", COLUMNS).rows() == []
    with pytest.raises(InputError, match=r"^--out: .*holds another study's rows.*use a new --out$"):
        open_store(tmp_path / "runs.csv", ["key", "other"])
