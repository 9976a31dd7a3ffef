"""Attack planners behind one protocol: ``reset(scenario, knowledge)``, ``step(observation)``.

``make_planner(name, trap, seed)`` builds one by name; a new planner is one module with a class
whose ``name`` is added to ``PLANNERS``.
"""

from __future__ import annotations

from importlib import import_module
from inspect import signature

from numpy.typing import ArrayLike

from mpcattack.errors import InputError
from mpcattack.protocols import IdlePlanner, Knowledge, Observation, Planner, PlannerStats

PLANNERS = {
    "simple": "mpcattack.planners.simple:SimpleAttack",
    "sampling-shortest": "mpcattack.planners.sampling_shortest:SamplingShortest",
    "sampling-handsoff": "mpcattack.planners.sampling_handsoff:SamplingHandsOff",
    "mpc-p1": "mpcattack.planners.mpc_p1:MPCP1",
    "mpc-p2": "mpcattack.planners.mpc_p2:MPCP2",
    "scp-p1": "mpcattack.planners.scp_p1:SCPP1",
    "macro-p2": "mpcattack.planners.macro_p2:MacroP2",
}


def make_planner(name: str, trap: ArrayLike, seed: int = 0, **options) -> Planner:
    """The planner called ``name`` (one of ``PLANNERS``) aiming at ``trap``."""
    if name not in PLANNERS:
        raise InputError(f"--planner: must be one of {', '.join(PLANNERS)} (got {name!r})")
    module, cls = PLANNERS[name].split(":")
    factory = getattr(import_module(module), cls)
    accepted = signature(factory).parameters
    has_kwargs = any(p.kind is p.VAR_KEYWORD for p in accepted.values())
    for key in options:
        if key not in accepted and not has_kwargs:
            raise InputError(f"--{key}: not an option of planner {name}")
    try:
        return factory(trap, seed=seed, **options)
    except (ValueError, TypeError) as exc:  # e.g. "solver: must be one of fatrop, ipopt, sqp"
        raise InputError(f"--{exc}") from None


__all__ = ["PLANNERS", "IdlePlanner", "Knowledge", "Observation", "Planner", "PlannerStats",
           "make_planner"]
