"""What a victim perceives: obstacles whose centre lies in its detection sector, and, with an
obstacle memory, those it saw there a short while ago."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mpcattack.geometry import in_detection_area
from mpcattack.scenarios.model import VictimConfig


def _inside(obstacles: NDArray[np.float64], position: NDArray[np.float64], heading: float,
            config: VictimConfig) -> NDArray[np.bool_]:
    return np.atleast_1d(in_detection_area(
        obstacles[:, :2], position, heading, config.detection_radius, config.detection_angle))


def perceived(
    obstacles: NDArray[np.float64], position: NDArray[np.float64], heading: float,
    config: VictimConfig,
) -> NDArray[np.float64]:
    """Rows of ``obstacles`` (m, 3: x, y, radius) inside A_d(p_v) of the victim."""
    if not len(obstacles):
        return obstacles
    return obstacles[_inside(obstacles, position, heading, config)]


class ObstacleMemory:
    """The obstacles a victim avoids when it remembers for ``config.obstacle_memory`` seconds.

    Like a local costmap: what lies in the sector now is seen as it is, and an old sighting
    that lies in the sector is cleared (the sensor sees the place empty). A sighting that
    left the sector less than ``obstacle_memory`` s ago is still avoided where it was seen.
    With 0 this is :func:`perceived` (the paper's A_d). Call :meth:`reset` at a new trial.
    """

    def __init__(self, config: VictimConfig) -> None:
        self.config, self.seconds = config, config.obstacle_memory
        self.reset()

    def reset(self) -> None:
        self._seen = np.zeros((0, 4))  # sightings: time (s), x, y, radius

    def __call__(self, time: float, obstacles: NDArray[np.float64],
                 position: NDArray[np.float64], heading: float) -> NDArray[np.float64]:
        """Rows (m, 3) the victim avoids at ``time`` (s), from all ``obstacles`` (n, 3)."""
        now = perceived(obstacles, position, heading, self.config)
        if self.seconds <= 0:
            return now
        old = self._seen
        keep = time - old[:, 0] <= self.seconds + 1e-9
        if len(old):  # a sighting the sector covers now is cleared (seen empty, or seen again)
            keep &= ~_inside(old[:, 1:], position, heading, self.config)
        kept = old[keep, 1:]
        self._seen = np.vstack([old[keep], np.column_stack([np.full(len(now), time), now])])
        if not len(kept):
            return now
        return np.unique(np.vstack([now, kept]), axis=0)
