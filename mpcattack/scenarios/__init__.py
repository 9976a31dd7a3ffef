"""Scenario files (TOML) loaded into frozen, validated dataclasses; presets ship in the package."""

from mpcattack.geometry import FULL_CIRCLE, is_full_circle
from mpcattack.scenarios.loader import (
    PRESETS,
    apply_overrides,
    list_presets,
    load_scenario,
    parse_scenario,
)
from mpcattack.scenarios.model import (
    APFConfig,
    AttackConfig,
    AttackerConfig,
    DWAConfig,
    LearningConfig,
    Obstacle,
    Scenario,
    SensorConfig,
    Timing,
    VictimConfig,
    sensing,
)

__all__ = [
    "FULL_CIRCLE",
    "APFConfig",
    "AttackConfig",
    "AttackerConfig",
    "DWAConfig",
    "LearningConfig",
    "Obstacle",
    "PRESETS",
    "Scenario",
    "SensorConfig",
    "Timing",
    "VictimConfig",
    "apply_overrides",
    "is_full_circle",
    "list_presets",
    "load_scenario",
    "parse_scenario",
    "sensing",
]
