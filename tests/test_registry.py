"""Planners and victims by name (``mpcattack.registry``), including those another installed
package registers by entry point: a fake distribution (a ``*.dist-info`` folder with
``METADATA`` and ``entry_points.txt``, and its module) is put on ``sys.path`` per test."""

from __future__ import annotations

import json
import sys
import textwrap

import numpy as np
import pytest

from mpcattack import registry
from mpcattack.cli import main
from mpcattack.errors import InputError
from mpcattack.planners import PLANNERS, make_planner
from mpcattack.planners.simple import SimpleAttack
from mpcattack.victims import make_victim
from mpcattack.victims.dwa import DWAVictim

MODULE = "somebody_victims_plugin"

PLUGIN = '''
"""A victim and a planner shipped by somebody else's package."""

import numpy as np

from mpcattack.planners.simple import SimpleAttack


class TheirVictim:
    """Holonomic, drives straight at its goal at full speed and ignores obstacles."""

    kinematics = "holonomic"

    def reset(self, config, dt):
        d = np.subtract(config.goal, config.start)
        self.velocity = config.max_speed * d / np.hypot(*d)

    def step(self, state, obstacles):
        return self.velocity.copy()


class TheirPlanner(SimpleAttack):
    name = "their-planner"

    def __init__(self, trap, seed=0, gain=1.0):
        super().__init__(trap, seed)
        self.gain = gain


class NeedsArguments:
    def __init__(self, size):
        self.size = size
'''

ENTRY_POINTS = f"""
[mpcattack.victims]
their-name = {MODULE}:TheirVictim
dwa = {MODULE}:TheirVictim
broken = {MODULE}:Missing
needy = {MODULE}:NeedsArguments

[mpcattack.planners]
their-planner = {MODULE}:TheirPlanner
"""


@pytest.fixture
def somebody_victims(tmp_path, monkeypatch):
    """``pip install somebody-victims``, as far as importlib.metadata can tell."""
    info = tmp_path / "somebody_victims-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: somebody-victims\n"
                                   "Version: 1.0\n")
    (info / "entry_points.txt").write_text(textwrap.dedent(ENTRY_POINTS))
    (tmp_path / f"{MODULE}.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, MODULE, raising=False)
    yield tmp_path
    sys.modules.pop(MODULE, None)


def test_builtin_names_without_plugins():
    assert registry.planner_names()[:len(PLANNERS)] == list(PLANNERS)
    assert registry.victim_names()[:2] == ["dwa", "apf"]
    assert "their-name" not in registry.victim_names()
    assert isinstance(make_victim("dwa"), DWAVictim)
    assert isinstance(make_planner("simple", (5.0, 12.0)), SimpleAttack)


def test_entry_point_victim_is_made_by_name(somebody_victims):
    names = registry.victim_names()
    assert names[:2] == ["dwa", "apf"] and "their-name" in names
    victim = make_victim("their-name")
    assert type(victim).__name__ == "TheirVictim" and victim.kinematics == "holonomic"


def test_builtin_name_wins_over_an_entry_point(somebody_victims):
    assert isinstance(make_victim("dwa"), DWAVictim)
    assert registry.victim_names().count("dwa") == 1


def test_cli_simulates_an_entry_point_victim(somebody_victims, tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["simulate", "paper-sim", "--victim", "their-name", "--json", "--out", str(out)])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert result["victim"] == "their-name" and result["outcome"] == "goal"


def test_entry_point_planner_is_made_by_name_with_its_options(somebody_victims):
    assert registry.planner_names()[-1] == "their-planner"
    planner = make_planner("their-planner", (5.0, 12.0), seed=3, gain=2.0)
    assert type(planner).__name__ == "TheirPlanner" and planner.gain == 2.0
    np.testing.assert_array_equal(planner.trap, [5.0, 12.0])
    with pytest.raises(InputError, match=r"^--horizon: not an option of planner their-planner$"):
        make_planner("their-planner", (5.0, 12.0), horizon=3)


def test_unknown_names_are_one_line_errors_listing_the_known_ones(somebody_victims):
    with pytest.raises(InputError) as victim:
        make_victim("zigzag")
    assert str(victim.value) == ("victim: must be one of dwa, apf, socialforce, their-name, "
                                 "broken, needy or module:Class (got 'zigzag')")
    with pytest.raises(InputError) as planner:
        make_planner("zigzag", (5.0, 12.0))
    assert str(planner.value) == ("--planner: must be one of " + ", ".join(PLANNERS)
                                  + ", their-planner (got 'zigzag')")
    assert "\n" not in str(victim.value) + str(planner.value)


def test_broken_entry_points_are_input_errors(somebody_victims):
    with pytest.raises(InputError, match=r"^victim: cannot load 'broken' from "
                                         rf"{MODULE}:Missing \(entry point of mpcattack"):
        make_victim("broken")
    with pytest.raises(InputError, match=r"^victim: cannot create needy with no arguments"):
        make_victim("needy")


def test_module_class_still_loads_without_registration(somebody_victims):
    victim = make_victim(f"{MODULE}:TheirVictim")
    assert victim.kinematics == "holonomic"
    with pytest.raises(InputError, match=rf"^victim: module '{MODULE}' has no 'Nope'"):
        make_victim(f"{MODULE}:Nope")
