"""The paper's results (its Sections V and VI), the numbers every study compares against."""

from __future__ import annotations

# The attacks, keyed by (scenario, victim, planner, trap), in
# the scenario's length unit; "horizon" is the paper's step count of the attack.
PAPER = {
    ("paper-sim", "dwa", "sampling-shortest", (5.0, 12.0)): {"horizon": 89, "path_length": 5.52},
    ("paper-sim", "dwa", "sampling-shortest", (-10.0, 15.0)): {"horizon": 296,
                                                               "path_length": 18.35},
    ("paper-sim", "dwa", "sampling-handsoff", (5.0, 12.0)): {"horizon": 169, "active_steps": 20,
                                                             "path_length": 6.56},
    ("paper-sim", "dwa", "sampling-handsoff", (-10.0, 15.0)): {"horizon": 509,
                                                               "active_steps": 78,
                                                               "path_length": 20.43},
    ("paper-sim", "apf", "sampling-shortest", (5.0, 12.0)): {"path_length": 5.13},
    ("paper-sim", "apf", "sampling-shortest", (-10.0, 15.0)): {"path_length": 20.78},
    ("paper-lab-shortest", "apf", "sampling-shortest", (1900.0, 2200.0)): {
        "attack_start": 490, "path_length": 1366, "ideal_path": 1130},
    ("paper-lab-handsoff", "apf", "sampling-handsoff", (1900.0, 2200.0)): {
        "attack_start": 309, "horizon": 1164, "active_steps": 507, "active_ratio": 0.4356},
}
# Algorithm 1 on the lab robots (paper-lab-shortest, 200 samples), in px: the learned detection
# radius (true 600), the goal estimate's error, the mean directional accuracy and the RMSE of
# the predicted one-period displacement.
PAPER_LAB_LEARNING = {"detection_radius_hat": 678.0, "detection_radius_error": 78.0,
                      "goal_error": 73.0, "mda": 0.91, "rmse_position": 160.1}
