"""A victim written outside the package, loaded as ``tests.plugin_victim:StraightVictim``.

Holonomic, ignores obstacles, drives at ``max_speed`` on the straight line from its start to its
goal: the smallest thing that satisfies the victim protocol of :mod:`mpcattack.protocols`.
"""

from __future__ import annotations

import numpy as np


class StraightVictim:
    name = "straight"
    kinematics = "holonomic"

    def reset(self, config, dt: float) -> None:
        start = np.asarray(config.start, dtype=float)
        direction = np.asarray(config.goal, dtype=float) - start
        self.velocity = config.max_speed * direction / np.hypot(direction[0], direction[1])

    def step(self, state, obstacles):
        return self.velocity.copy()


class NotAVictim:
    """Has no ``step`` and no ``kinematics``: ``make_victim`` must refuse it."""

    def reset(self, config, dt: float) -> None:
        pass
