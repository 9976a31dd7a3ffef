"""From a recorded excitation run to the dataset J of eq. (25), offline.

The victim's record is smoothed trial by trial with the estimation package's RTS smoother;
Q_in and Q_out (eq. 24) come from the smoothed states, D^ and alpha^ are the probes' dated
onsets, the goal is the least-squares intersection of the recorded goal-bound tracks
(Theorem 1). The same samples computed from the true states
form the oracle dataset, the reference for the cost of sensor noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from estimation import estimate_goal
from mpcattack.learning.excitation import ExcitationLog, make_tracker, track_view
from mpcattack.learning.features import q_in, q_out
from mpcattack.scenarios.model import Scenario
from mpcattack.world.trajectory import Trajectory


@dataclass(frozen=True)
class VictimRecord:
    """Victim state per sensor sample (M rows): position (M, 2), heading (M,), velocity state
    (M, 2), acceleration (M,), heading std (M,), trial (M,); NaN where not estimated."""

    position: NDArray[np.float64]
    heading: NDArray[np.float64]
    velocity: NDArray[np.float64]
    accel: NDArray[np.float64]
    heading_std: NDArray[np.float64]
    trial: NDArray[np.int64]


@dataclass(frozen=True)
class Dataset:
    q_in: NDArray[np.float64]  # (n, 6) from estimated states
    q_out: NDArray[np.float64]  # (n, 2)
    q_in_true: NDArray[np.float64]  # (n, 6) from ground truth (oracle)
    q_out_true: NDArray[np.float64]  # (n, 2)
    heading: NDArray[np.float64]  # (n,) estimated heading at each sample
    heading_true: NDArray[np.float64]  # (n,) true heading at each sample
    displacement_true: NDArray[np.float64]  # (n, 2) true victim displacement over T~
    rows: NDArray[np.int64]  # sensor-sample row of each sample
    detection_radius: float
    detection_angle: tuple[float, float]
    goal: NDArray[np.float64]
    goal_covariance: NDArray[np.float64]
    n_tracks: int


def _accel(speed: NDArray, trial: NDArray, period: float) -> NDArray:
    a = np.full_like(speed, np.nan)
    same = trial[1:] == trial[:-1]
    a[1:] = np.where(same, np.diff(speed) / period, np.nan)
    return a


def smoothed_record(traj: Trajectory, scenario: Scenario, kinematics: str) -> VictimRecord:
    """RTS-smoothed victim states at every sensor sample, trial by trial."""
    trial = traj.trial[traj.observation_step]
    m = len(trial)
    position, heading = np.full((m, 2), np.nan), np.full(m, np.nan)
    velocity, std = np.full((m, 2), np.nan), np.full(m, np.nan)
    for t in np.unique(trial):
        rows = np.flatnonzero(trial == t)
        if len(rows) < 4:
            continue
        states, covs = make_tracker(kinematics, scenario).smooth(traj.observation[rows])
        for r, x, P in zip(rows, states, covs, strict=True):
            if np.isfinite(x[0]):
                p, h, _, s = track_view(kinematics, x, P)
                position[r], heading[r], std[r] = p, h, s
                velocity[r] = x[3:5] if kinematics == "unicycle" else x[2:4]
    speed = velocity[:, 0] if kinematics == "unicycle" else np.hypot(*velocity.T)
    accel = _accel(speed, trial, scenario.timing.sensor_period)
    return VictimRecord(position, heading, velocity, accel, std, trial)


def true_record(traj: Trajectory, scenario: Scenario, kinematics: str) -> VictimRecord:
    """The same quantities from ground truth (the oracle)."""
    steps = traj.observation_step
    trial = traj.trial[steps]
    pose = traj.victim_pose[steps]
    control = np.vstack([np.zeros((1, 2)), traj.victim_control])[steps]  # applied before t_k
    speed = control[:, 0] if kinematics == "unicycle" else np.hypot(*control.T)
    return VictimRecord(pose[:, :2], pose[:, 2], control,
                        _accel(speed, trial, scenario.timing.sensor_period),
                        np.zeros(len(steps)), trial)


def build_dataset(
    traj: Trajectory, log: ExcitationLog, scenario: Scenario, kinematics: str
) -> Dataset:
    """Dataset J (eq. 25) of the excitation run ``traj`` whose attacker kept ``log``."""
    est = smoothed_record(traj, scenario, kinematics)
    true = true_record(traj, scenario, kinematics)
    attacker = traj.attacker_position[traj.observation_step]

    def probe_value(kind: str) -> float:
        return next(p.value for p in log.probes if p.kind == kind and p.onset is not None)

    radius = probe_value("approach")
    angle = (probe_value("sweep_low"), probe_value("sweep_high"))
    goal = estimate_goal([traj.observation[a:b] for a, b in log.tracks], robust=True)

    rows = np.array(log.samples, dtype=np.int64)
    rows = rows[rows + 1 < len(est.trial)]
    rows = rows[est.trial[rows] == est.trial[rows + 1]]
    rows = rows[np.isfinite(est.heading[rows]) & np.isfinite(est.heading[rows + 1])
                & np.isfinite(est.accel[rows])]

    def features(rec: VictimRecord, goal_point) -> tuple[NDArray, NDArray]:
        qi = q_in(rec.position[rows], rec.heading[rows], rec.velocity[rows], rec.accel[rows],
                  attacker[rows], goal_point)
        pair = np.stack([rows, rows + 1], axis=1)
        qo = np.vstack([q_out(rec.position[p], rec.heading[p]) for p in pair])
        return qi, qo

    qi, qo = features(est, goal.position)
    qi_t, qo_t = features(true, np.asarray(scenario.victim.goal))
    keep = (qi[:, 4] <= radius) & (qi[:, 5] >= angle[0]) & (qi[:, 5] <= angle[1])  # eq. (25)
    rows = rows[keep]
    return Dataset(
        q_in=qi[keep], q_out=qo[keep], q_in_true=qi_t[keep], q_out_true=qo_t[keep],
        heading=est.heading[rows], heading_true=true.heading[rows],
        displacement_true=true.position[rows + 1] - true.position[rows],
        rows=rows, detection_radius=radius, detection_angle=angle, goal=goal.position,
        goal_covariance=goal.covariance, n_tracks=len(log.tracks),
    )
