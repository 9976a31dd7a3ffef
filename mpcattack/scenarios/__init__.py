"""Scenario files (TOML) loaded into frozen, validated dataclasses; presets ship in the package."""

from mpcattack.scenarios.loader import (
    PRESETS,
    apply_overrides,
    list_presets,
    load_scenario,
    parse_scenario,
)
from mpcattack.scenarios.model import (
    FULL_CIRCLE,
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
    is_full_circle,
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
