"""Attack planners behind one protocol: ``reset(scenario, knowledge)``, ``step(observation)``.

``make_planner(name, trap, seed)`` builds one by name (:mod:`mpcattack.registry`, where the
built-in names are listed in ``PLANNERS`` and other packages add theirs by entry point). The
protocol and the data a planner sees live in :mod:`mpcattack.protocols`; both are re-exported
here.
"""

from __future__ import annotations

from mpcattack.protocols import IdlePlanner, Knowledge, Observation, Planner, PlannerStats
from mpcattack.registry import PLANNERS, make_planner, planner_names

__all__ = ["PLANNERS", "IdlePlanner", "Knowledge", "Observation", "Planner", "PlannerStats",
           "make_planner", "planner_names"]
