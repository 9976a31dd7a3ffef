"""The attacker's view of the victim: online tracking of its state from the noisy sensor.

The filters are the estimation package's (a UKF for a unicycle, a constant-velocity Kalman
filter for a holonomic robot). :class:`VictimTracker` turns their state into what the learned
model takes: the pose ``[x, y, theta]`` and the velocity state ``[v, omega, a]`` (speed, turn
rate of the heading, acceleration of the speed), the same quantities the learning data J holds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimation import ConstantVelocityKF, Tracker, UnicycleUKF
from mpcattack.geometry import wrap_angle
from mpcattack.scenarios.model import Scenario


def make_tracker(kinematics: str, scenario: Scenario, offline: bool = False) -> Tracker:
    """The attacker's online tracker for a victim of the given kinematics; ``offline``: the
    filter under the RTS smoother that builds the learning data (``learning.smoother_accel``
    in place of ``learning.tracker_accel``). Both gate their measurements when
    ``sensor.gate_probability`` is above 0 (re-initialising after ``sensor.gate_reinit``
    rejections in a row)."""
    sc = scenario
    sigma = max(sc.sensor.noise_sigma, 1e-6 * sc.learning.remote_distance)
    accel = sc.learning.smoother_accel if offline else sc.learning.tracker_accel
    gate = {"gate": sc.sensor.gate_probability or None, "reinit_after": sc.sensor.gate_reinit}
    if kinematics == "unicycle":
        return UnicycleUKF(sc.timing.sensor_period, sigma, accel**2,
                           sc.learning.tracker_yaw_accel**2, **gate)
    return ConstantVelocityKF(sc.timing.sensor_period, sigma, accel**2, **gate)


def track_view(kinematics: str, x: NDArray, P: NDArray) -> tuple[NDArray, float, float, float]:
    """(position (2,), heading rad, speed, heading std rad) from a tracker state."""
    if kinematics == "unicycle":
        return x[:2], float(x[2]), float(x[3]), float(np.sqrt(max(P[2, 2], 0.0)))
    vx, vy = float(x[2]), float(x[3])
    speed2 = max(vx * vx + vy * vy, 1e-18)
    jac = np.array([-vy, vx]) / speed2
    var = float(jac @ P[2:4, 2:4] @ jac)
    return x[:2], float(np.arctan2(vy, vx)), float(np.sqrt(speed2)), float(np.sqrt(max(var, 0)))


@dataclass(frozen=True)
class VictimEstimate:
    """Estimated victim state at one sensor instant."""

    pose: NDArray[np.float64]  # (3,) x, y (length), heading (rad)
    vel: NDArray[np.float64]  # (3,) speed (length/s), turn rate (rad/s), acceleration (length/s^2)

    @property
    def position(self) -> NDArray[np.float64]:
        return self.pose[:2]

    @property
    def heading(self) -> float:
        return float(self.pose[2])


class VictimTracker:
    """Feeds sensor samples to the filter and reports :class:`VictimEstimate`.

    ``update(z)`` is called once per sensor period (``z`` (2,), or ``None`` or NaN for a missed
    sample: the estimate is then the prediction); ``estimate`` is ``None`` until the filter has
    initialised. A unicycle's turn rate is the UKF's; a holonomic robot's is the change of its
    velocity direction per period. The acceleration is the change of the estimated speed per
    period. ``rejected`` counts the measurements the filter's gate did not fuse (over resets).
    """

    def __init__(self, kinematics: str, scenario: Scenario) -> None:
        self.kinematics = kinematics
        self.period = scenario.timing.sensor_period
        self.filter = make_tracker(kinematics, scenario)
        self.estimate: VictimEstimate | None = None
        self.rejected = 0

    def reset(self) -> None:
        self.filter.reset()
        self.estimate = None

    def update(self, z: ArrayLike | None) -> VictimEstimate | None:
        self.filter.predict()
        self.filter.update(z)
        self.rejected += self.filter.accepted is False
        if not self.filter.initialized:
            return None
        x = self.filter.x
        position, heading, speed, _ = track_view(self.kinematics, x, self.filter.P)
        last = self.estimate
        if self.kinematics == "unicycle":
            turn_rate = float(x[4])
        else:
            turn_rate = 0.0 if last is None else float(
                wrap_angle(heading - last.heading) / self.period)
        accel = 0.0 if last is None else (speed - float(last.vel[0])) / self.period
        self.estimate = VictimEstimate(
            np.array([*position, heading], dtype=float), np.array([speed, turn_rate, accel]))
        return self.estimate
