"""A victim written by others: one pedestrian of PySocialForce (the extended social force model
of Helbing and Molnar 1998 and Moussaid et al. 2010; ``pip install "mpcattack[victims]"``).

:class:`SocialForceVictim` is the adapter to the victim protocol. Each step it hands
pysocialforce the pedestrian's state from the world (position, velocity = the last control,
goal) and the perceived discs as line obstacles, lets ``pysocialforce.Simulator`` step once and
returns the pedestrian's new velocity ``[v_x, v_y]``. The choices, and why:

- **Discs as line obstacles**, a polygon on each disc's boundary (:func:`disc_segments`), not as
  pedestrians standing still: pysocialforce's pedestrian force treats a pedestrian as a point
  with a velocity (it would ignore a disc's radius, and the world does not tell the victim the
  attacker's velocity), while its obstacle force pushes the pedestrian away from each sampled
  point of an obstacle within its ``threshold``, so a disc's size counts.
- **The range is D**: the obstacle force reacts to boundary points within the detection radius
  of the victim's centre (``threshold``), and decays over ``D / 5`` (``sigma``): with
  pysocialforce's 0.2 m it would be felt within about 1.5 m only, and Algorithm 1's D^ (the
  reaction's onset) would not measure D. The world hands the victim what lies within D anyway.
- **A nonzero start velocity**: pysocialforce takes a pedestrian's maximum speed as 1.3 times
  the speed of its first state (a pedestrian created at rest never moves), so it is created
  walking toward the goal at ``max_speed / 1.3``; its speed cap is then ``max_speed``.
- **step_width = dt**: pysocialforce steps by a top-level ``step_width`` of its config (0.4 s
  when absent; the one under ``[scene]`` is not read), set here to the world's T.
- pysocialforce stops a pedestrian 0.5 m before its goal; it is given its goal 0.5 m further on
  the same line, so that it walks on until the world's goal tolerance.
"""

from __future__ import annotations

import io
import logging
from types import ModuleType
from typing import Any
from unittest import mock

import numpy as np
from numpy.typing import NDArray

from mpcattack.errors import InputError
from mpcattack.protocols import VictimState
from mpcattack.scenarios.model import VictimConfig

SPACING = 0.1  # length: pysocialforce samples a line obstacle every 1 / resolution
MULTIPLIER = 1.3  # pysocialforce's max speed / first speed of a pedestrian
ARRIVED = 0.5  # length: pysocialforce stops a pedestrian this close to its goal


class SocialForceVictim:
    """One pysocialforce pedestrian walking to the victim's goal (holonomic)."""

    name = "socialforce"
    kinematics = "holonomic"

    def __init__(self) -> None:
        pysocialforce()  # fails at once, naming the extra, when it is not installed

    def reset(self, config: VictimConfig, dt: float) -> None:
        psf, D, r = pysocialforce(), config.detection_radius, config.radius
        self.goal, self.max_speed = np.asarray(config.goal, dtype=float), config.max_speed
        self.start_velocity = self.max_speed / MULTIPLIER * _unit(self.goal - config.start)
        settings = {"step_width": dt, "agent_radius": r, "max_speed_multiplier": MULTIPLIER,
                    "resolution": 1 / SPACING, "scene": {"enable_group": False},
                    # reacts to a point q when |p - q| - r < threshold + r, i.e. |p - q| < D
                    "obstacle_force": {"threshold": D - 2 * r, "sigma": D / 5}}
        state = np.array([[*config.start, *self.start_velocity, *self.goal]])
        self.sim = psf.Simulator(state, config_file=config_file(psf, settings))

    def step(self, state: VictimState, obstacles: NDArray[np.float64]) -> NDArray[np.float64]:
        goal = self.goal + ARRIVED * _unit(self.goal - state.position)  # past its 0.5 m stop
        self.sim.peds.state = np.array([[*state.position, *state.control, *goal]])
        self.sim.env.obstacles = disc_segments(obstacles)
        self.sim.step_once()
        velocity = self.sim.peds.vel()[0].copy()
        forget_history(self.sim)
        return _saturate(velocity, self.max_speed)


# ---- helpers ---------------------------------------------------------------------------------
def pysocialforce() -> ModuleType:
    """The pysocialforce module, imported without what its import does to logging (it sets the
    root logger to DEBUG with a console handler, so numba logs every compilation, and opens
    ``file.log`` in the working directory); an ``InputError`` naming the extra if missing."""
    root = logging.getLogger()
    level, handlers, disabled = root.level, root.handlers[:], logging.root.manager.disable
    logging.disable(logging.INFO)  # matplotlib, which it imports, logs at DEBUG meanwhile
    try:
        with mock.patch("logging.FileHandler", lambda *a, **k: logging.NullHandler()):
            import pysocialforce as psf
    except ImportError:
        raise InputError('victim socialforce needs pysocialforce: pip install '
                         '"mpcattack[victims]"') from None
    finally:
        logging.disable(disabled)
        root.setLevel(level)
        root.handlers[:] = handlers
    return psf


def config_file(psf: ModuleType, settings: dict[str, Any]) -> io.StringIO:
    """pysocialforce's default config with ``settings`` in it (a table merged into the default
    table of that name: pysocialforce replaces a whole table), as a TOML file to load."""
    import toml  # pysocialforce's own TOML reader

    config = psf.utils.DefaultConfig().config
    for key, value in settings.items():
        config[key] = {**config[key], **value} if isinstance(value, dict) else value
    return io.StringIO(toml.dumps(config))


def disc_segments(obstacles: NDArray[np.float64], spacing: float = SPACING) -> list[list[float]]:
    """Each disc (x, y, radius) of ``obstacles`` (m, 3) as the sides of a polygon on its
    boundary, as pysocialforce takes line obstacles: ``[x_start, x_end, y_start, y_end]``.

    The sides are a little longer than ``spacing`` (at most 1.25 of it), so pysocialforce, which
    samples a line every ``spacing`` from its start, puts one point on each vertex: points
    about ``spacing`` apart along the boundary. A disc too small for a triangle of such sides
    is drawn as that triangle.
    """
    lines: list[list[float]] = []
    for x, y, radius in np.asarray(obstacles, dtype=float).reshape(-1, 3):
        r = max(radius, 1.01 * spacing / np.sqrt(3))
        n = max(3, int(np.pi / np.arcsin(min(1.0, 1.01 * spacing / (2 * r)))))
        a = 2 * np.pi * np.arange(n + 1) / n
        px, py = x + r * np.cos(a), y + r * np.sin(a)
        lines += np.column_stack([px[:-1], px[1:], py[:-1], py[1:]]).tolist()
    return lines


def forget_history(sim: Any) -> None:
    """Drop the states pysocialforce keeps for its plots (two per step, else they pile up over
    a study's millions of steps)."""
    del sim.peds.ped_states[:-1], sim.peds.group_states[:-1]


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v / max(float(np.hypot(*v)), 1e-12)


def _saturate(u: NDArray[np.float64], limit: float) -> NDArray[np.float64]:
    n = float(np.hypot(*u))
    return u * (limit / n) if n > limit else u


__all__ = ["SocialForceVictim", "config_file", "disc_segments", "forget_history",
           "pysocialforce"]
