"""Seeded synthetic victim tracks and the error measures the estimators are checked with.

The setups of tests/estimation and of ``studies/estimation_checks.py`` (which prints the
measured numbers behind those tests): straight, random-acceleration, circular and head-on
victim tracks, the RMSE and wrapped angle error, the goal estimate's mean error and the CV
filter's averaged NEES. Lengths in metres, times in seconds, angles in radians; every random
draw comes from the ``numpy.random.Generator`` passed in or from fixed seeds, so results repeat.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.stats import chi2

from estimation.goal import estimate_goal
from estimation.kalman import ConstantVelocityKF

FloatArray = NDArray[np.float64]

DT = 0.1  # s, sample period of every track here
SIGMA = 0.02  # m, position noise std per axis (the paper-sim noise)
SPEED = 0.6  # m/s, victim speed on the circle and in the head-on record
CIRCLE_RADIUS = 2.0  # m, radius of circle_track
DETECTION_RADIUS = 2.5  # m, victim-attacker distance at which head_on_record's victim reacts
GOAL = np.array([12.0, 12.0])  # m, where straight_tracks head by default
GOAL.flags.writeable = False


def unit_vector(angle: float) -> FloatArray:
    """Unit vector ``[cos, sin]`` (2,) of ``angle`` (rad)."""
    return np.array([np.cos(angle), np.sin(angle)])


def rmse(a: ArrayLike, b: ArrayLike) -> float:
    """Root mean squared Euclidean distance between the rows of ``a`` and ``b`` (n, d), in
    their unit; rows with a NaN are left out."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    return float(np.sqrt(np.nanmean(np.sum(d**2, axis=1))))


def angle_error(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Absolute wrapped difference of angles ``a`` and ``b`` (rad, same shape), in [0, pi]."""
    return np.abs(np.mod(np.asarray(a) - np.asarray(b) + np.pi, 2 * np.pi) - np.pi)


def dwna_track(rng: np.random.Generator, n: int, q: float, dt: float = DT) -> FloatArray:
    """True states ``[x, y, vx, vy]`` (n, 4) (m, m/s) from ``[0, 0, 0.4, 0.3]`` under
    piecewise-constant white acceleration of variance ``q`` (m^2/s^4) per axis and period."""
    x = np.zeros((n, 4))
    x[0] = [0.0, 0.0, 0.4, 0.3]
    for k in range(1, n):
        a = rng.normal(0.0, np.sqrt(q), 2)
        x[k, :2] = x[k - 1, :2] + dt * x[k - 1, 2:] + 0.5 * dt**2 * a
        x[k, 2:] = x[k - 1, 2:] + dt * a
    return x


def averaged_nees(runs: int = 200, n: int = 60, q: float = 0.05) -> tuple[FloatArray, float, float]:
    """NEES of the CV filter (``ConstantVelocityKF(DT, SIGMA, q)``) per step, averaged over
    ``runs`` ``dwna_track`` records of ``n`` samples (seeds 1000, 1001, ...), for steps 1..n-1
    (n - 1,), and the 95% band (low, high) of that average for a consistent 4-state filter."""
    nees = np.zeros((runs, n))
    for seed in range(runs):
        rng = np.random.default_rng(1000 + seed)
        truth = dwna_track(rng, n, q)
        z = truth[:, :2] + rng.normal(0.0, SIGMA, (n, 2))
        states, covs = ConstantVelocityKF(DT, SIGMA, q).filter(z)
        err = states[1:] - truth[1:]
        nees[seed, 1:] = np.einsum("ki,kij,kj->k", err, np.linalg.inv(covs[1:]), err)
    low, high = chi2.ppf([0.025, 0.975], runs * 4) / runs
    return nees[:, 1:].mean(axis=0), float(low), float(high)


def straight_tracks(
    rng: np.random.Generator,
    n_t: int,
    n_z: int,
    sigma: float = SIGMA,
    far: float = 10.0,
    near: float = 4.0,
    goal: ArrayLike = GOAL,
) -> list[FloatArray]:
    """``n_z`` noisy straight tracks (each (n_t, 2), m) heading to ``goal`` (2,) from bearings
    spread over a half plane, each with ``n_t`` evenly spaced points from distance ``far`` to
    ``near`` of the goal, plus Gaussian noise of std ``sigma`` per axis."""
    bearings = np.pi + np.linspace(0.0, np.pi, n_z, endpoint=False) + rng.uniform(0, np.pi / n_z)
    centre = np.asarray(goal, dtype=float)
    tracks = []
    for b in bearings:
        u = np.array([np.cos(b), np.sin(b)])
        s = np.linspace(far, near, n_t)
        tracks.append(centre + s[:, None] * u + rng.normal(0.0, sigma, (n_t, 2)))
    return tracks


def mean_goal_error(n_t: int, n_z: int, seeds: int = 150, offset: int = 0) -> float:
    """Mean distance (m) of ``estimate_goal`` from ``GOAL`` over ``straight_tracks(rng, n_t,
    n_z)`` drawn with seeds ``offset, offset + 1, ..., offset + seeds - 1``."""
    errors = [
        np.linalg.norm(
            estimate_goal(straight_tracks(np.random.default_rng(offset + s), n_t, n_z)).position
            - GOAL
        )
        for s in range(seeds)
    ]
    return float(np.mean(errors))


def circle_track(
    n: int,
    centre: Sequence[float] = (1.0, -1.0),
    phase: float = 0.3,
    direction: float = 1.0,
) -> tuple[FloatArray, FloatArray, float]:
    """``n`` samples (every ``DT``) of a counter-clockwise (``direction=1``) or clockwise
    (``-1``) circle of radius ``CIRCLE_RADIUS`` about ``centre`` at ``SPEED``, starting at polar
    angle ``phase``: positions (n, 2) (m), unwrapped heading (n,) (rad), turn rate (rad/s)."""
    omega = direction * SPEED / CIRCLE_RADIUS
    t = np.arange(n) * DT
    angle = phase + omega * t
    pos = np.asarray(centre) + CIRCLE_RADIUS * np.c_[np.cos(angle), np.sin(angle)]
    heading = angle + direction * np.pi / 2.0
    return pos, heading, omega


def head_on_record(
    turn: float = 0.7, omega: float | None = None, n: int = 120, heading: float = np.pi / 4
) -> tuple[FloatArray, FloatArray, int]:
    """A noise-free excitation record: the victim drives from the origin at ``SPEED`` with
    ``heading`` (rad); the attacker comes from 8 m straight ahead at ``SPEED`` and stops once
    the victim reacts. The victim reacts at the first sample k0 with distance <=
    ``DETECTION_RADIUS``: from k0 on it turns by ``turn`` (rad) once (holonomic-like) or at
    rate ``omega`` (rad/s, unicycle-like). Returns victim positions (n, 2), attacker positions
    (n, 2) (m) and k0."""
    pv, pa = np.zeros((n, 2)), np.zeros((n, 2))
    pos, attacker = np.zeros(2), 8.0 * unit_vector(heading)
    k0 = None
    for k in range(n):
        pv[k], pa[k] = pos, attacker
        if k0 is None and np.linalg.norm(attacker - pos) <= DETECTION_RADIUS:
            k0 = k
        if k0 is not None:
            heading += (turn if k == k0 else 0.0) if omega is None else omega * DT
        pos = pos + SPEED * DT * unit_vector(heading)
        if k0 is None:
            attacker = attacker + SPEED * DT * (pos - attacker) / np.linalg.norm(pos - attacker)
    if k0 is None:
        raise ValueError(f"n: the victim does not react within {n} samples")
    return pv, pa, k0
