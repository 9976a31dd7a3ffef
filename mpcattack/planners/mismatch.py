"""Watching the victim for a change during the attack (``attack.detect_mismatch``).

:class:`MismatchMonitor` tests whether the victim still moves as the planner predicts it
through what was learned (f^ with the goal p^_g, D^ and alpha^). It keeps a tracker of its own,
the planner's with the acceleration stds scaled by :data:`QUIET` (the victim is smoother than
the manoeuvres the planner's tracker is tuned to follow, and this one's covariance is not
inflated by them), and predicts the victim ``attack.mismatch_horizon`` sensor periods ahead
through the planner's predictor, against the attacker's positions as they come. The
measured position at the end is compared with the prediction: the residual, in the victim's
frame at the prediction's start (along and across its heading), is whitened
(``estimation.whiten``) by its covariance under the null, the tracker's uncertainty at the
start carried to the end by its motion model plus the sensor noise ``sigma^2 I``. A two-sided
CUSUM per component (``estimation.Cusum``, tuned for a mean shift of ``attack.mismatch_shift``
standard deviations) raises at most ``attack.mismatch_false_alarm`` alarms per tested
prediction in expectation under that null.

Predictions are tested one after another (the next starts where the last ended, the first one
horizon after the tracker initialised), so that the residuals are nearly independent, and
only those over which the attacker left the victim undisturbed (farther than
:data:`FREE_MARGIN` D^ or outside the learned sector): under attack f^'s own error over the
horizon is as large as what a change shows. A goal that moved shows as a persistent residual
across the heading (the victim drives off the predicted path), a changed top speed as one
along it. The test reaches over a horizon because over one sensor period f^'s own error
hides either (docs/decisions/mismatch-monitor.md).

After an alarm the monitor waits for :data:`FIT_SAMPLES` measured sensor instants on which the
victim has been undisturbed for :data:`SETTLE` instants or more (time to turn back to its goal
after an attack) and drives straight (its estimated heading turns by at most
:data:`STRAIGHT_TURN` over them), so that it heads for its goal at its cruising speed, and
re-estimates from the last of them:

* the goal: on the line fitted to the measured positions there, the point closest to the
  known goal (``estimation.goal_on_track``: one straight track gives the goal's direction,
  the known goal its distance), adopted when it lies ahead of the victim and its bearing from
  the victim differs from the known goal's by more than :data:`GOAL_BEARING_TOL`;
* the top speed: the median estimated speed there, adopted when it differs from the
  reference (the cruising speed before the alarm's onset, or the last adopted value) by more
  than :data:`SPEED_TOL` of it.

The planner then plans with the new knowledge (``AttackPlanner.adopt``). f^ itself is not
re-learned during the run.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from estimation import Cusum, goal_on_track, whiten
from mpcattack.geometry import in_detection_area, wrap_angle
from mpcattack.model.prediction import BatchPredictor
from mpcattack.scenarios.model import Scenario
from mpcattack.tracking import VictimTracker

QUIET = 0.1  # the monitor's tracker: the planner's acceleration stds times this
FREE_MARGIN = 1.1  # D^: an attacker farther than this leaves the victim undisturbed
SETTLE = 20  # sensor instants undisturbed before the victim is taken to head for its goal
STRAIGHT_TURN = 0.05  # rad: a victim whose heading turns less over the fit drives straight
FIT_SAMPLES = 10  # undisturbed, straight sensor instants after an alarm to re-estimate from
GOAL_BEARING_TOL = np.radians(5.0)  # rad: a goal estimate this close in bearing changes nothing
SPEED_TOL = 0.1  # relative: a cruising speed this close to the reference changes nothing
HISTORY = 600  # sensor instants of the victim's estimated path kept


@dataclass(frozen=True)
class Reestimate:
    """What an alarm's re-estimate changed: the new ``goal`` (2,) and ``max_speed``
    (length/s), each None when it stays; ``start`` (2,) where the victim's straight track
    toward the goal began (the first instant the re-estimate used)."""

    goal: NDArray[np.float64] | None
    max_speed: float | None
    start: NDArray[np.float64]


@dataclass
class _Window:
    """A prediction under test: the victim's predicted ``pose`` (3,) and ``vel`` (3,), the
    ``heading`` (rad) estimated at its start, the covariance ``cov`` (2, 2, length^2) of the
    measured position against it, the sensor periods ``left`` until it is tested, and whether
    the attacker ``disturbed`` the victim on the way (then it is not tested)."""

    pose: NDArray[np.float64]
    vel: NDArray[np.float64]
    heading: float
    cov: NDArray[np.float64]
    left: int
    disturbed: bool


@dataclass(frozen=True)
class _Sample:
    step: int
    measured: NDArray[np.float64]  # (2,), NaN when lost
    heading: float  # rad, estimated
    speed: float  # length/s, estimated
    settled: bool  # undisturbed for SETTLE instants or more


class MismatchMonitor:
    """The CUSUM over the prediction residuals and the re-estimate after its alarms (see the
    module docstring), for a victim of ``kinematics`` in ``scenario`` (its ``attack`` options,
    sensor and trackers), with the learned detection area: ``radius`` D^ (length) and
    ``angle`` alpha^ (rad)."""

    def __init__(self, scenario: Scenario, kinematics: str, radius: float,
                 angle: tuple[float, float]) -> None:
        a, learning = scenario.attack, scenario.learning
        quiet = replace(scenario, learning=replace(
            learning, tracker_accel=QUIET * learning.tracker_accel,
            tracker_yaw_accel=QUIET * learning.tracker_yaw_accel))
        self.tracker = VictimTracker(kinematics, quiet)
        self.test = Cusum(a.mismatch_shift, a.mismatch_false_alarm, dim=2)
        self.horizon = a.mismatch_horizon
        self.sigma = self.tracker.filter.sigma
        self.radius, self.angle = radius, angle
        self.goal_tolerance = scenario.victim.goal_tolerance
        self.history: deque[_Sample] = deque(maxlen=HISTORY)
        self.fed: deque[int] = deque(maxlen=HISTORY)  # the steps of the residuals tested
        self._window: _Window | None = None
        self._free = False  # the attacker leaves the victim undisturbed at the last instant
        self._tracked = 0  # sensor instants since the tracker initialised
        self._free_run = 0  # sensor instants undisturbed in a row
        self.alarm_steps: list[int] = []
        self.pending: int | None = None  # the step of the alarm awaiting its re-estimate
        self.onset_step: int | None = None  # the estimated start of that alarm's change
        self.goal_reestimates = self.speed_reestimates = 0
        self.reference_speed: float | None = None  # the last adopted top speed

    def observe(self, step: int, z: NDArray[np.float64] | None, attacker: NDArray[np.float64],
                goal: NDArray[np.float64]) -> Reestimate | None:
        """Take the sensor instant ``step``: the measurement ``z`` (2,) (None or NaN: lost),
        tested against a prediction that ends here, and whether the attacker at
        ``attacker`` (2,) leaves the victim undisturbed; a pending re-estimate starts from
        the known ``goal`` (2,). Returns what a completed re-estimate changed, or None."""
        now = self.tracker.update(z)
        measured = (np.asarray(z, dtype=float) if self.tracker.filter.accepted  # not gated out
                    else np.full(2, np.nan))
        w = self._window
        if w is not None and w.left == 0:
            self._window = None
            if not (w.disturbed or np.isnan(measured[0])):
                self._test(step, measured, w)
        if now is None:
            return None
        self._tracked += 1
        free = not bool(in_detection_area(attacker, now.position, now.heading,
                                          FREE_MARGIN * self.radius, self.angle))
        self._free = free
        self._free_run = self._free_run + 1 if free else 0
        if self._window is not None:
            self._window.disturbed |= not free
        self.history.append(_Sample(step, measured, now.heading, float(now.vel[0]),
                                    self._free_run >= SETTLE))
        return self._reestimate(goal) if self.pending is not None else None

    def roll(self, predictor: BatchPredictor, attacker: NDArray[np.float64]) -> None:
        """Carry the prediction under test one sensor period on, through ``predictor``
        against the attacker where it is now (2,); a new one starts from the monitor's
        estimate of the victim."""
        now = self.tracker.estimate
        if now is None or self._tracked < self.horizon:  # the tracker still settles
            return
        w = self._window
        if w is None:
            carried = self.tracker.filter.prediction_covariance(self.horizon,
                                                                process_noise=False)
            w = self._window = _Window(now.pose.copy(), now.vel.copy(), now.heading,
                                       carried[:2, :2] + self.sigma**2 * np.eye(2),
                                       self.horizon,
                                       disturbed=not self._free)
        nxt_pose, nxt_vel = predictor.step(w.pose, w.vel, attacker)
        w.pose, w.vel = nxt_pose[0], nxt_vel[0]
        w.left -= 1

    def restart(self) -> None:
        """Drop the prediction under way (what it was made with has changed)."""
        self._window = None

    def _test(self, step: int, z: NDArray[np.float64], w: _Window) -> None:
        """The residual of ``z`` against the window's prediction, in the victim's frame at the
        window's start, whitened and fed to the CUSUM; an alarm awaits its re-estimate."""
        c, s = np.cos(w.heading), np.sin(w.heading)
        rot = np.array([[c, -s], [s, c]])  # body -> world
        y = rot.T @ (z - w.pose[:2])
        self.fed.append(step)
        if self.test.update(whiten(y, rot.T @ w.cov @ rot)):
            self.alarm_steps.append(step)
            if self.pending is None:  # later alarms of the same change wait with it
                self.pending = step
                back = self.test.n - 1 - int(self.test.onset)  # residuals since the onset's
                self.onset_step = self.fed[max(len(self.fed) - 1 - back, 0)]

    def _reestimate(self, goal: NDArray[np.float64]) -> Reestimate | None:
        """The re-estimate once enough undisturbed instants on a straight track follow the
        alarm (None until then, and when it changes nothing)."""
        after = [h for h in self.history
                 if h.step >= self.pending and h.settled and not np.isnan(h.measured[0])]
        if len(after) < FIT_SAMPLES:
            return None
        fit = after[-FIT_SAMPLES:]
        if abs(float(wrap_angle(fit[-1].heading - fit[0].heading))) > STRAIGHT_TURN:
            return None  # still turning
        positions = np.array([h.measured for h in fit])
        try:
            new_goal = goal_on_track(positions, goal)
        except ValueError:  # not spread along a direction: the victim stands
            return None
        self.pending = None
        here = positions[-1]
        turn = wrap_angle(np.arctan2(*(new_goal - here)[::-1]) - np.arctan2(*(goal - here)[::-1]))
        ahead = float((new_goal - here) @ (positions[-1] - positions[0])) > 0
        moved = float(np.hypot(*(new_goal - goal))) > self.goal_tolerance
        changed_goal = (new_goal if ahead and moved and abs(float(turn)) > GOAL_BEARING_TOL
                        else None)
        speed = float(np.median([h.speed for h in fit]))
        reference = self.reference_speed
        if reference is None:
            before = [h.speed for h in self.history
                      if h.settled and (self.onset_step is None or h.step < self.onset_step)]
            reference = float(np.median(before)) if before else None
        changed_speed = (speed if reference is not None
                         and abs(speed - reference) > SPEED_TOL * reference else None)
        self.goal_reestimates += changed_goal is not None
        self.speed_reestimates += changed_speed is not None
        if changed_speed is not None:
            self.reference_speed = changed_speed
        if changed_goal is None and changed_speed is None:
            return None
        return Reestimate(changed_goal, changed_speed, positions[0])
