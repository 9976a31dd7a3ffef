"""Shared fixtures.

``dwa_learning`` runs Algorithm 1 once per test session against the paper-sim DWA victim (about
20 s) so that the attack tests plan through a model learned the honest way, never one read from
``runs/``.
"""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def dwa_learning():
    """``LearningResult`` of ``learn(paper-sim, dwa, n_samples=60, seed=0)``."""
    from mpcattack.learning.runner import learn
    from mpcattack.scenarios import load_scenario
    from mpcattack.victims import make_victim

    return learn(load_scenario("paper-sim"), make_victim("dwa"), n_samples=60, seed=0,
                 progress=False)
