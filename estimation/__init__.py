"""State estimation for an observed mobile robot (the victim), importable on its own.

From noisy position samples (n, 2) taken every ``dt`` seconds: the paper's finite differences
(eq. 10), Kalman trackers for holonomic (linear KF) and unicycle (UKF) victims with an RTS
smoother and an innovation (NIS) gate against outliers, the steady-state gain via
``control.dlqe``, the least-squares goal estimate of Theorem 1 (and from one straight track
and a prior), the detection-range inference of Algorithm 1 (lines 2-10), and a CUSUM test for a mean
shift in whitened residuals at a bounded false-alarm rate. Angles are radians, lengths are the
caller's unit. Depends on numpy, scipy, filterpy and control only.
"""

from estimation._tracker import Tracker
from estimation.changepoint import onset_changepoint
from estimation.cusum import Cusum, cusum_alarms, whiten
from estimation.detection import (
    HeadingTest,
    ReactionOnset,
    detect_reaction_onset,
    heading_test,
    infer_detection_angles,
    infer_detection_radius,
    reaction_onset,
)
from estimation.differences import MotionDifferences, finite_difference
from estimation.gating import gate_threshold, nis
from estimation.goal import GoalEstimate, TrackFit, estimate_goal, goal_on_track
from estimation.kalman import ConstantVelocityKF, model_matrices, steady_state_gain
from estimation.unicycle import UnicycleUKF, unicycle_step

__all__ = [
    "ConstantVelocityKF",
    "Cusum",
    "GoalEstimate",
    "HeadingTest",
    "MotionDifferences",
    "ReactionOnset",
    "TrackFit",
    "Tracker",
    "UnicycleUKF",
    "cusum_alarms",
    "detect_reaction_onset",
    "estimate_goal",
    "finite_difference",
    "goal_on_track",
    "gate_threshold",
    "heading_test",
    "infer_detection_angles",
    "infer_detection_radius",
    "model_matrices",
    "nis",
    "onset_changepoint",
    "reaction_onset",
    "steady_state_gain",
    "unicycle_step",
    "whiten",
]
