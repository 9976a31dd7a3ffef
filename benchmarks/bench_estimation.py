"""Time per sample of the estimation trackers over a 10,000-sample record.

Run from the repository root: ``python benchmarks/bench_estimation.py``. Prints the median of
a few repeats (wall clock, one process) in microseconds per sample.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from estimation import ConstantVelocityKF, UnicycleUKF  # noqa: E402

N_SAMPLES = 10_000
REPEATS = 5
DT, SIGMA = 0.1, 0.02


def record(n: int, seed: int = 0) -> np.ndarray:
    """Noisy positions of a victim circling at 0.6 m/s with 0.3 rad/s (paper-sim noise)."""
    rng = np.random.default_rng(seed)
    angle = 0.3 * DT * np.arange(n)
    pos = 2.0 * np.c_[np.cos(angle), np.sin(angle)]
    return pos + rng.normal(0.0, SIGMA, pos.shape)


def per_sample_us(run, z: np.ndarray, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run(z)
        times.append(time.perf_counter() - start)
    return statistics.median(times) / len(z) * 1e6


def main() -> None:
    z = record(N_SAMPLES)
    cases = [
        ("CV-KF filter", lambda z: ConstantVelocityKF(DT, SIGMA, q=0.05).filter(z), REPEATS),
        ("CV-KF smooth", lambda z: ConstantVelocityKF(DT, SIGMA, q=0.05).smooth(z), REPEATS),
        ("UKF filter", lambda z: UnicycleUKF(DT, SIGMA, 1e-2, 1e-2).filter(z), 3),
    ]
    print(f"estimation trackers, {N_SAMPLES} samples, median of repeats")
    print(f"{'case':<14} {'repeats':>7} {'us/sample':>10} {'total s':>8}")
    for name, run, repeats in cases:
        us = per_sample_us(run, z, repeats)
        print(f"{name:<14} {repeats:>7} {us:>10.1f} {us * N_SAMPLES / 1e6:>8.2f}")


if __name__ == "__main__":
    main()
