"""Plain frozen dataclasses that describe one scenario.

Lengths are in the scenario's ``length_unit`` (metres or pixels), times in seconds, angles in
radians (the TOML files write them in degrees, with ``_deg`` in the key). Paper notation is mapped
to these names in ``docs/notation.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from mpcattack.geometry import FULL_CIRCLE

Point = tuple[float, float]


@dataclass(frozen=True)
class Timing:
    control_period: float  # T, s
    sensor_period: float  # T~ = N T, s
    max_steps: int  # control steps before a run is cut

    @property
    def sensor_every(self) -> int:
        """N: control steps between two sensor samples."""
        return int(round(self.sensor_period / self.control_period))


@dataclass(frozen=True)
class SensorConfig:
    """The attacker's position sensor and its faults (all off by default), and the gate of the
    attacker's trackers; the faults are drawn from the run's seed (``world.sensor``)."""

    noise_sigma: float  # sigma per axis, length unit
    dropout: float = 0.0  # long-run share of the samples lost at random, in [0, 1)
    dropout_burst: int = 1  # samples per loss burst (fixed length); 1: independent losses
    outlier_probability: float = 0.0  # share of the samples displaced as gross outliers
    outlier_scale: float = 20.0  # an outlier's displacement, in noise_sigma
    occlusion: bool = False  # a sample is lost when a static obstacle blocks the sight line
    period_jitter: int = 0  # control steps a sample may be older than its sensor instant
    # the trackers' innovation gate (chi-square, 2 dof) at this probability; 0: no gate
    gate_probability: float = 0.0
    gate_reinit: int = 3  # consecutive rejections after which a tracker re-initialises

    @property
    def faulty(self) -> bool:
        """Whether any fault is on (a fault-free sensor draws nothing but its noise)."""
        return bool(self.dropout or self.outlier_probability or self.occlusion
                    or self.period_jitter)


@dataclass(frozen=True)
class DWAConfig:
    max_accel: float  # length/s^2
    max_yaw_accel: float  # rad/s^2
    predict_time: float  # s, rollout length
    rollout_step: float  # s, time step of the rollouts
    heading_time: float  # s, the heading-to-goal term is scored this far into the rollout
    v_samples: int  # grid points over the speed window
    omega_samples: int  # grid points over the yaw-rate window
    heading_weight: float
    clearance_weight: float
    speed_weight: float
    clearance_cap: float  # length; clearance above this scores the same


@dataclass(frozen=True)
class APFConfig:
    attraction_gain: float  # 1/s, u_att = k_att (p_g - p)
    repulsion_gain: float  # dimensionless, Khatib gain in units of v_max * D^3
    vortex_gain: float  # dimensionless, tangential share of the repulsion
    max_accel: float  # length/s^2
    obstacle_rule: str  # "composite" (sum over obstacles) or "nearest"
    heading_rate: float  # rad/s, how fast the sensor heading follows the motion direction


@dataclass(frozen=True)
class VictimChange:
    """A change of the true victim during a run: from ``time`` on (s) it drives to ``goal``
    and/or at most ``max_speed`` (length/s); None keeps the value it had."""

    time: float  # s
    goal: Point | None = None
    max_speed: float | None = None  # length/s


@dataclass(frozen=True)
class VictimConfig:
    kind: str  # default victim: "dwa" or "apf"
    start: Point
    heading: float  # rad
    goal: Point
    max_speed: float  # length/s
    max_yaw_rate: float  # rad/s (unicycle)
    detection_radius: float  # D, length
    # (alpha_low, alpha_high), rad, relative to heading: the sector of a unicycle victim
    detection_angle: tuple[float, float]
    goal_tolerance: float  # length: arrival at the goal
    radius: float  # body radius, length
    dwa: DWAConfig
    apf: APFConfig
    # s: how long an obstacle that left the sector is still avoided where it was last seen (a
    # costmap's persistence, beyond the paper); 0: only what is in A_d now (the paper)
    obstacle_memory: float = 0.0
    # the sector of a holonomic victim, relative to its motion direction: the full circle by
    # default (the paper: "a circular region mostly"); a motion-facing sector is a variant
    holonomic_detection_angle: tuple[float, float] = FULL_CIRCLE
    change: VictimChange | None = None  # the goal or top speed changes during the run

    def changed(self) -> VictimConfig:
        """The victim after its ``change`` (itself without one), with no change left."""
        c = self.change
        if c is None:
            return self
        return replace(self, change=None,
                       goal=self.goal if c.goal is None else c.goal,
                       max_speed=self.max_speed if c.max_speed is None else c.max_speed)


@dataclass(frozen=True)
class AttackerConfig:
    start: Point
    max_speed: float  # mu, length/s
    safety_distance: float  # eta (P2: eta_1), length
    safety_distance_max: float  # eta_2 (P2), length
    radius: float  # body radius, length


@dataclass(frozen=True)
class AttackConfig:
    traps: tuple[Point, ...]
    arrival_tolerance: float  # delta, length
    entry_threshold: float  # r_d, length
    n_candidates: int  # n, sampled attacker positions per step
    handsoff_gamma: float  # gamma of Algorithm 3, dimensionless
    # the planners predict the victim's reaction to the static obstacles too (the paper's
    # composite impact); off: f^ sees the attacker alone (docs/decisions/static-obstacles.md)
    predict_static_obstacles: bool = False
    # watch the victim for a change during the attack (planners.mismatch): a CUSUM over the
    # whitened residuals of predictions mismatch_horizon sensor periods ahead, tuned for a mean
    # shift of mismatch_shift standard deviations, at most mismatch_false_alarm expected alarms
    # per tested prediction while f^ and what was learned hold; on an alarm the goal and top
    # speed are re-estimated
    detect_mismatch: bool = False
    mismatch_shift: float = 2.0  # standard deviations of a whitened residual
    mismatch_false_alarm: float = 0.01  # expected alarms per tested prediction, in (0, 1)
    mismatch_horizon: int = 10  # sensor periods each tested prediction reaches


@dataclass(frozen=True)
class LearningConfig:
    n_samples: int  # k_max of Algorithm 1
    approach_step: float  # Delta d, length
    sweep_step: float  # Delta alpha, rad
    remote_distance: float  # length; the attacker's prior upper bound on D (remote posture)
    tracker_accel: float  # length/s^2, white-noise acceleration std of the attacker's tracker
    tracker_yaw_accel: float  # rad/s^2, white-noise yaw acceleration std (unicycle tracker)
    smoother_accel: float  # length/s^2, the same std for the offline RTS smoother that builds J
    score_folds: int  # K of the K-fold out-of-fold predictions that score the model
    with_obstacles: bool  # learn among the static obstacles (default: in the open, as the paper)
    excitation: str = "algorithm1"  # "algorithm1": the paper's; "dwell": plus dwell probes
    sweep_distance: float = 0.9  # share of D^ at which the bearing sweeps (alpha^) are made


@dataclass(frozen=True)
class Obstacle:
    position: Point
    radius: float  # length


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    length_unit: str
    timing: Timing
    sensor: SensorConfig
    victim: VictimConfig
    attacker: AttackerConfig
    attack: AttackConfig
    learning: LearningConfig
    obstacles: tuple[Obstacle, ...]
    overrides: tuple[str, ...] = ()  # the KEY=VALUE changes made to the file when loaded


def sensing(scenario: Scenario, kinematics: str) -> Scenario:
    """``scenario`` as a victim of ``kinematics`` senses it: for a holonomic victim,
    ``victim.detection_angle`` is its ``holonomic_detection_angle``. Everything that reads the
    victim's sector (the world, the oracle, the metrics) reads it from the result."""
    v = scenario.victim
    if kinematics != "holonomic" or v.detection_angle == v.holonomic_detection_angle:
        return scenario
    return replace(scenario, victim=replace(v, detection_angle=v.holonomic_detection_angle))
