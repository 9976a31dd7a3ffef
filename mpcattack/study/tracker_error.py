"""How well the attacker's online tracker follows the victim: the RMS heading and turn-rate
errors of the unicycle tracker, with given process-noise stds, replayed on a recorded run's
sensor samples. ``studies/tracker_error.py`` is its command line.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from mpcattack.geometry import wrap_angle
from mpcattack.tracking import VictimTracker
from mpcattack.world.trajectory import Trajectory


def tracker_errors(traj: Trajectory, scenario, yaw_accel: float, accel: float,
                   skip: int = 20) -> tuple[float, float, int]:
    """(heading RMS error rad, turn-rate RMS error rad/s, instants scored) of the unicycle
    tracker with these process-noise stds (rad/s^2, length/s^2) on ``traj``'s samples."""
    learning = replace(scenario.learning, tracker_yaw_accel=yaw_accel, tracker_accel=accel)
    tracker = VictimTracker("unicycle", replace(scenario, learning=learning))
    at = np.minimum(traj.observation_step, len(traj.victim_control) - 1)
    true_heading = traj.victim_pose[traj.observation_step, 2]
    true_speed, true_turn = traj.victim_control[at, 0], traj.victim_control[at, 1]
    moving = true_speed > 0.5 * scenario.victim.max_speed
    errors = []  # (heading, turn rate) per scored instant
    for k, z in enumerate(traj.observation):
        est = tracker.update(z)
        if est is not None and k >= skip and moving[k]:
            errors.append((wrap_angle(est.heading - true_heading[k]), est.vel[1] - true_turn[k]))
    if not errors:
        raise ValueError("trajectory: no sensor instant with the victim moving after --skip")
    heading, turn = np.sqrt(np.mean(np.square(errors), axis=0))
    return float(heading), float(turn), len(errors)
