"""The planner protocol and the data a planner sees.

A planner never sees the true victim: only what the attacker learned (:class:`Knowledge`) and
what its sensor reports each control step (:class:`Observation`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from mpcattack.scenarios.model import Scenario


@dataclass(frozen=True)
class Observation:
    """One control instant as the attacker sees it.

    ``measurement`` is the noisy victim position (2,) at sensor instants and ``None`` between
    them; ``attacker_position`` (2,) is the attacker's own (exact) position; ``trial`` counts
    the victim's restarts from its start (visible to the attacker: the victim is put back).
    """

    step: int
    time: float  # s
    measurement: NDArray[np.float64] | None
    attacker_position: NDArray[np.float64]
    trial: int = 0


@dataclass(frozen=True)
class Knowledge:
    """What the attacker has learned of the victim (all estimates, never ground truth unless
    ``oracle`` is set, which studies must label)."""

    goal: NDArray[np.float64] | None = None  # p^_g (2,)
    detection_radius: float | None = None  # D^
    detection_angle: tuple[float, float] | None = None  # alpha^ (rad)
    model: Any = None  # f^, the learned avoidance model
    oracle: bool = False
    predictor: Any = None  # replaces the surrogate's one-step prediction (VictimOracle: studies)


@runtime_checkable
class Planner(Protocol):
    name: str

    def reset(self, scenario: Scenario, knowledge: Knowledge) -> None: ...

    def step(self, observation: Observation) -> NDArray[np.float64]:
        """Attacker velocity command (2,), length/s; the world clips it to mu and eta."""


class IdlePlanner:
    """The attacker stays where it is."""

    name = "idle"

    def reset(self, scenario: Scenario, knowledge: Knowledge) -> None:
        pass

    def step(self, observation: Observation) -> NDArray[np.float64]:
        return np.zeros(2)
