"""Run a study's tasks, in this process, in local processes (joblib) or on a Dask cluster,
storing each task's rows the moment it finishes, so that an interrupted study keeps what it
finished and a rerun does only the rest."""

from __future__ import annotations

import pickle
import sys
import time
import traceback
import uuid
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, closing
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from tqdm import tqdm

from mpcattack.errors import InputError
from mpcattack.study.store import ResultStore

# (task key, its rows or None, the exception it raised or None)
_Result = tuple[str, list[dict] | None, Exception | None]


@dataclass(frozen=True)
class Task:
    """One unit of a study: ``function(payload)`` gives its rows."""

    key: str          # unique in the study; the store's "key" cell of every row it returns
    payload: Any      # picklable, passed to the function


def _portable(error: Exception) -> Exception:
    """``error`` with its traceback as a note, as it can travel back from a worker process:
    replaced by a RuntimeError with the same text if it does not pickle."""
    error.add_note("".join(traceback.format_exception(error)).rstrip())
    try:
        pickle.loads(pickle.dumps(error))
    except Exception:
        replacement = RuntimeError(f"{type(error).__name__}: {error}")
        replacement.__notes__ = list(error.__notes__)
        return replacement
    return error


def _call(function: Callable[[Any], list[dict]], task: Task, remote: bool = False) -> _Result:
    """Run one task; an exception is returned, not raised (KeyboardInterrupt is raised)."""
    try:
        return task.key, list(function(task.payload)), None
    except Exception as error:
        return task.key, None, _portable(error) if remote else error


def _joblib_results(function, todo: Sequence[Task], jobs: int) -> Iterator[_Result]:
    from joblib import Parallel, delayed

    parallel = Parallel(n_jobs=jobs, return_as="generator_unordered")
    with closing(parallel(delayed(_call)(function, task, True) for task in todo)) as results:
        yield from results


def _import_distributed():
    try:
        import distributed
    except ImportError as error:
        raise InputError('dask: Dask is not installed; install the cluster extra: '
                         'pip install "mpcattack[cluster]"') from error
    return distributed


def _dask_results(function, todo: Sequence[Task], jobs: int, address: str) -> Iterator[_Result]:
    distributed = _import_distributed()
    with ExitStack() as stack:
        if address == "local":
            cluster = stack.enter_context(distributed.LocalCluster(
                n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None))
            client = stack.enter_context(distributed.Client(cluster))
        else:
            client = stack.enter_context(distributed.Client(address))
        run = uuid.uuid4().hex[:8]
        futures = client.map(partial(_call, function, remote=True), todo,
                             key=[f"{task.key}-{run}" for task in todo], pure=False)
        task_keys = {future.key: task.key for future, task in zip(futures, todo, strict=True)}
        for future in distributed.as_completed(futures):
            try:
                result = future.result()
            except Exception as error:  # the worker died, or the result did not unpickle
                result = (task_keys[future.key], None, error)
            future.release()
            yield result


def _keyed(key: str, rows: list[dict]) -> list[dict]:
    """``rows`` with ``"key": key``; a row that sets another key is a ValueError."""
    for row in rows:
        if row.get("key", key) != key:
            raise ValueError(f"a row of task {key!r} sets key {row['key']!r}")
    return [{**row, "key": key} for row in rows]


def open_store(path: str | Path, columns: Sequence[str], option: str = "--out") -> ResultStore:
    """The study's store at ``path`` (made if missing); an InputError naming ``option`` when
    the file holds another study's rows."""
    try:
        return ResultStore(path, columns)
    except ValueError as exc:
        raise InputError(f"{option}: {exc}; use a new {option}") from None


def resume(function: Callable[[Any], list[dict]], tasks: Sequence[Task], store: ResultStore,
           *, jobs: int = 1, dask: str | None = None, desc: str = "runs") -> tuple[list[dict], str]:
    """``run_tasks`` with a line on stderr that says how many of the tasks are stored already;
    returns the rows and, for the results page, "this invocation ran K of the N <desc> in M
    min wall time (--jobs J[, --dask D])"."""
    done = store.keys()
    todo = sum(task.key not in done for task in tasks)
    print(f"{len(tasks)} {desc}, {len(tasks) - todo} already in {store.path.parent}",
          file=sys.stderr)
    tic = time.perf_counter()
    rows = run_tasks(function, tasks, store, jobs=jobs, dask=dask, desc=desc)
    wall = time.perf_counter() - tic
    where = f"--jobs {jobs}" + (f", --dask {dask}" if dask else "")
    return rows, (f"this invocation ran {todo} of the {len(tasks)} {desc} in {wall / 60:.1f} "
                  f"min wall time ({where})")


def run_tasks(function: Callable[[Any], list[dict]], tasks: Sequence[Task], store: ResultStore,
              *, jobs: int = 1, dask: str | None = None, desc: str = "runs",
              progress: bool = True) -> list[dict]:
    """Run ``function(task.payload)`` for each task whose key is not in ``store`` yet and
    append its rows to ``store`` (with ``"key"`` set) as each finishes; return the stored rows
    of all ``tasks``, in the order of ``tasks``, then of the file.

    Where: ``jobs`` == 1 and ``dask`` None, this process; ``jobs`` > 1, ``jobs`` local
    processes (joblib, loky); ``dask="local"``, a LocalCluster of ``jobs`` single-thread worker
    processes started and closed here; any other ``dask``, the scheduler at that address
    (e.g. ``"tcp://host:8786"``; ``jobs`` unused). ``function`` and the payloads must pickle
    for the last three. A task that returns no row leaves no trace and runs again next time.

    A task that raises does not stop the others: after all of them, the first failure is
    raised as a RuntimeError naming its key (the others' rows stored). KeyboardInterrupt stops
    the study at once, keeping what is stored.
    """
    if jobs < 1:
        raise ValueError(f"jobs: must be >= 1 (got {jobs})")
    keys = [task.key for task in tasks]
    repeated = sorted(key for key, count in Counter(keys).items() if count > 1)
    if repeated:
        raise ValueError(f"tasks: keys must be unique (repeated: {repeated})")
    if dask is not None:
        _import_distributed()
    done = store.keys()
    todo = [task for task in tasks if task.key not in done]
    if not todo or (dask is None and jobs == 1):
        results: Iterator[_Result] = (_call(function, task) for task in todo)
    elif dask is not None:
        results = _dask_results(function, todo, jobs, dask)
    else:
        results = _joblib_results(function, todo, jobs)
    failures: list[tuple[str, Exception]] = []
    with closing(results), tqdm(total=len(todo), desc=desc, disable=not progress) as bar:
        for key, rows, error in results:
            if error is None and rows:
                try:
                    store.append(_keyed(key, rows))
                except ValueError as bad_rows:
                    error = bad_rows
            if error is not None:
                failures.append((key, error))
            bar.update()
    if failures:
        key, error = failures[0]
        raise RuntimeError(f"task {key!r} failed ({len(failures)} of {len(todo)} tasks failed, "
                           f"the others' rows are stored): {type(error).__name__}: {error}"
                           ) from error
    order = {key: i for i, key in enumerate(keys)}
    return sorted((row for row in store.rows() if row["key"] in order),
                  key=lambda row: order[row["key"]])
