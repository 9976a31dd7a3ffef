"""A victim written outside the package, loaded by the tests as ``tests.plugin_victim:StraightVictim``.

Holonomic, ignores obstacles, drives at ``max_speed`` on the straight line from its start to its
goal: the smallest thing that satisfies the victim protocol of :mod:`mpcattack.victims.base`.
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


class StillVictim:
    """Never moves (control 0): lets a test pin the attacker's safety distance exactly."""

    name = "still"
    kinematics = "holonomic"

    def reset(self, config, dt: float) -> None:
        pass

    def step(self, state, obstacles):
        return np.zeros(2)
