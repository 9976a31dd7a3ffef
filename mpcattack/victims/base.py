"""The loader for ``--victim``; the victim protocol itself lives in :mod:`mpcattack.protocols`.

``Kinematics``, ``Victim`` and ``VictimState`` are re-exported here for existing imports.
"""

from __future__ import annotations

import importlib

from mpcattack.errors import InputError
from mpcattack.protocols import Kinematics, Victim, VictimState

__all__ = ["BUILTIN", "Kinematics", "Victim", "VictimState", "make_victim"]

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
