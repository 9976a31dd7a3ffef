"""What made a result: package versions, the BLAS library and its kernel, threads, the CPU.

Floating-point results of the filters and the fits depend, in their last digits, on the BLAS
kernel OpenBLAS picks for the CPU (or that ``OPENBLAS_CORETYPE`` forces) and on thread counts;
every model file and every JSON the toolkit writes carries :func:`provenance` so that a figure
can be traced to what computed it.
"""

from __future__ import annotations

import os
import platform
from functools import cache
from importlib import metadata

from threadpoolctl import threadpool_info

PACKAGES = ("mpcattack", "numpy", "scipy", "scikit-learn", "casadi", "filterpy", "control",
            "cvxpy", "osqp", "clarabel", "matplotlib", "joblib", "threadpoolctl", "tqdm")
ENVIRONMENT = ("OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS", "OPENBLAS_L2_SIZE",
               "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NPY_DISABLE_CPU_FEATURES")


def _version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


@cache
def _static() -> dict:
    return {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": _cpu(),
        "cpu_count": os.cpu_count(),
        "packages": {name: _version(name) for name in PACKAGES},
    }


def provenance() -> dict:
    """Packages (name -> version), BLAS libraries (``threadpoolctl``: library, version, kernel
    ``architecture``, threading layer, threads), OpenMP threads, the CPU and the environment
    variables that change the arithmetic (only those set)."""
    pools = threadpool_info()
    blas = [{"library": os.path.basename(p["filepath"]), "internal_api": p["internal_api"],
             "version": p.get("version"), "architecture": p.get("architecture"),
             "threading_layer": p.get("threading_layer"), "num_threads": p["num_threads"]}
            for p in pools if p["user_api"] == "blas"]
    openmp = [{"library": os.path.basename(p["filepath"]), "num_threads": p["num_threads"]}
              for p in pools if p["user_api"] == "openmp"]
    env = {k: os.environ[k] for k in ENVIRONMENT if k in os.environ}
    return {**_static(), "blas": blas, "openmp": openmp, "environment": env}


def summary(record: dict) -> str:
    """One line of a :func:`provenance` record: mpcattack, numpy, the BLAS kernels, threads."""
    pk = record.get("packages", {})
    blas = ", ".join(f"{b['internal_api']} {b['version']} {b['architecture']} "
                     f"x{b['num_threads']}" for b in record.get("blas", []))
    return (f"mpcattack {pk.get('mpcattack')}, numpy {pk.get('numpy')}, "
            f"scikit-learn {pk.get('scikit-learn')}, casadi {pk.get('casadi')}; BLAS: {blas}")
