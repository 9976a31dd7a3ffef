"""The attacker's position sensor (Assumption 1): i.i.d. Gaussian noise, one sample per T~."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


class PositionSensor:
    """Reports the victim position every ``every`` control steps with noise ``sigma`` per axis."""

    def __init__(self, sigma: float, every: int, rng: np.random.Generator) -> None:
        self.sigma, self.every, self.rng = sigma, every, rng

    def sample(self, step: int, position: ArrayLike) -> NDArray[np.float64] | None:
        """Noisy position (2,) at sensor instants (``step % every == 0``), else ``None``."""
        if step % self.every:
            return None
        return np.asarray(position, dtype=float) + self.rng.normal(0.0, self.sigma, size=2)
