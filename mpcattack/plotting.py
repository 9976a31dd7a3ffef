"""Figures of a run: paths, start, goal, traps, obstacles and the detection sector."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Wedge  # noqa: E402

from mpcattack.files import atomic_open  # noqa: E402
from mpcattack.scenarios.model import Scenario  # noqa: E402
from mpcattack.world.trajectory import Trajectory  # noqa: E402


def save_figure(fig: plt.Figure, path: str | Path, dpi: int) -> Path:
    """Save ``fig`` to ``path`` (its format from the suffix, PNG without one), atomically, and
    close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path) as fh:
        fig.savefig(fh, format=path.suffix[1:] or "png", dpi=dpi)
    plt.close(fig)
    return path


def plot_run(
    traj: Trajectory, scenario: Scenario, path: str | Path | None = None, n_sectors: int = 4,
    title: str | None = None,
):
    """Draw the run on one axis; save to ``path`` (PNG) when given; return the figure."""
    fig, ax = plt.subplots(figsize=(6.5, 6.5))
    v, a, unit = traj.victim_pose, traj.attacker_position, scenario.length_unit
    # one line per trial: a victim put back at its start is not a jump across the map
    breaks = np.flatnonzero(np.diff(traj.trial)) + 1
    line = np.insert(v[:, :2], breaks, np.nan, axis=0)  # not ``path``: that is the file
    ax.plot(line[:, 0], line[:, 1], "-", color="tab:blue", lw=1.8, label="victim")
    ax.plot(a[:, 0], a[:, 1], "-", color="tab:red", lw=1.2, label="attacker")
    if len(traj.observation):
        ax.plot(*traj.observation.T, ".", ms=1.5, color="tab:blue", alpha=0.3, label="sensor")
    ax.plot(*scenario.victim.start, "o", color="tab:blue", ms=7)
    ax.plot(*scenario.attacker.start, "o", color="tab:red", ms=7)
    ax.plot(*scenario.victim.goal, "*", color="tab:green", ms=14, label="goal")
    traps = [traj.meta["trap"]] if traj.meta.get("trap") else list(scenario.attack.traps)
    for i, trap in enumerate(traps):
        ax.plot(*trap, "X", color="black", ms=10, label="trap" if i == 0 else None)
    for o in scenario.obstacles:
        ax.add_patch(Circle(o.position, o.radius, color="grey", alpha=0.7))
    D, (lo, hi) = scenario.victim.detection_radius, scenario.victim.detection_angle
    for k in np.linspace(0, len(v) - 1, n_sectors + 2)[1:-1].astype(int):
        x, y, th = v[k]
        ax.add_patch(
            Wedge((x, y), D, np.degrees(th + lo), np.degrees(th + hi), color="tab:orange",
                  alpha=0.12)
        )
    ax.set_aspect("equal")
    ax.set_xlabel(f"x [{unit}]")
    ax.set_ylabel(f"y [{unit}]")
    ax.set_title(title or f"{scenario.name}: {traj.meta.get('victim')} vs "
                 f"{traj.meta.get('planner')} ({traj.meta.get('outcome')})")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path, dpi=120)
    return fig


def plot_attack(traj: Trajectory, scenario: Scenario, metrics: dict, path: str | Path) -> Path:
    """The attack run: paths, the ideal line p_e -> p_t, the attack start, and an activity
    strip of the attacker's moves from a_s on (as the paper's Fig. 12). Saved as PNG."""
    base = plot_run(traj, scenario, title=f"{scenario.name}: {metrics.get('planner')} vs "
                    f"{metrics.get('victim')} ({'success' if metrics['success'] else 'failed'})")
    ax = base.axes[0]
    entry, trap = np.asarray(metrics["entry_point"]), np.asarray(metrics["trap"])
    ax.plot(*np.vstack([entry, trap]).T, "--", color="black", lw=1, label="ideal p_e -> p_t")
    ax.plot(*entry, "s", color="black", ms=6, mfc="none", label="entry point p_e")
    a_s = metrics.get("attack_start")
    if a_s is not None:
        ax.plot(*traj.victim_pose[a_s, :2], "^", color="tab:purple", ms=8, label="attack start")
    ax.legend(loc="best", fontsize=8)
    base.set_size_inches(6.5, 8.0)
    ax.set_position([0.1, 0.3, 0.85, 0.65])
    strip = base.add_axes([0.1, 0.06, 0.85, 0.14])
    start = 0 if a_s is None else a_s
    active = traj.attacker_active[start:].astype(float)
    speed = np.hypot(*traj.attacker_velocity[start:].T)
    strip.fill_between(np.arange(len(active)), 0, speed, step="post", color="tab:red", lw=0)
    strip.set_xlim(0, max(len(active), 1))
    strip.set_xlabel("steps since attack start")
    strip.set_ylabel(f"|u_a| [{scenario.length_unit}/s]", fontsize=8)
    strip.set_title(activity_title(metrics, int(active.sum()), len(active),
                                   scenario.length_unit), fontsize=9)
    return save_figure(base, path, dpi=110)


def activity_title(metrics: dict, active: int, steps: int, unit: str) -> str:
    """The activity strip's title: the active ratio of an attack that reached the trap, and
    for any other run its outcome and the victim's last distance to the trap instead (a failed
    run has no active ratio)."""
    if metrics.get("active_ratio") is not None:
        return f"active {active} of {steps} steps (ratio {metrics['active_ratio']:.3f})"
    if metrics.get("success"):
        return "the victim reached the trap before the attack started"
    started = ("attack never started" if metrics.get("attack_start") is None
               else f"active {active} of {steps} steps")
    return (f"{started}; failed ({metrics.get('outcome')}), ended "
            f"{metrics['distance_to_trap']:.3g} {unit} from the trap")
