"""``sampling-handsoff``: Algorithm 3 of the paper (hands-off attack, sampling).

After the attack starts the attacker stays exactly still whenever the victim keeps going the
right way by itself, and otherwise makes Algorithm 2's sampled move:

* far from the trap, ``d_vt(k) > gamma d_te``: idle if ``d_vt(k) <= d_vt(k-1)`` (line 6);
* near it, ``d_vt(k) <= gamma d_te``: idle if the victim's motion line T_m(p_v) passes within
  delta of the trap, ``d_T(T_m(p_v(k)), p_t) < delta`` (line 12);

and in both cases only if (27b) and (27d), ``eta_1 <= ||p_a - p_v|| <= eta_2``, hold where the
attacker stands, now and for the victim's predicted position at the next sensor instant (an idle
attacker cannot back away from a victim that drives at it). ``d_vt`` is measured on the
filtered victim position.

``idle_rule="alternate"`` (labelled, not Algorithm 3) replaces both criteria by the construction
in the paper's proof of Theorem 5: idle on every other attack decision (the same (27b), (27d)
conditions), so that the proof's premise, that an idle step's impact "does not perish", can be
put to the test on a victim.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from mpcattack.geometry import distance_to_line
from mpcattack.planners.attack import Decision
from mpcattack.planners.sampling_shortest import SamplingShortest
from mpcattack.protocols import PlannerStats

IDLE_RULES = ("algorithm3", "alternate")


class SamplingHandsOff(SamplingShortest):
    name = "sampling-handsoff"

    def __init__(self, trap, seed: int = 0, lead: float = 0.0,
                 idle_rule: str = "algorithm3", shadow: bool = False) -> None:
        super().__init__(trap, seed, lead, shadow)
        if idle_rule not in IDLE_RULES:
            raise ValueError(f"idle_rule: must be one of {', '.join(IDLE_RULES)} "
                             f"(got {idle_rule!r})")
        self.idle_rule = idle_rule
        if idle_rule != "algorithm3":
            self.name = f"{self.name} (idle_rule={idle_rule})"

    def on_reset(self) -> None:
        super().on_reset()
        self.gamma = self.sc.attack.handsoff_gamma
        self.delta = self.sc.attack.arrival_tolerance
        self.eta_max = self.sc.attacker.safety_distance_max
        self.previous: float | None = None  # d_vt(k-1)
        self.idle_decisions = 0
        self.was_idle = False  # the last attack decision (for idle_rule="alternate")

    def stats(self) -> PlannerStats:
        return replace(super().stats(), idle_decisions=self.idle_decisions)

    def stay_still(self, d: Decision) -> bool:
        """Algorithm 3's criteria (lines 6 and 12) for an idle step at decision ``d``, or with
        ``idle_rule="alternate"`` every other decision; (27b) and (27d) in both cases."""
        d_vt = float(self.trap_distance(d.now.position)[0])
        previous, self.previous = self.previous, d_vt
        gaps = np.hypot(*(d.attacker - np.vstack([d.now.position, d.next_pose[:2]])).T)
        if not (np.all(gaps >= self.eta) and np.all(gaps <= self.eta_max)):
            return False
        if self.idle_rule == "alternate":
            return not self.was_idle
        if d_vt > self.gamma * self.d_te:
            return previous is not None and d_vt <= previous
        heading = np.array([np.cos(d.now.heading), np.sin(d.now.heading)])
        return float(distance_to_line(d.now.position, heading, self.trap)) < self.delta

    def attack_move(self, d: Decision) -> NDArray[np.float64]:
        self.was_idle = self.stay_still(d)
        if self.was_idle:
            self.idle_decisions += 1
            return np.zeros(2)
        return super().attack_move(d)
