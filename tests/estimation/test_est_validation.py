"""Bad input raises ValueError naming the argument; `import estimation` stays standalone."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from estimation import (
    ConstantVelocityKF,
    UnicycleUKF,
    detect_reaction_onset,
    estimate_goal,
    finite_difference,
    infer_detection_angles,
    infer_detection_radius,
    steady_state_gain,
)

LINE = np.c_[np.arange(30) * 0.06, np.arange(30) * 0.03]
OTHER = np.c_[np.arange(30) * 0.06, 3.0 - np.arange(30) * 0.05]


def test_import_leaves_mpcattack_out():
    repo = Path(__file__).resolve().parents[2]
    code = "import estimation, sys; assert 'mpcattack' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], cwd=repo, check=True)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (
            lambda: finite_difference(np.zeros((2, 2)), 0.1),
            r"positions: expected shape \(n, 2\) with n >= 3, got \(2, 2\)",
        ),
        (lambda: finite_difference(np.zeros((5, 3)), 0.1), r"positions: expected shape \(n, 2\)"),
        (lambda: finite_difference(np.zeros(6), 0.1), r"positions: expected shape \(n, 2\)"),
        (
            lambda: finite_difference([[0, 0], [1, np.nan], [2, 2]], 0.1),
            "positions: non-finite value in row 1",
        ),
        (lambda: finite_difference([[0, 0], [1, np.inf], [2, 2]], 0.1), "positions: non-finite"),
        (lambda: finite_difference(LINE, 0.0), "dt: expected a finite number > 0"),
        (lambda: finite_difference(LINE, -0.1), "dt: expected a finite number > 0"),
        (lambda: finite_difference(LINE, np.nan), "dt: expected a finite number"),
        (lambda: finite_difference(LINE, "fast"), "dt: expected a number"),
        (lambda: ConstantVelocityKF(0.0, 0.02, 0.1), "dt:"),
        (lambda: ConstantVelocityKF(0.1, 0.0, 0.1), "sigma: expected a finite number > 0"),
        (lambda: ConstantVelocityKF(0.1, -1.0, 0.1), "sigma:"),
        (lambda: ConstantVelocityKF(0.1, 0.02, -0.1), "q: expected a finite number >= 0"),
        (lambda: ConstantVelocityKF(0.1, 0.02, 0.1, model="cj"), "model: expected one of"),
        (lambda: ConstantVelocityKF(0.1, 0.02, 0.1, noise="pink"), "noise: expected one of"),
        (
            lambda: ConstantVelocityKF(0.1, 0.02, 0.1).filter(np.zeros((2, 2))),
            r"Z: expected shape \(n, 2\) with n >= 3, got \(2, 2\)",
        ),
        (lambda: ConstantVelocityKF(0.1, 0.02, 0.1).filter(np.zeros((4, 3))), "Z: expected shape"),
        (
            lambda: ConstantVelocityKF(0.1, 0.02, 0.1).filter([[0, 0], [np.inf, 0], [1, 1]]),
            "Z: non-finite value in row 1",
        ),
        (
            lambda: ConstantVelocityKF(0.1, 0.02, 0.1).filter([[0, 0], [np.nan, 0], [np.nan] * 2]),
            "Z: need at least 2 non-missing measurements",
        ),
        (lambda: ConstantVelocityKF(0.1, 0.02, 0.1).smooth(np.zeros((1, 2))), "Z: expected shape"),
        (lambda: ConstantVelocityKF(0.1, 0.02, 0.1).update([1.0, 2.0, 3.0]), "z: expected"),
        (lambda: ConstantVelocityKF(0.1, 0.02, 0.1).update([1.0, np.inf]), "z: non-finite"),
        (
            lambda: ConstantVelocityKF(0.1, 0.02, 0.1).set_state(np.zeros(3), np.eye(4)),
            r"x: expected shape \(4,\)",
        ),
        (
            lambda: ConstantVelocityKF(0.1, 0.02, 0.1).set_state(np.zeros(4), -np.eye(4)),
            "P: matrix is not positive semi-definite",
        ),
        (lambda: steady_state_gain(0.1, 0.02, 0.0), "q: expected a finite number > 0"),
        (lambda: steady_state_gain(-0.1, 0.02, 0.1), "dt:"),
        (lambda: UnicycleUKF(-0.1, 0.02, 0.1, 0.1), "dt:"),
        (lambda: UnicycleUKF(0.1, 0.0, 0.1, 0.1), "sigma:"),
        (lambda: UnicycleUKF(0.1, 0.02, -1.0, 0.1), "q_v:"),
        (lambda: UnicycleUKF(0.1, 0.02, 0.1, np.nan), "q_omega:"),
        (lambda: UnicycleUKF(0.1, 0.02, 0.1, 0.1).filter(np.zeros((2, 2))), "Z: expected shape"),
        (
            lambda: UnicycleUKF(0.1, 0.02, 0.1, 0.1).filter(LINE[:3] * [1, np.nan]),
            "Z: need at least 3 non-missing",
        ),
        (lambda: estimate_goal([LINE]), "tracks: need at least two non-parallel tracks, got 1"),
        (lambda: estimate_goal(LINE), "tracks: expected a sequence of"),
        (
            lambda: estimate_goal([LINE, np.zeros((2, 2))]),
            r"tracks\[1\]: expected shape \(n, 2\) with n >= 3, got \(2, 2\)",
        ),
        (lambda: estimate_goal([LINE, OTHER * [1, np.nan]]), r"tracks\[1\]: non-finite"),
        (lambda: estimate_goal([LINE, OTHER], order=0), "order: expected an integer >= 1"),
        (
            lambda: estimate_goal([LINE, OTHER[:3]], order=2),
            r"tracks\[1\]: expected shape \(n, 2\) with n >= 4",
        ),
        (lambda: detect_reaction_onset(np.zeros((2, 2)), 0.01), "positions: expected shape"),
        (
            lambda: detect_reaction_onset(LINE[:8], 0.01),
            r"positions: expected shape \(n, 2\) with n >= n_ref \+ 1 = 11",
        ),
        (lambda: detect_reaction_onset(LINE, 0.0), "sigma: expected a finite number > 0"),
        (lambda: detect_reaction_onset(LINE, 0.001, lag=0), "lag: expected an integer >= 1"),
        (lambda: detect_reaction_onset(LINE, 0.001, n_ref=2), "n_ref: expected an integer >= 3"),
        (lambda: detect_reaction_onset(LINE, 0.001, persistence=0), "persistence:"),
        (lambda: detect_reaction_onset(LINE * [1, np.nan], 0.001), "positions: non-finite"),
        (lambda: infer_detection_radius(LINE, LINE[:-1], 0.001), "attacker_positions: expected"),
        (lambda: infer_detection_radius(LINE[:2], LINE[:2], 0.001), "victim_positions: expected"),
        (lambda: infer_detection_angles(LINE, (LINE, LINE), 0.001), "sweep_low: expected a"),
    ],
)
def test_bad_input_raises_value_error_naming_the_argument(call, match):
    with pytest.raises(ValueError, match=match):
        call()
