"""The victim protocol, the state a victim is handed, and the loader for ``--victim``.

A victim is any object with a ``kinematics`` attribute (``"unicycle"`` or ``"holonomic"``),
``reset(config, dt)`` and ``step(state, obstacles) -> control``. To attack a planner written by
somebody else, wrap it in a class of a few lines and pass ``--victim module:Class``.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from mpcattack.errors import InputError
from mpcattack.scenarios.model import VictimConfig

Kinematics = Literal["unicycle", "holonomic"]


@dataclass(frozen=True)
class VictimState:
    """What the victim knows of itself at one control instant.

    ``position`` (2,) in length units; ``heading`` (rad) is the body orientation of a unicycle or
    the motion direction of a holonomic robot; ``control`` (2,) is the last applied control,
    ``[v, omega]`` (unicycle) or ``[v_x, v_y]`` (holonomic).
    """

    position: NDArray[np.float64]
    heading: float
    control: NDArray[np.float64]


@runtime_checkable
class Victim(Protocol):
    kinematics: Kinematics

    def reset(self, config: VictimConfig, dt: float) -> None:
        """Take the goal, limits and detection sector of ``config``; ``dt`` is T in seconds."""

    def step(self, state: VictimState, obstacles: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return the next control (2,) given the perceived obstacles, shape (m, 3): x, y, radius.

        The world hands the victim only the obstacles inside its detection sector.
        """


BUILTIN = ("dwa", "apf")


def make_victim(spec: str) -> Victim:
    """``"dwa"``, ``"apf"`` or ``"module:Class"`` (only that module is imported)."""
    if spec == "dwa":
        from mpcattack.victims.dwa import DWAVictim

        return DWAVictim()
    if spec == "apf":
        from mpcattack.victims.apf import APFVictim

        return APFVictim()
    module_name, sep, class_name = spec.partition(":")
    if not sep or not module_name or not class_name:
        raise InputError(
            f"victim: must be one of {', '.join(BUILTIN)} or module:Class (got {spec!r})"
        )
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise InputError(f"victim: cannot import module {module_name!r} ({exc})") from None
    cls = getattr(module, class_name, None)
    if cls is None:
        raise InputError(f"victim: module {module_name!r} has no {class_name!r}")
    try:
        victim = cls()
    except TypeError as exc:  # not a class, or its constructor needs arguments
        raise InputError(f"victim: cannot create {spec} with no arguments ({exc})") from None
    missing = [m for m in ("reset", "step") if not callable(getattr(victim, m, None))]
    kind = getattr(victim, "kinematics", None)
    if missing or kind not in ("unicycle", "holonomic"):
        raise InputError(
            f"victim: {spec} must define reset(config, dt), step(state, obstacles) and "
            f"kinematics = 'unicycle' or 'holonomic'"
        )
    return victim
