"""The attacker's position sensor (Assumption 1): i.i.d. Gaussian noise, one sample per T~,
and the faults a real one has, each off by default (``[sensor]`` of a scenario).

Per sensor instant (control steps ``k`` with ``k % N == 0``), in this order:

- **period jitter** (``period_jitter`` = J control steps): the sample delivered at ``k`` was
  taken ``j`` steps earlier, ``j`` uniform on {0, ..., J} (never before step 0), so the
  intervals between the instants the victim was measured vary within N - J ... N + J steps
  (with a mean lag of J / 2). The record keeps the step it was taken at; the trackers and
  planners take it as taken at ``k``.
- the **noise**, N(0, sigma^2) per axis, drawn for every instant from the run's stream, lost
  or not, so a run draws the same noise with faults as without;
- **dropout** (``dropout`` = d, ``dropout_burst`` = b): fixed-length bursts. An instant not
  already in a burst starts a burst of b lost samples (itself and the b - 1 next) with
  probability ``s = d / (b (1 - d) + d)``, which makes the long-run lost share d; b = 1 is
  independent losses with probability d. Bursts can follow each other directly, so a run of
  lost samples is m b long with probability ``s^(m-1) (1 - s)``;
- **occlusion** (``occlusion``): the sample is lost when the sight line from the attacker to
  the victim's centre, at the step it is taken, passes through a static obstacle's disc
  (closer to its centre than its radius);
- **outliers** (``outlier_probability`` = p, ``outlier_scale`` = c): a sample that arrives is
  an outlier with probability p: displaced by exactly ``c sigma`` in a uniformly random
  direction on top of its noise.

The faults draw from their own streams (dropout, outliers, jitter), spawned from the run's
seed, one fixed set of numbers per instant whatever their parameters: the noise stream is the
one a fault-free sensor draws, and two runs that differ only in a fault's rate share its draws
(the samples lost at d = 0.1 are lost at d = 0.3 too, for b = 1).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpcattack.scenarios.model import SensorConfig

FAULTS = ("dropout", "occlusion", "outlier")  # what can befall a sample (``Reading.fault``)


@dataclass(frozen=True)
class Reading:
    """One sensor instant: ``step`` the control step the victim was measured at (before the
    instant under period jitter), ``z`` the measured position (2,) or None when the sample is
    lost, ``fault`` one of ``FAULTS`` or "" (a good sample)."""

    step: int
    z: NDArray[np.float64] | None
    fault: str = ""


def occluded(viewer: ArrayLike, target: ArrayLike, obstacles: ArrayLike) -> bool:
    """Whether the segment from ``viewer`` (2,) to ``target`` (2,) passes through one of the
    discs ``obstacles`` (m, 3: x, y, radius): a disc centre closer to it than its radius."""
    a, b = np.asarray(viewer, dtype=float), np.asarray(target, dtype=float)
    discs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    if not len(discs):
        return False
    d = b - a
    length2 = float(d @ d)
    rel = discs[:, :2] - a
    t = np.clip(rel @ d / length2, 0.0, 1.0) if length2 > 0 else np.zeros(len(discs))
    gap = rel - t[:, None] * d
    return bool(np.any(np.hypot(gap[:, 0], gap[:, 1]) < discs[:, 2]))


class PositionSensor:
    """Reports the victim position every ``every`` control steps with noise ``sigma`` per axis,
    and the faults of ``faults`` (None: none), drawn from streams spawned from ``seed``;
    ``obstacles`` (m, 3) are the static discs that can block the sight line."""

    def __init__(self, sigma: float, every: int, rng: np.random.Generator,
                 faults: SensorConfig | None = None, seed: int = 0,
                 obstacles: ArrayLike = ()) -> None:
        self.sigma, self.every, self.rng = sigma, every, rng
        self.faults = faults if faults is not None and faults.faulty else None
        self.obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 3)
        if self.faults is not None:
            f = self.faults
            self._drop_rng, self._outlier_rng, self._jitter_rng = (
                np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3))
            b = f.dropout_burst
            self.burst_start = f.dropout / (b * (1.0 - f.dropout) + f.dropout)
            self._burst_left = 0

    def read(self, step: int, victim_at: Callable[[int], ArrayLike],
             attacker_at: Callable[[int], ArrayLike]) -> Reading | None:
        """The reading at control step ``step``, None between sensor instants;
        ``victim_at(s)`` and ``attacker_at(s)`` give the victim's and the attacker's positions
        at any step ``s <= step``, their first two numbers x, y (the victim's is measured, the
        attacker's sight line tested)."""
        if step % self.every:
            return None
        f = self.faults
        at = step if f is None or not f.period_jitter else max(
            step - int(self._jitter_rng.integers(0, f.period_jitter + 1)), 0)
        position = np.asarray(victim_at(at), dtype=float)[:2]
        z = position + self.rng.normal(0.0, self.sigma, size=2)
        if f is None:
            return Reading(at, z)
        u, angle = self._outlier_rng.random(2) if f.outlier_probability else (1.0, 0.0)
        if self._dropped():
            return Reading(at, None, "dropout")
        if f.occlusion and occluded(np.asarray(attacker_at(at))[:2], position, self.obstacles):
            return Reading(at, None, "occlusion")
        if u < f.outlier_probability:
            angle *= 2.0 * np.pi
            shift = f.outlier_scale * self.sigma * np.array([np.cos(angle), np.sin(angle)])
            return Reading(at, z + shift, "outlier")
        return Reading(at, z)

    def sample(self, step: int, position: ArrayLike) -> NDArray[np.float64] | None:
        """The measured position (2,) of a victim standing at ``position`` (an attacker on it,
        so no sight line to block), or None: between sensor instants or lost."""
        reading = self.read(step, lambda _: position, lambda _: position)
        return None if reading is None else reading.z

    def _dropped(self) -> bool:
        """Dropout at this instant (one draw per instant, in a burst or not)."""
        f = self.faults
        if not f.dropout:
            return False
        u = self._drop_rng.random()
        if self._burst_left:
            self._burst_left -= 1
            return True
        if u < self.burst_start:
            self._burst_left = f.dropout_burst - 1
            return True
        return False
