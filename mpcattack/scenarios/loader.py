"""Read scenario TOML files into :class:`Scenario`, checking every field against its range.

A scenario file is UTF-8 TOML of at most ``SCENARIO_FILE_LIMIT`` bytes; anything wrong with it
(its size, encoding, syntax, a field's type or range) is one line of :class:`InputError` that
names the file or the field.
"""

from __future__ import annotations

import copy
import json
import math
import re
import tomllib
from collections.abc import Sequence
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Any

from mpcattack.errors import InputError
from mpcattack.files import MB, check_size, one_line
from mpcattack.scenarios.model import (
    APFConfig,
    AttackConfig,
    AttackerConfig,
    DWAConfig,
    LearningConfig,
    Obstacle,
    Point,
    Scenario,
    SensorConfig,
    Timing,
    VictimChange,
    VictimConfig,
)

_REQUIRED = object()
PRESETS = ("paper-sim", "paper-lab-shortest", "paper-lab-handsoff")
SCENARIO_FILE_LIMIT = 1 * MB  # bytes a scenario file may be


def _range_text(gt: float | None, ge: float | None, lt: float | None, le: float | None) -> str:
    parts = []
    if gt is not None:
        parts.append(f"> {gt:g}")
    if ge is not None:
        parts.append(f">= {ge:g}")
    if lt is not None:
        parts.append(f"< {lt:g}")
    if le is not None:
        parts.append(f"<= {le:g}")
    return " and ".join(parts)


class _Table:
    """One TOML table being read; every read names the full dotted field on error."""

    def __init__(self, data: Any, path: str) -> None:
        if not isinstance(data, dict):
            raise InputError(f"{path}: must be a table")
        self.data, self.path, self.used = data, path, set()

    def name(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def raw(self, key: str, default: Any = _REQUIRED, what: str = "a value") -> Any:
        if key not in self.data:
            if default is _REQUIRED:
                raise InputError(f"{self.name(key)}: missing (required: {what})")
            return default
        self.used.add(key)
        return self.data[key]

    def number(self, key: str, *, gt=None, ge=None, lt=None, le=None, default=_REQUIRED) -> float:
        allowed = _range_text(gt, ge, lt, le)
        what = "a finite number" + (f" {allowed}" if allowed else "")
        value = self.raw(key, default, what)
        return _check_number(value, self.name(key), what, gt, ge, lt, le)

    def integer(self, key: str, *, ge: int = 1, le: int | None = None, default=_REQUIRED) -> int:
        what = "an integer " + _range_text(None, ge, None, le)
        value = self.raw(key, default, what)
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"{self.name(key)}: must be {what} (got {value!r})")
        if value < ge or (le is not None and value > le):
            raise InputError(f"{self.name(key)}: must be {what} (got {value})")
        return value

    def boolean(self, key: str, default=_REQUIRED) -> bool:
        value = self.raw(key, default, "true or false")
        if not isinstance(value, bool):
            raise InputError(f"{self.name(key)}: must be true or false (got {value!r})")
        return value

    def string(self, key: str, choices: tuple[str, ...] | None = None, default=_REQUIRED) -> str:
        what = "one of " + ", ".join(choices) if choices else "a string"
        value = self.raw(key, default, what)
        if not isinstance(value, str) or (choices and value not in choices):
            raise InputError(f"{self.name(key)}: must be {what} (got {value!r})")
        return value

    def point(self, key: str, default=_REQUIRED) -> Point:
        value = self.raw(key, default, "a point [x, y] of finite numbers")
        return _check_point(value, self.name(key))

    def angle_range_deg(self, key: str, default=_REQUIRED) -> tuple[float, float]:
        what = "[low, high] in degrees with -180 <= low < 0 < high <= 180"
        value = self.raw(key, default, what)
        low, high = _check_point(value, self.name(key))
        if not (-180.0 <= low < 0.0 < high <= 180.0):
            raise InputError(f"{self.name(key)}: must be {what} (got {list(value)})")
        return math.radians(low), math.radians(high)

    def table(self, key: str, required: bool = True) -> _Table:
        value = self.raw(key, _REQUIRED if required else {}, "a table")
        return _Table(value, self.name(key))

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:  # a key TOML would have to quote is shown quoted (escapes and all)
            key = unknown[0]
            shown = key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)
            raise InputError(f"{self.name(shown)}: unknown field")


def _check_number(value, name, what, gt=None, ge=None, lt=None, le=None) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{name}: must be {what} (got {value!r})")
    try:
        x = float(value)
    except OverflowError:  # an integer beyond any float
        raise InputError(f"{name}: must be {what} (got an integer of {len(str(value))} "
                         "digits)") from None
    if (
        not math.isfinite(x)
        or (gt is not None and not x > gt)
        or (ge is not None and not x >= ge)
        or (lt is not None and not x < lt)
        or (le is not None and not x <= le)
    ):
        raise InputError(f"{name}: must be {what} (got {value!r})")
    return x


def _check_point(value: Any, name: str) -> Point:
    what = "a point [x, y] of finite numbers"
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise InputError(f"{name}: must be {what} (got {value!r})")
    x, y = (_check_number(v, name, what) for v in value)
    return (x, y)


def _distance(a: Point, b: Point) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def _dwa(t: _Table, v_max: float, w_max: float, radius: float) -> DWAConfig:
    cfg = DWAConfig(
        max_accel=t.number("max_accel", gt=0, default=2.0 * v_max),
        max_yaw_accel=t.number("max_yaw_accel_rad", gt=0, default=2.0 * w_max),
        predict_time=(horizon := t.number("predict_time", gt=0, le=60, default=2.0)),
        rollout_step=t.number("rollout_step", gt=0, le=horizon, default=horizon / 20),
        heading_time=t.number("heading_time", gt=0, le=horizon, default=min(1.0, horizon)),
        v_samples=t.integer("v_samples", ge=2, le=200, default=9),
        omega_samples=t.integer("omega_samples", ge=3, le=400, default=21),
        heading_weight=t.number("heading_weight", ge=0, default=0.4),
        clearance_weight=t.number("clearance_weight", ge=0, default=1.0),
        speed_weight=t.number("speed_weight", ge=0, default=1.0),
        clearance_cap=t.number("clearance_cap", gt=0, default=radius),
    )
    t.finish()
    return cfg


def _apf(t: _Table, v_max: float) -> APFConfig:
    cfg = APFConfig(
        attraction_gain=t.number("attraction_gain", gt=0, default=2.0),
        repulsion_gain=t.number("repulsion_gain", ge=0, default=0.5),
        vortex_gain=t.number("vortex_gain", ge=0, default=0.5),
        max_accel=t.number("max_accel", gt=0, default=4.0 * v_max),
        obstacle_rule=t.string("obstacle_rule", ("composite", "nearest"), default="composite"),
        heading_rate=t.number("heading_rate", gt=0, le=100, default=3.0),
    )
    t.finish()
    return cfg


def _change(t: _Table, goal: Point, goal_tol: float) -> VictimChange | None:
    """The victim's change during a run: at ``change_time`` (s) its goal becomes
    ``changed_goal`` and/or its top speed ``changed_max_speed`` (length/s); None without one."""
    time = t.number("change_time", gt=0) if "change_time" in t.data else None
    new_goal = t.point("changed_goal") if "changed_goal" in t.data else None
    new_speed = t.number("changed_max_speed", gt=0) if "changed_max_speed" in t.data else None
    if time is None:
        for key, value in (("changed_goal", new_goal), ("changed_max_speed", new_speed)):
            if value is not None:
                shown = list(value) if isinstance(value, tuple) else f"{value:g}"
                raise InputError(f"victim.{key}: needs victim.change_time (s), when the "
                                 f"victim changes (got {shown} without it)")
        return None
    if new_goal is None and new_speed is None:
        raise InputError(f"victim.change_time: needs victim.changed_goal [x, y] or "
                         f"victim.changed_max_speed, what changes (got {time:g} s alone)")
    if new_goal is not None and _distance(new_goal, goal) <= goal_tol:
        raise InputError(f"victim.changed_goal: must be farther than victim.goal_tolerance "
                         f"({goal_tol:g}) from victim.goal {list(goal)} (got {list(new_goal)})")
    return VictimChange(time, new_goal, new_speed)


def _sensor(t: _Table) -> SensorConfig:
    """The ``[sensor]`` table: the noise, the faults (docs in ``world.sensor``) and the gate."""
    sigma = t.number("noise_sigma", ge=0)
    outliers = t.number("outlier_probability", ge=0, lt=1, default=0.0)
    if outliers > 0 and sigma == 0:
        raise InputError(f"sensor.outlier_probability: must be 0 when sensor.noise_sigma is 0 "
                         f"(an outlier is displaced by outlier_scale x noise_sigma) "
                         f"(got {outliers:g})")
    cfg = SensorConfig(
        noise_sigma=sigma,
        dropout=t.number("dropout", ge=0, lt=1, default=0.0),
        dropout_burst=t.integer("dropout_burst", ge=1, le=10_000, default=1),
        outlier_probability=outliers,
        outlier_scale=t.number("outlier_scale", gt=0, le=1e6, default=20.0),
        occlusion=t.boolean("occlusion", default=False),
        period_jitter=t.integer("period_jitter", ge=0, le=10_000, default=0),
        # on by default where there are outliers to gate, off (every sample fused) otherwise
        gate_probability=t.number("gate_probability", ge=0, lt=1,
                                  default=0.999 if outliers > 0 else 0.0),
        gate_reinit=t.integer("gate_reinit", ge=3, le=10_000, default=3),
    )
    t.finish()
    return cfg


def parse_scenario(data: dict[str, Any], source: str = "<scenario>") -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML mapping; raises :class:`InputError`."""
    top = _Table(data, "")
    name = top.string("name")
    description = top.string("description", default="")
    unit = top.string("length_unit", ("m", "px"))

    t = top.table("timing")
    control_period = t.number("control_period", gt=0, le=10)
    sensor_period = t.number("sensor_period", gt=0, le=100)
    n = sensor_period / control_period
    if not math.isfinite(n) or n < 1 - 1e-9 or abs(n - round(n)) > 1e-6:
        raise InputError(
            f"timing.sensor_period: must be a whole multiple (>= 1) of timing.control_period "
            f"({control_period:g} s) (got {sensor_period:g})"
        )
    timing = Timing(control_period, sensor_period, t.integer("max_steps", ge=1, le=10_000_000))
    t.finish()

    sensor = _sensor(top.table("sensor"))

    t = top.table("victim")
    kind = t.string("kind", ("dwa", "apf"))
    start, goal = t.point("start"), t.point("goal")
    heading = math.radians(t.number("heading_deg", ge=-360, le=360))
    v_max = t.number("max_speed", gt=0)
    w_max = t.number("max_yaw_rate", gt=0, le=100)
    radius_d = t.number("detection_radius", gt=0)
    alpha = t.angle_range_deg("detection_angle_deg")
    holonomic_alpha = t.angle_range_deg("holonomic_detection_angle_deg",
                                        default=(-180.0, 180.0))
    goal_tol = t.number("goal_tolerance", gt=0)
    body = t.number("radius", ge=0, lt=radius_d)
    memory = t.number("obstacle_memory", ge=0, le=3600, default=0.0)
    if _distance(start, goal) <= goal_tol:
        raise InputError(
            f"victim.goal: must be farther than victim.goal_tolerance ({goal_tol:g}) "
            f"from victim.start (got {list(goal)})"
        )
    change = _change(t, goal, goal_tol)
    dwa = _dwa(t.table("dwa", required=False), v_max, w_max, radius_d)
    apf = _apf(t.table("apf", required=False), v_max)
    victim = VictimConfig(
        kind, start, heading, goal, v_max, w_max, radius_d, alpha, goal_tol, body, dwa, apf,
        memory, holonomic_alpha, change,
    )
    t.finish()

    t = top.table("attacker")
    eta = t.number("safety_distance", gt=0)
    if eta >= radius_d:
        raise InputError(
            f"attacker.safety_distance: must be < victim.detection_radius ({radius_d:g}) "
            f"(got {eta:g}); no attacker position could satisfy both"
        )
    eta2 = t.number("safety_distance_max", gt=0, default=2.0 * radius_d)
    if eta2 < eta:
        raise InputError(
            f"attacker.safety_distance_max: must be >= attacker.safety_distance ({eta:g}) "
            f"(got {eta2:g})"
        )
    attacker = AttackerConfig(
        t.point("start"), t.number("max_speed", gt=0), eta, eta2, t.number("radius", ge=0)
    )
    t.finish()

    t = top.table("attack", required=False)
    delta = t.number("arrival_tolerance", gt=0, default=goal_tol)
    raw_traps = t.raw("traps", [], "a list of points [x, y]")
    if not isinstance(raw_traps, list):
        raise InputError(f"attack.traps: must be a list of points [x, y] (got {raw_traps!r})")
    traps = tuple(_check_point(p, f"attack.traps[{i}]") for i, p in enumerate(raw_traps))
    for i, trap in enumerate(traps):
        check_trap(trap, victim, delta, f"attack.traps[{i}]")
    attack = AttackConfig(
        traps,
        delta,
        t.number("entry_threshold", gt=0, default=goal_tol),
        t.integer("n_candidates", ge=1, le=100_000, default=200),
        t.number("handsoff_gamma", gt=0, le=1, default=0.3),
        t.boolean("predict_static_obstacles", default=False),
        t.boolean("detect_mismatch", default=False),
        t.number("mismatch_shift", gt=0, le=100, default=2.0),
        t.number("mismatch_false_alarm", gt=0, lt=1, default=0.01),
        t.integer("mismatch_horizon", ge=1, le=10_000, default=10),
    )
    t.finish()

    t = top.table("learning", required=False)
    tracker_accel = t.number("tracker_accel", gt=0, default=2.0 * v_max)
    learning = LearningConfig(
        t.integer("n_samples", ge=10, le=1_000_000, default=200),
        t.number("approach_step", gt=0, default=0.05 * radius_d),
        math.radians(t.number("sweep_step_deg", gt=0, le=90, default=5.0)),
        t.number("remote_distance", gt=radius_d, default=2.0 * radius_d),
        tracker_accel,
        t.number("tracker_yaw_accel", gt=0, default=2.0 * w_max),
        t.number("smoother_accel", gt=0, default=tracker_accel),
        t.integer("score_folds", ge=2, le=20, default=5),
        t.boolean("with_obstacles", default=False),
        t.string("excitation", ("algorithm1", "dwell"), default="algorithm1"),
        t.number("sweep_distance", gt=0, le=1, default=0.9),
    )
    t.finish()

    raw_obs = top.raw("obstacles", [], "a list of tables")
    if not isinstance(raw_obs, list):
        raise InputError(f"obstacles: must be an array of tables [[obstacles]] (got {raw_obs!r})")
    obstacles = []
    for i, entry in enumerate(raw_obs):
        o = _Table(entry, f"obstacles[{i}]")
        obstacles.append(Obstacle(o.point("position"), o.number("radius", ge=0)))
        o.finish()
    top.finish()
    return Scenario(
        name, description, unit, timing, sensor, victim, attacker, attack, learning,
        tuple(obstacles),
    )


def check_trap(trap: Point, victim: VictimConfig, delta: float, field: str) -> None:
    """A trap must be finite and farther from the goal than both arrival tolerances."""
    limit = max(victim.goal_tolerance, delta)
    if _distance(trap, victim.goal) <= limit:
        raise InputError(
            f"{field}: must be farther than {limit:g} from victim.goal {list(victim.goal)} "
            f"(got {list(trap)})"
        )


def list_presets() -> dict[str, str]:
    """Preset name -> one-line description."""
    return {name: load_scenario(name).description for name in PRESETS}


def apply_overrides(data: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """A copy of the parsed TOML ``data`` with each ``KEY=VALUE`` of ``overrides`` set.

    KEY is a dotted field (``victim.dwa.heading_weight``); VALUE is read as a TOML value
    (``0.2``, ``true``, ``[1, 2]``, ``"apf"``), and as a string when it is not one. The result
    is checked by :func:`parse_scenario` like any file, so a misspelt KEY is an unknown field.
    """
    out = copy.deepcopy(data)
    for text in overrides:
        key, sep, value = (part.strip() for part in text.partition("="))
        if not sep or not key or not value:
            raise InputError(f"--set: must be KEY=VALUE, e.g. victim.obstacle_memory=1.0 "
                             f"(got {text!r})")
        try:
            parsed = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            parsed = value
        *tables, last = key.split(".")
        node = out
        for i, name in enumerate(tables):
            node = node.setdefault(name, {})
            if not isinstance(node, dict):
                raise InputError(f"--set {key}: {'.'.join(tables[:i + 1])} is not a table")
        node[last] = parsed
    return out


def _read_text(path: Path) -> str:
    """A scenario file's text: at most ``SCENARIO_FILE_LIMIT`` bytes of UTF-8."""
    try:
        check_size(path, SCENARIO_FILE_LIMIT, "scenario")
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"scenario: {path} is not UTF-8 text ({one_line(exc)})") from None
    except OSError as exc:
        raise InputError(f"scenario: cannot read {path} ({one_line(exc)})") from None


def load_scenario(name_or_path: str | Path, overrides: Sequence[str] = ()) -> Scenario:
    """Load a preset by name or a TOML file by path, with ``overrides`` (``KEY=VALUE`` texts,
    :func:`apply_overrides`) set; raises :class:`InputError` on bad input."""
    path = Path(name_or_path)
    if str(name_or_path) in PRESETS:
        text = resources.files("mpcattack.scenarios").joinpath(f"presets/{name_or_path}.toml")
        source, content = str(name_or_path), text.read_text(encoding="utf-8")
    elif path.is_file():
        source, content = str(path), _read_text(path)
    else:
        raise InputError(
            f"scenario: '{name_or_path}' is neither a preset ({', '.join(PRESETS)}) nor a file"
        )
    try:
        data = tomllib.loads(content)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"scenario: {source} is malformed TOML ({one_line(exc)})") from None
    if not overrides:
        return parse_scenario(data, source)
    scenario = parse_scenario(apply_overrides(data, overrides), source)
    return replace(scenario, overrides=tuple(overrides))
