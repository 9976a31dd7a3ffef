"""From a recorded excitation run to the dataset J of eq. (25), offline.

The victim's record is smoothed trial by trial with the estimation package's RTS smoother;
Q_out (eq. 24) comes from the smoothed states, and so does Q_in for a unicycle. A holonomic
robot's Q_in is what the attacker's online tracker reported at the time (``online_record``),
as during an attack: its turn rate and acceleration are differences of filtered velocities,
much noisier online than smoothed, and a model fitted on smoothed ones reads the online ones
wrong (docs/decisions/holonomic-sensing.md). D^ and alpha^ are the probes' dated onsets, the
goal is the least-squares intersection of the recorded goal-bound tracks (Theorem 1). The same
samples computed from the true states form the oracle dataset, the reference for the cost of
sensor noise.

A faulty sensor's record holds NaN rows where samples were lost and outliers among the rest:
the smoother predicts through the gaps (the smoothed states fill them) and its gate (with
``sensor.gate_probability``) leaves the outliers out, and so does the goal estimate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimation import estimate_goal, finite_difference
from mpcattack.errors import LearningFailed
from mpcattack.geometry import FULL_CIRCLE, wrap_angle
from mpcattack.learning.excitation import ExcitationLog
from mpcattack.model.features import q_in, q_out
from mpcattack.scenarios.model import Scenario
from mpcattack.tracking import VictimTracker, make_tracker, track_view
from mpcattack.world.trajectory import Trajectory

MIN_TRACK = 5  # fused samples a goal-bound track needs to enter the goal estimate


@dataclass(frozen=True)
class VictimRecord:
    """Victim state per sensor sample (M rows): position (M, 2), heading (M,), velocity state
    (M, 2), acceleration (M,), heading std (M,), trial (M,); NaN where not estimated;
    ``rejected`` (M,) the rows whose measurement the smoother's gate left out (None: not
    smoothed)."""

    position: NDArray[np.float64]
    heading: NDArray[np.float64]
    velocity: NDArray[np.float64]
    accel: NDArray[np.float64]
    heading_std: NDArray[np.float64]
    trial: NDArray[np.int64]
    rejected: NDArray[np.bool_] | None = None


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


def _rate(values: NDArray, trial: NDArray, period: float, angular: bool = False) -> NDArray:
    """Backward difference per sensor period within each trial (NaN at a trial's start)."""
    d = np.diff(values)
    if angular:
        d = wrap_angle(d)
    rate = np.full_like(values, np.nan)
    rate[1:] = np.where(trial[1:] == trial[:-1], d / period, np.nan)
    return rate


def _record(position, heading, speed, turn_rate, std, trial, period,
            rejected=None) -> VictimRecord:
    """Velocity state ``[speed, turn rate]`` for both kinematics: frame-invariant, so the model
    does not depend on where in the world the victim is (the paper's v_x, v_y would)."""
    if turn_rate is None:
        turn_rate = _rate(heading, trial, period, angular=True)
    velocity = np.column_stack([speed, turn_rate])
    return VictimRecord(position, heading, velocity, _rate(speed, trial, period), std, trial,
                        rejected)


def _motion(position: NDArray, trial: NDArray, period: float) -> tuple[NDArray, NDArray]:
    """Eq. (10) trial by trial on the finite rows of ``position`` (M, 2): the heading (M,) and
    speed (M,) of the motion over the last sensor period; NaN where there is none."""
    heading, speed = np.full(len(trial), np.nan), np.full(len(trial), np.nan)
    for t in np.unique(trial):
        ok = np.flatnonzero((trial == t) & np.isfinite(position[:, 0]))
        if len(ok) >= 3:
            fd = finite_difference(position[ok], period)
            heading[ok], speed[ok] = wrap_angle(fd.theta), fd.v
    return heading, speed


def smoothed_record(traj: Trajectory, scenario: Scenario, kinematics: str) -> VictimRecord:
    """RTS-smoothed victim states at every sensor sample, trial by trial.

    A unicycle's heading, speed and turn rate are the UKF smoother's. A holonomic robot's motion
    can change direction within one period, which a smoother spreads over both neighbours; its
    state is therefore eq. (10) applied to the smoothed positions (heading = direction of the
    last period's motion), the same definition its ground truth has.
    """
    trial = traj.trial[traj.observation_step]
    m = len(trial)
    period = scenario.timing.sensor_period
    position, heading = np.full((m, 2), np.nan), np.full(m, np.nan)
    speed, omega, std = np.full(m, np.nan), np.full(m, np.nan), np.full(m, np.nan)
    rejected = np.zeros(m, dtype=bool)
    for t in np.unique(trial):
        rows = np.flatnonzero(trial == t)
        if np.isfinite(traj.observation[rows, 0]).sum() < 4:
            continue
        smoother = make_tracker(kinematics, scenario, offline=True)
        states, covs = smoother.smooth(traj.observation[rows])
        rejected[rows] = smoother.rejected
        for r, x, P in zip(rows, states, covs, strict=True):
            if np.isfinite(x[0]):
                position[r], heading[r], speed[r], std[r] = track_view(kinematics, x, P)
                if kinematics == "unicycle":
                    omega[r] = x[4]
    if kinematics == "holonomic":
        heading, speed = _motion(position, trial, period)
    turn_rate = omega if kinematics == "unicycle" else None
    return _record(position, heading, speed, turn_rate, std, trial, period, rejected)


def online_record(traj: Trajectory, scenario: Scenario, kinematics: str) -> VictimRecord:
    """The victim states the attacker's online tracker reports at every sensor sample
    (``tracking.VictimTracker``, restarted at each trial, as during an attack)."""
    trial = traj.trial[traj.observation_step]
    m = len(trial)
    position, heading = np.full((m, 2), np.nan), np.full(m, np.nan)
    velocity, accel = np.full((m, 2), np.nan), np.full(m, np.nan)
    for t in np.unique(trial):
        tracker = VictimTracker(kinematics, scenario)
        for r in np.flatnonzero(trial == t):
            est = tracker.update(traj.observation[r])
            if est is not None:
                position[r], heading[r] = est.pose[:2], est.pose[2]
                velocity[r], accel[r] = est.vel[:2], est.vel[2]
    return VictimRecord(position, heading, velocity, accel, np.full(m, np.nan), trial)


def input_record(traj: Trajectory, scenario: Scenario, kinematics: str,
                 smoothed: VictimRecord) -> VictimRecord:
    """Where Q_in comes from: the online record for a holonomic robot, ``smoothed`` for a
    unicycle (whose UKF carries the turn rate as a state)."""
    return online_record(traj, scenario, kinematics) if kinematics == "holonomic" else smoothed


def true_record(traj: Trajectory, scenario: Scenario, kinematics: str) -> VictimRecord:
    """The same quantities from ground truth (the oracle). A holonomic robot's heading is, as
    in its estimate, the direction of its motion over the last sensor period (eq. 10): when
    that period spans several control steps, the last control's direction is another quantity
    (on paper-lab-shortest's J, seed 0, their heading changes have the same sign on 90 % of the
    samples)."""
    steps = traj.observation_step
    trial = traj.trial[steps]
    pose = traj.victim_pose[steps]
    control = np.vstack([np.zeros((1, 2)), traj.victim_control])[steps]  # applied before t_k
    period = scenario.timing.sensor_period
    if kinematics == "unicycle":
        heading, speed, turn_rate = pose[:, 2], control[:, 0], control[:, 1]
    else:  # eq. (10) on the true positions, as the estimate is defined (smoothed_record)
        (heading, speed), turn_rate = _motion(pose[:, :2], trial, period), None
    return _record(pose[:, :2], heading, speed, turn_rate, np.zeros(len(steps)), trial, period)


def _usable(rec: VictimRecord, rows: NDArray[np.int64],
            inputs: VictimRecord | None = None) -> NDArray[np.int64]:
    """The sensor rows whose state and next state are both estimated, within one trial (and
    whose state ``inputs`` holds, when the inputs come from another record)."""
    rows = rows[rows + 1 < len(rec.trial)]
    rows = rows[rec.trial[rows] == rec.trial[rows + 1]]
    inputs = rec if inputs is None else inputs
    return rows[np.isfinite(rec.heading[rows]) & np.isfinite(rec.heading[rows + 1])
                & np.isfinite(inputs.heading[rows]) & np.isfinite(inputs.accel[rows])]


def _samples(rec: VictimRecord, rows: NDArray[np.int64], attacker: NDArray,
             goal: ArrayLike, inputs: VictimRecord | None = None) -> tuple[NDArray, NDArray]:
    """Q_in (n, 6) at ``rows`` (from ``inputs``, default ``rec``) and Q_out (n, 2) from each
    row to the next (from ``rec``)."""
    src = rec if inputs is None else inputs
    qi = q_in(src.position[rows], src.heading[rows], src.velocity[rows], src.accel[rows],
              attacker[rows], goal)
    qo = [q_out(rec.position[[r, r + 1]], rec.heading[[r, r + 1]]) for r in rows]
    return qi, np.vstack(qo) if qo else np.empty((0, 2))


def in_learned_sector(qi: NDArray, radius: float, angle: tuple[float, float]) -> NDArray:
    """Eq. (25)'s rule: the samples (rows of Q_in) whose attacker is within ``radius`` and the
    bearings ``angle`` (rad) of the victim's heading."""
    return (qi[:, 4] <= radius) & (qi[:, 5] >= angle[0]) & (qi[:, 5] <= angle[1])


def episode_samples(traj: Trajectory, scenario: Scenario, kinematics: str,
                    radius: float, angle: tuple[float, float],
                    goal: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Q_in (n, 6), Q_out (n, 2) of any recorded run (an attack episode, say), built as J is:
    from the RTS-smoothed sensor record, at every sensor instant whose attacker lies in the
    learned sector (``radius`` D^, ``angle`` alpha^ in rad), with the estimated ``goal``."""
    est = smoothed_record(traj, scenario, kinematics)
    inputs = input_record(traj, scenario, kinematics, est)
    rows = _usable(est, np.arange(len(est.trial), dtype=np.int64), inputs)
    qi, qo = _samples(est, rows, traj.attacker_position[traj.observation_step], goal, inputs)
    keep = in_learned_sector(qi, radius, angle)
    return qi[keep], qo[keep]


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
    if any(p.kind == "behind" and p.onset is not None for p in log.probes):
        angle = FULL_CIRCLE  # sensed from behind: no angle boundary
    else:
        angle = (probe_value("sweep_low"), probe_value("sweep_high"))
    fused = np.isfinite(traj.observation[:, 0]) & ~est.rejected
    tracks = [traj.observation[a:b][fused[a:b]] for a, b in log.tracks]
    try:
        goal = estimate_goal([z for z in tracks if len(z) >= MIN_TRACK], robust=True)
    except ValueError as exc:  # too few goal-bound tracks, or only parallel ones
        raise LearningFailed(f"goal estimate p^_g: {exc}") from None

    inputs = input_record(traj, scenario, kinematics, est)
    rows = _usable(est, np.array(log.samples, dtype=np.int64), inputs)
    qi, qo = _samples(est, rows, attacker, goal.position, inputs)
    qi_t, qo_t = _samples(true, rows, attacker, np.asarray(scenario.victim.goal))
    keep = in_learned_sector(qi, radius, angle)
    rows = rows[keep]
    return Dataset(
        q_in=qi[keep], q_out=qo[keep], q_in_true=qi_t[keep], q_out_true=qo_t[keep],
        heading=est.heading[rows], heading_true=true.heading[rows],
        displacement_true=true.position[rows + 1] - true.position[rows],
        rows=rows, detection_radius=radius, detection_angle=angle, goal=goal.position,
        goal_covariance=goal.covariance, n_tracks=len(log.tracks),
    )
