"""Independent pieces of one test's work run side by side, one per core, so that a 2-core
machine runs the suite in about half the time; each piece is the same call as in a loop, and
the results come back in order.

``in_processes`` spawns clean interpreters (no fork of a process holding CasADi, BLAS or
OpenMP threads): for CPU-bound calls such as closed-loop runs. ``in_threads`` is for calls
that wait on a child process (``cli_checks.run_cli``): each child is still a process of its
own, whatever runs beside it.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable
from concurrent.futures import Executor, ProcessPoolExecutor, ThreadPoolExecutor


def cores() -> int:
    """The cores this process may run on (the CPU affinity, which a CI container limits)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def _map(pool: Callable[[int], Executor], fn: Callable, items: Iterable) -> list:
    items = list(items)
    workers = min(cores(), len(items))
    if workers <= 1:
        return [fn(item) for item in items]
    with pool(workers) as executor:
        return list(executor.map(fn, items))


def in_processes(fn: Callable, items: Iterable) -> list:
    """``[fn(item) for item in items]``, one spawned worker process per core; ``fn`` and the
    items must pickle (a module-level function, ``functools.partial`` of one)."""
    spawn = multiprocessing.get_context("spawn")
    return _map(lambda n: ProcessPoolExecutor(n, mp_context=spawn), fn, items)


def in_threads(fn: Callable, items: Iterable) -> list:
    """``[fn(item) for item in items]``, one thread per core."""
    return _map(ThreadPoolExecutor, fn, items)
