"""Attack planners behind one protocol: ``reset(scenario, knowledge)``, ``step(observation)``."""

from mpcattack.planners.base import IdlePlanner, Knowledge, Observation, Planner

__all__ = ["IdlePlanner", "Knowledge", "Observation", "Planner"]
