"""What a victim perceives: obstacles whose centre lies in its detection sector."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mpcattack.geometry import in_detection_area
from mpcattack.scenarios.model import VictimConfig


def perceived(
    obstacles: NDArray[np.float64], position: NDArray[np.float64], heading: float,
    config: VictimConfig,
) -> NDArray[np.float64]:
    """Rows of ``obstacles`` (m, 3: x, y, radius) inside A_d(p_v) of the victim."""
    if not len(obstacles):
        return obstacles
    inside = in_detection_area(
        obstacles[:, :2], position, heading, config.detection_radius, config.detection_angle
    )
    return obstacles[np.atleast_1d(inside)]
