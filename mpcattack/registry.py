"""Planners and victims by name: the built-in ones and those other packages register.

Another package makes a planner or a victim available by name through an entry point in the
group ``mpcattack.planners`` or ``mpcattack.victims``, e.g. in its ``pyproject.toml``::

    [project.entry-points."mpcattack.victims"]
    their-name = "their_package.victims:TheirVictim"

Once that package is installed, ``--victim their-name`` (and ``make_victim("their-name")``)
works; a planner so registered is accepted by ``--planner`` and ``make_planner``. A built-in
name wins over an entry point of the same name. A victim can also be named ``module:Class``
without any registration (only that module is imported). Nothing is imported until a name is
asked for.
"""

from __future__ import annotations

import importlib
from importlib.metadata import EntryPoint, entry_points
from inspect import signature
from typing import Any

from numpy.typing import ArrayLike

from mpcattack.errors import InputError
from mpcattack.protocols import AttackingPlanner, Victim

PLANNER_GROUP = "mpcattack.planners"
VICTIM_GROUP = "mpcattack.victims"

# the built-in planners and victims, "name": "module:Class"
PLANNERS = {
    "simple": "mpcattack.planners.simple:SimpleAttack",
    "sampling-shortest": "mpcattack.planners.sampling_shortest:SamplingShortest",
    "sampling-handsoff": "mpcattack.planners.sampling_handsoff:SamplingHandsOff",
    "mpc-p1": "mpcattack.planners.mpc_p1:MPCP1",
    "mpc-p2": "mpcattack.planners.mpc_p2:MPCP2",
    "scp-p1": "mpcattack.planners.scp_p1:SCPP1",
    "macro-p2": "mpcattack.planners.macro_p2:MacroP2",
}
VICTIMS = {
    "dwa": "mpcattack.victims.dwa:DWAVictim",
    "apf": "mpcattack.victims.apf:APFVictim",
    "socialforce": "mpcattack.victims.socialforce:SocialForceVictim",  # extra "victims"
}


def _registered(group: str, builtin: dict[str, str]) -> dict[str, str | EntryPoint]:
    """The built-in names, then the entry points of ``group`` not shadowed by one (the first
    of equal names wins)."""
    found: dict[str, str | EntryPoint] = dict(builtin)
    for ep in entry_points(group=group):
        found.setdefault(ep.name, ep)
    return found


def planner_names() -> list[str]:
    """Every planner name ``make_planner`` accepts: the built-in ones, then registered ones."""
    return list(_registered(PLANNER_GROUP, PLANNERS))


def victim_names() -> list[str]:
    """Every victim name ``make_victim`` accepts besides ``module:Class``."""
    return list(_registered(VICTIM_GROUP, VICTIMS))


def _load(target: str | EntryPoint, field: str, name: str) -> Any:
    """The object ``target`` ("module:Class" or an entry point) names."""
    if isinstance(target, EntryPoint):
        try:
            return target.load()
        except (ImportError, AttributeError) as exc:
            raise InputError(f"{field}: cannot load {name!r} from {target.value} "
                             f"(entry point of {target.group}: {exc})") from None
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


def planner_class(name: str) -> Any:
    """The class (or factory) of the planner called ``name``."""
    known = _registered(PLANNER_GROUP, PLANNERS)
    if name not in known:
        raise InputError(f"--planner: must be one of {', '.join(known)} (got {name!r})")
    return _load(known[name], "--planner", name)


def option_names(factory: Any) -> set[str] | None:
    """The options (keywords besides ``trap`` and ``seed``) a planner takes, None if any:
    the factory's ``option_names()`` when it has one, else its signature's."""
    if callable(getattr(factory, "option_names", None)):
        return set(factory.option_names())
    params = signature(factory).parameters
    if any(p.kind is p.VAR_KEYWORD for p in params.values()):
        return None
    return set(params) - {"trap", "seed"}


def make_planner(name: str, trap: ArrayLike, seed: int = 0, **options) -> AttackingPlanner:
    """The planner called ``name`` (one of :func:`planner_names`) aiming at ``trap``; an
    option it does not take, or a bad value, is an ``InputError`` named ``--KEY``."""
    factory = planner_class(name)
    accepted = option_names(factory)
    for key in options:
        if accepted is not None and key not in accepted:
            raise InputError(f"--{key}: not an option of planner {name}")
    try:
        return factory(trap, seed=seed, **options)
    except (ValueError, TypeError) as exc:  # e.g. "solver: must be one of fatrop, ipopt, sqp"
        raise InputError(f"--{exc}") from None


def make_victim(spec: str) -> Victim:
    """A victim by name (one of :func:`victim_names`) or ``"module:Class"`` (only that module
    is imported), created with no arguments and checked against the victim protocol."""
    known = _registered(VICTIM_GROUP, VICTIMS)
    if spec in known:
        cls = _load(known[spec], "victim", spec)
    else:
        module_name, sep, class_name = spec.partition(":")
        if not sep or not module_name or not class_name:
            raise InputError(
                f"victim: must be one of {', '.join(known)} or module:Class (got {spec!r})")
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


__all__ = ["PLANNERS", "PLANNER_GROUP", "VICTIMS", "VICTIM_GROUP", "make_planner",
           "make_victim", "option_names", "planner_class", "planner_names", "victim_names"]
