"""Where an attack went: a saved run's rows at chosen control steps, in the victim's frame
(its position, heading and turn rate, the trap's and the goal's direction off its heading, the
attacker's distance and bearing). ``studies/attack_trace.py`` is its command line.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpcattack.errors import InputError
from mpcattack.geometry import bearing, wrap_angle
from mpcattack.world.trajectory import Trajectory

COLUMNS = ("step", "x", "y", "heading_deg", "turn_rate", "trap_deg", "goal_deg",
           "attacker_distance", "attacker_bearing_deg")


@dataclass(frozen=True)
class Trace:
    """One row per traced instant; angles in deg, turn rate in rad/s, lengths in the run's unit."""

    rows: NDArray[np.float64]  # (n, len(COLUMNS))

    def column(self, name: str) -> NDArray[np.float64]:
        return self.rows[:, COLUMNS.index(name)]


def trace(traj: Trajectory, trap: ArrayLike, goal: ArrayLike, dt: float,
          steps: ArrayLike) -> Trace:
    """The rows at control ``steps`` of ``traj`` (each < ``traj.steps``); ``dt`` the control
    period (s), for the turn rate over the step that follows."""
    k = np.asarray(steps, dtype=int)
    if len(k) and (k.min() < 0 or k.max() >= traj.steps):
        raise InputError(f"steps: must lie in 0..{traj.steps - 1}")
    pose = traj.victim_pose[k]
    turn = wrap_angle(traj.victim_pose[k + 1, 2] - pose[:, 2]) / dt
    attacker = traj.attacker_position[k]
    xy, heading = pose[:, :2], pose[:, 2]  # geometry.bearing broadcasts over the rows
    rows = np.column_stack([
        k, pose[:, 0], pose[:, 1], np.degrees(heading), turn,
        np.degrees(bearing(np.asarray(trap, dtype=float), xy, heading)),
        np.degrees(bearing(np.asarray(goal, dtype=float), xy, heading)),
        np.hypot(*(attacker - xy).T),
        np.degrees(bearing(attacker, xy, heading)),
    ])
    return Trace(rows)
