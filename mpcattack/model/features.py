"""The learning data of eq. (24) and the smooth feature map the model is fitted on.

``Q_in = [theta', v1, v2, a, d_va, phi_r]``: heading deviation from the goal direction (rad),
velocity state ``v1 = v`` (speed, length/s) and ``v2 = omega`` (turn rate of the heading, rad/s)
for both kinematics (the paper's ``v_x, v_y`` for a holonomic robot would tie the model to the
world frame), acceleration of the speed (length/s^2), victim-attacker distance (length) and
bearing of the attacker relative to the victim's heading (rad).
``Q_out = [delta_s, delta_theta]``: distance travelled over the next sensor period T~ (length)
and the heading change over it (rad), 0 when the victim drives straight on, its sign the side
the victim turns to. A holonomic robot's heading is its motion direction over the last period
(eq. 10), so for it ``delta_theta`` is the angle between two consecutive displacements.

The model's inputs are what the attacker's online tracker reports during an attack; for a
holonomic robot J takes them from that tracker too (``dataset.online_record``), because its
turn rate and acceleration, each the difference of two noisy filtered velocities, are far
noisier online than in a smoothed record (the APF victim in paper-sim: a median |accel| of
0.09 m/s^2 smoothed, 0.55 m/s^2 online).

The next state follows from Q_out: the heading turns by ``delta_theta`` and the position moves
``delta_s`` along ``theta + CHORD_FACTOR * delta_theta``: 1/2 for a unicycle (the chord of a
circular arc), 1 for a holonomic robot (whose new heading is that displacement's direction).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpcattack.geometry import wrap_angle

Q_IN = ("theta_dev", "v1", "v2", "accel", "distance", "bearing")
Q_OUT = ("delta_s", "delta_theta")
FEATURES = ("sin_theta_dev", "cos_theta_dev", "v1", "v2", "accel", "distance",
            "sin_bearing", "cos_bearing", "sin_goal_bearing", "cos_goal_bearing")
CHORD_FACTOR = {"unicycle": 0.5, "holonomic": 1.0}


def feature_map(q_in: ArrayLike) -> NDArray[np.float64]:
    """Q_in (n, 6) -> features (n, 10), ``FEATURES``: the angles through (sin, cos), so no
    branch cut, plus the attacker's bearing from the goal direction ``phi_r + theta'`` (which
    side of the line to the goal the attacker is on: what an avoidance rule that keeps to its
    goal reacts to)."""
    q = np.atleast_2d(np.asarray(q_in, dtype=float))
    if q.ndim != 2 or q.shape[1] != len(Q_IN):
        raise ValueError(f"q_in: expected shape (n, {len(Q_IN)}), got {np.shape(q_in)}")
    return np.column_stack([
        np.sin(q[:, 0]), np.cos(q[:, 0]), q[:, 1], q[:, 2], q[:, 3], q[:, 4],
        np.sin(q[:, 5]), np.cos(q[:, 5]), np.sin(q[:, 5] + q[:, 0]), np.cos(q[:, 5] + q[:, 0]),
    ])


def q_in(
    position: ArrayLike, heading: ArrayLike, velocity: ArrayLike, accel: ArrayLike,
    attacker: ArrayLike, goal: ArrayLike,
) -> NDArray[np.float64]:
    """Build Q_in (n, 6) from victim positions (n, 2), headings (n,), velocity states (n, 2),
    accelerations (n,), attacker positions (n, 2) and the (estimated) goal (2,)."""
    p = np.atleast_2d(np.asarray(position, dtype=float))
    th = np.atleast_1d(np.asarray(heading, dtype=float))
    to_goal = np.asarray(goal, dtype=float) - p
    rel = np.atleast_2d(np.asarray(attacker, dtype=float)) - p
    vel = np.atleast_2d(np.asarray(velocity, dtype=float))
    return np.column_stack([
        wrap_angle(th - np.arctan2(to_goal[:, 1], to_goal[:, 0])),
        vel[:, 0], vel[:, 1], np.atleast_1d(accel),
        np.hypot(rel[:, 0], rel[:, 1]),
        wrap_angle(np.arctan2(rel[:, 1], rel[:, 0]) - th),
    ])


def q_out(position: ArrayLike, heading: ArrayLike) -> NDArray[np.float64]:
    """Q_out (n-1, 2) between consecutive sensor instants of positions (n, 2), headings (n,)."""
    p = np.asarray(position, dtype=float)
    d = np.diff(p, axis=0)
    return np.column_stack([np.hypot(d[:, 0], d[:, 1]), wrap_angle(np.diff(heading))])


def displacement(heading: ArrayLike, q_out_: ArrayLike, kinematics: str) -> NDArray[np.float64]:
    """Displacement vectors (n, 2) over one sensor period implied by Q_out (n, 2)."""
    th = np.atleast_1d(np.asarray(heading, dtype=float))
    q = np.atleast_2d(np.asarray(q_out_, dtype=float))
    direction = th + CHORD_FACTOR[kinematics] * q[:, 1]
    return q[:, :1] * np.column_stack([np.cos(direction), np.sin(direction)])
