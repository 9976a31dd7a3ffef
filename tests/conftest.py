"""Shared fixtures.

``dwa_learning`` runs Algorithm 1 once per test session against the paper-sim DWA victim (about
20 s) so that the attack tests plan through a model learned the honest way, never one read from
``runs/``.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def load_study(name: str):
    """The module ``studies/<name>.py`` (the studies are scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "studies" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up here
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def dwa_learning():
    """``LearningResult`` of ``learn(paper-sim, dwa, n_samples=60, seed=0)``."""
    from mpcattack.learning.runner import learn
    from mpcattack.scenarios import load_scenario
    from mpcattack.victims import make_victim

    return learn(load_scenario("paper-sim"), make_victim("dwa"), n_samples=60, seed=0,
                 progress=False)
