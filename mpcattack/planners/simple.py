"""``simple``: the paper's rough attack (Fig. 9b), a baseline that knows f^ but not the trap.

Once the attacker is in the victim's sector it predicts the victim's next move through f^ and
runs in that direction at its full speed mu, every decision, so that it keeps pushing the victim
to one side (the side away from the trap's opposite, as the pre-attack position puts it there).
It does not wait for the entry point: the attack starts at once.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mpcattack.planners.attack import AttackPlanner, Decision


class SimpleAttack(AttackPlanner):
    name = "simple"
    start_rule = "immediate"

    def attack_move(self, d: Decision) -> NDArray[np.float64]:
        if not self.in_sector(d.next_pose, d.attacker):
            return self.reenter(d)
        pose, _ = self.predictor.step(d.next_pose, d.next_vel, d.attacker)
        motion = pose[0, :2] - d.next_pose[:2]
        norm = float(np.hypot(*motion))
        return np.zeros(2) if norm < 1e-12 else self.mu * motion / norm
