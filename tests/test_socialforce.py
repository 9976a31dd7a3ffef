"""The pysocialforce victim (extra ``victims``) against pysocialforce's own simulator.

The expectations are ``pysocialforce.Simulator`` built here directly, from a TOML config
written out in full, with the same pedestrian state and line obstacles as the adapter's.
"""

from __future__ import annotations

import contextlib
import logging
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from mpcattack.errors import InputError
from mpcattack.protocols import VictimState
from mpcattack.registry import make_victim
from mpcattack.scenarios import load_scenario
from mpcattack.scenarios.model import VictimConfig
from mpcattack.victims.socialforce import SocialForceVictim, disc_segments, pysocialforce
from mpcattack.world.simulator import Simulator

SCENARIO = load_scenario("paper-sim")
VC, DT = SCENARIO.victim, SCENARIO.timing.control_period  # D = 2.5 m, max_speed 0.6 m/s
GOAL = np.array(VC.goal)


@pytest.fixture(scope="module")
def psf() -> ModuleType:
    with contextlib.suppress(InputError):  # import it as the adapter does (see test_logging)
        pysocialforce()
    return pytest.importorskip("pysocialforce")


def victim(config: VictimConfig = VC, dt: float = DT) -> SocialForceVictim:
    v = SocialForceVictim()
    v.reset(config, dt)
    return v


def direct_step(psf: ModuleType, tmp_path: Path, position, velocity, obstacles) -> np.ndarray:
    """One step of pysocialforce's Simulator built from scratch: the velocity after it."""
    D, r = VC.detection_radius, VC.radius
    config = tmp_path / "socialforce.toml"
    config.write_text(
        f"step_width = {DT}\nagent_radius = {r}\nmax_speed_multiplier = 1.3\nresolution = 10.0\n"
        "[scene]\nenable_group = false\n"
        f"[obstacle_force]\nfactor = 10.0\nsigma = {D / 5}\nthreshold = {D - 2 * r}\n")
    state = np.array([[*position, *velocity, *GOAL]], dtype=float)
    sim = psf.Simulator(state, obstacles=disc_segments(obstacles) or None,
                        config_file=str(config))
    return sim.step(1).peds.vel()[0]


def state(position, velocity) -> VictimState:
    return VictimState(np.array(position, dtype=float), 0.0, np.array(velocity, dtype=float))


def at(position, distance: float, bearing_deg: float, radius: float = 0.15) -> list[float]:
    b = np.radians(bearing_deg)
    return [position[0] + distance * np.cos(b), position[1] + distance * np.sin(b), radius]


def test_one_step_equals_pysocialforce_simulator(psf, tmp_path):
    v = victim()
    cruise = VC.max_speed / 1.3  # a pedestrian built directly keeps the first speed's cap
    cases = [  # (position, velocity, obstacles): the start, and a state on the way
        (VC.start, v.start_velocity, [at(VC.start, 1.2, 60.0)]),
        ([3.0, 2.5], cruise * np.array([np.cos(0.3), np.sin(0.3)]),
         [at([3.0, 2.5], 0.9, -40.0), at([3.0, 2.5], 2.0, 80.0, radius=0.8)]),
        ([5.0, 4.0], cruise * np.array([0.6, 0.8]), []),
    ]
    for position, velocity, obstacles in cases:
        got = v.step(state(position, velocity), np.array(obstacles).reshape(-1, 3))
        expected = direct_step(psf, tmp_path, position, velocity, obstacles)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
    assert len(v.sim.peds.ped_states) == 1  # the plot history does not pile up


def test_speed_capped_at_max_speed(psf):
    v, position = victim(), [4.0, 4.0]
    pushed = v.step(state(position, [0.4, 0.2]), np.array([at(position, 0.4, 225.0)]))
    too_fast = v.step(state(position, [2.0, 1.5]), np.zeros((0, 3)))
    for u in (pushed, too_fast):
        assert np.hypot(*u) <= VC.max_speed + 1e-12
    assert np.hypot(*pushed) == pytest.approx(VC.max_speed)  # pushed hard: at the cap


def test_attacker_in_range_changes_velocity_out_of_range_does_not(psf):
    v, position = victim(), [4.0, 4.0]
    s = state(position, v.start_velocity)
    free = v.step(s, np.zeros((0, 3)))
    D = VC.detection_radius
    for bearing in (0.0, 135.0, -90.0, 180.0):  # ahead-left, beside, behind
        near = v.step(s, np.array([at(position, D - 0.3, 45.0 + bearing)]))
        far = v.step(s, np.array([at(position, D + 0.3, 45.0 + bearing)]))
        assert np.hypot(*(near - free)) > 0.01, bearing
        np.testing.assert_array_equal(far, free)
    away = v.step(s, np.array([at(position, 1.0, 135.0)]))  # pushed away from the attacker
    assert np.dot(away - free, [np.cos(np.radians(135)), np.sin(np.radians(135))]) < 0


def test_start_velocity_nonzero_toward_goal(psf):
    v = victim()
    start_velocity = v.sim.peds.vel()[0]
    heading = (GOAL - VC.start) / np.hypot(*(GOAL - VC.start))
    np.testing.assert_allclose(start_velocity, VC.max_speed / 1.3 * heading)
    np.testing.assert_allclose(v.sim.peds.max_speeds, [VC.max_speed])  # not 0: it walks


@pytest.mark.parametrize("dt", [0.1, 0.05])
def test_step_width_equals_dt(psf, dt):
    v = victim(dt=dt)
    assert v.sim.peds.step_width == dt  # not pysocialforce's 0.4 s
    s = state([2.0, 1.0], v.start_velocity)
    u = v.step(s, np.array([at([2.0, 1.0], 1.0, 100.0)]))
    np.testing.assert_allclose(v.sim.peds.pos()[0], s.position + dt * u)  # as the world moves


def test_walks_to_goal_in_the_world(psf):
    run = Simulator(SCENARIO, make_victim("socialforce")).run()
    speed = np.hypot(*run.victim_control.T)
    assert run.meta["outcome"] == "goal"  # not stopped 0.5 m short by pysocialforce
    assert np.median(speed) == pytest.approx(VC.max_speed)
    assert speed.max() <= VC.max_speed + 1e-12


def test_disc_segments_sampled_on_the_boundary(psf):
    for radius in (0.03, 0.15, 0.8, 3.0):
        segments = disc_segments(np.array([[1.0, -2.0, radius]]))
        points = np.vstack(psf.scene.EnvState(segments, 10.0).obstacles)
        assert len(points) == len(segments)  # one point per side: its start vertex
        ring = np.hypot(points[:, 0] - 1.0, points[:, 1] + 2.0)
        np.testing.assert_allclose(ring, max(radius, 0.101 / np.sqrt(3)))
        gaps = np.hypot(*np.diff(np.vstack([points, points[:1]]), axis=0).T)
        assert gaps.min() >= 0.1 and gaps.max() <= 0.125


def test_import_leaves_logging_and_working_directory_alone(psf, tmp_path):
    code = ("import logging; from mpcattack.victims.socialforce import pysocialforce; "
            "pysocialforce(); root = logging.getLogger(); print(root.level, len(root.handlers))")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, check=True)
    assert out.stdout.split() == [str(logging.WARNING), "0"]  # not DEBUG, no handler added
    assert out.stderr == ""  # nothing logged while importing (matplotlib, numba)
    assert list(tmp_path.iterdir()) == []  # no file.log


def test_missing_extra_named(monkeypatch):
    monkeypatch.setitem(sys.modules, "pysocialforce", None)  # as if not installed
    with pytest.raises(InputError, match=r'pip install "mpcattack\[victims\]"'):
        make_victim("socialforce")
