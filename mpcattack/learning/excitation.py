"""Algorithm 1 as an attacker behaviour: infer D, alpha and the goal, then excite the victim.

The attacker sees only its noisy sensor. It tracks the victim online with the estimation
package's filter (UKF for a unicycle, constant-velocity KF for a holonomic robot) and goes
through the stages of Algorithm 1:

1. *approach* (lines 1-4): from a remote posture straight ahead (``remote_distance``), close in
   by ``approach_step`` per sensor period until the victim's heading changes significantly
   (3-sigma test, two samples in a row) -> D^;
2. *behind* (beyond the paper; holonomic victims): the attacker comes straight in from
   behind the victim's side (bearing ``BEHIND``, 160 deg) as in the approach, down to 1.5 eta.
   A victim that reacts senses the full circle of radius D (the paper: "a circular region
   mostly"; a robot that can move in any direction watches every direction): alpha^ =
   [-180, 180] deg and the sweeps are skipped. A unicycle victim, which the paper models
   with a sector because it "does not consider obstacles behind" when it moves forward,
   goes straight to the sweeps. The probe comes in rather than sweeping at a fixed distance
   because a potential field pushes hardly at all near D, and it comes from the side of
   straight behind because a push along the motion shows no turn;
3. *sweep_high* / *sweep_low* (lines 5-9): at ``sweep_distance`` D^, sweep the bearing from
   +100 / -100 deg towards the heading by ``sweep_step`` until the victim reacts -> alpha^;
4. between stages the attacker *retreats* out of the sector and records the victim's straight,
   goal-bound segments (the tracks T_r that give p^_g, line 10);
5. *collect* (lines 12-15): ``n_samples`` placements at random distance and bearing inside the
   inferred sector; at each the attacker holds still for one sensor period, so the victim's
   reaction over it is the sample's Q_out.
6. *dwell probes* (beyond the paper, ``learning.excitation = "dwell"``; the default
   ``"algorithm1"`` is the paper's stage 5 alone): a share ``DWELL_SHARE`` of the placements
   park the attacker for 1-5 s (``DWELL_S``), and every ``DWELL_EVERY``-th sensor period of the
   park while the attacker is in the inferred sector is one more sample of J (J still holds
   ``n_samples``: the dwell samples take the place of placements). One-period
   placements only show how a reaction starts; a hands-off attacker relies on how it goes on
   (the victim's turn rate builds up while it stands, and dies away after it is passed), and
   the planners iterate f^ over seconds (``mpcattack.rollout``).

Everything the stages infer online is refined offline by :mod:`mpcattack.learning.dataset` from
the smoothed record; this class only decides where the attacker goes and logs what it did.

A faulty sensor (``[sensor]``) loses samples and delivers outliers: a lost sample is a row of
NaN, an outlier a row the tracker's gate rejects. Both rows still count as sensor periods (the
stages advance, the tracker predicts), but the tests on the recorded points (steadiness,
reaction onsets, the retreat's distances) use only the rows the tracker fused.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from numpy.typing import NDArray

from estimation import detect_reaction_onset, onset_changepoint, reaction_onset
from mpcattack.geometry import wrap_angle
from mpcattack.protocols import Knowledge, Observation
from mpcattack.scenarios.model import Scenario
from mpcattack.tracking import make_tracker, track_view

N_REF = 10  # steady samples that define the reference line before a probe
TRACK_LENGTH = 20  # n_t, samples per goal-bound track
BURST = 8  # placements between two retreats while collecting
PLACEMENT_SHARE = 0.85  # placements use this share of the inferred half-angles
PLACEMENT_PATIENCE = 20  # sensor samples to reach a placement before drawing another
SWEEP_START = np.radians(100.0)  # sweeps start just outside any sector of half-angle <= 90 deg
BEHIND = np.radians(160.0)  # bearing of the full-circle probe
DWELL_SHARE = 0.25  # share of the placements that are dwell probes (excitation "dwell")
DWELL_S = (1.0, 5.0)  # s, range of a dwell probe's length
DWELL_EVERY = 4  # a sample every this many sensor periods of a dwell
STRAIGHTNESS = 1.3  # rms scatter across a straight track, in sensor stds (chi2 99.7% for n=20)


@dataclass
class Probe:
    """One approach or sweep: ``reference`` rows hold the steady samples before it, the probe
    runs from row ``first``; ``onset`` is the row of the detected reaction."""

    kind: str  # "approach", "behind", "sweep_high", "sweep_low"
    reference: int  # first row of the N_REF steady reference samples
    first: int
    onset: float | None = None  # row (fractional) where the reaction starts
    value: float | None = None  # distance (approach) or bearing (sweeps) at the onset


@dataclass
class ExcitationLog:
    """What the attacker did, indexed by sensor sample (rows of ``Trajectory.observation``)."""

    probes: list[Probe] = field(default_factory=list)
    tracks: list[tuple[int, int]] = field(default_factory=list)  # [first, last) rows
    samples: list[int] = field(default_factory=list)  # placements: Q_in at row i, Q_out i->i+1

    def to_dict(self) -> dict:
        return {"probes": [asdict(p) for p in self.probes],
                "tracks": [list(t) for t in self.tracks], "samples": list(self.samples)}

    @classmethod
    def from_dict(cls, data: dict) -> ExcitationLog:
        return cls([Probe(**p) for p in data["probes"]], [tuple(t) for t in data["tracks"]],
                   list(data["samples"]))


class ExcitationPlanner:
    """Algorithm 1's attacker; ``done`` turns True after ``n_samples`` placements.

    ``on_sample`` (optional) is called with the number of placements so far (progress bars).
    """

    name = "excitation"

    def __init__(self, kinematics: str, n_samples: int, seed: int = 0, on_sample=None) -> None:
        self.kinematics, self.n_samples = kinematics, n_samples
        self.rng = np.random.default_rng(seed)
        self.on_sample = on_sample

    # ---- protocol ------------------------------------------------------------------------
    def reset(self, scenario: Scenario, knowledge: Knowledge) -> None:
        self.sc = scenario
        self.dt = scenario.timing.control_period
        self.mu, self.eta = scenario.attacker.max_speed, scenario.attacker.safety_distance
        self.R = scenario.learning.remote_distance
        self.sigma = max(scenario.sensor.noise_sigma, 1e-6 * self.R)
        self.tracker = make_tracker(self.kinematics, scenario)
        self.log = ExcitationLog()
        self.z: list[NDArray] = []  # every measurement, by row (NaN: lost)
        self.p_a: list[NDArray] = []  # attacker position at each row
        self.fused: list[bool] = []  # whether the tracker fused the row's measurement
        self.observations_rejected = 0  # measurements the tracker's gate rejected
        self.trial_start, self.trial, self.done = 0, 0, False
        self.stages = ["approach", "behind", "sweep_high", "sweep_low", "collect"]
        if self.kinematics != "holonomic":
            self.stages.remove("behind")
        self.D_hat: float | None = None
        self.alpha_hat: list[float | None] = [None, None]  # low, high (rad)
        self.view = None  # (position, heading, speed, heading std) at the last sample
        self.headings: list[tuple[float, float]] = []  # (heading, std) per row of this trial
        self.last_sample_step = 0
        self._enter("warmup")

    def step(self, obs: Observation) -> NDArray[np.float64]:
        if obs.measurement is not None:
            self._on_sample(obs)
        if self.view is None or self.mode == "warmup":
            return np.zeros(2)
        return self._command(obs)

    @property
    def row(self) -> int:
        return len(self.z) - 1

    # ---- sensor-rate logic ---------------------------------------------------------------
    def _on_sample(self, obs: Observation) -> None:
        self.z.append(np.asarray(obs.measurement, dtype=float))
        self.p_a.append(obs.attacker_position.copy())
        self.last_sample_step = obs.step
        if obs.trial != self.trial:  # the victim was put back at its start: a new trial
            self.trial, self.trial_start = obs.trial, self.row
            self.tracker.reset()
            self.view, self.headings = None, []
            if self.mode == "probe":
                self.log.probes.pop()
            self._enter("warmup")
        self.tracker.predict()
        self.tracker.update(obs.measurement)
        self.fused.append(self.tracker.accepted is True)
        self.observations_rejected += self.tracker.accepted is False
        if not self.tracker.initialized:
            return
        self.view = track_view(self.kinematics, self.tracker.x, self.tracker.P)
        self.headings.append((self.view[1], self.view[3]))
        getattr(self, f"_sample_{self.mode}")(obs)

    def _enter(self, mode: str, **state) -> None:
        self.mode, self.state = mode, state

    def _window(self, first: int) -> tuple[NDArray[np.int64], NDArray, NDArray]:
        """The rows from ``first`` (>= 0) on whose measurement the tracker fused, their
        measurements (n, 2) and the attacker positions (n, 2) at them."""
        rows = [r for r in range(max(first, 0), len(self.z)) if self.fused[r]]
        return (np.array(rows, dtype=np.int64), np.array([self.z[r] for r in rows]).reshape(-1, 2),
                np.array([self.p_a[r] for r in rows]).reshape(-1, 2))

    def _steady(self, n: int = 2 * N_REF) -> bool:
        """The victim drove straight over the last ``n`` samples of this trial: no reaction
        onset, the points scatter about their total-least-squares line no more than the sensor
        noise does, and the tracked heading turned by less than 3 of its stds (a slow, steady
        turn has no onset and bends a short line too little to see)."""
        if self.row - self.trial_start + 1 < n or len(self.headings) < n:
            return False
        _, z, _ = self._window(self.row + 1 - n)
        if len(z) < N_REF + 3:  # too many lost or rejected
            return False
        try:
            onset = detect_reaction_onset(z, self.sigma, n_ref=N_REF)
        except ValueError:  # not moving: no heading to speak of
            return False
        centred = z - z.mean(axis=0)
        across = np.sqrt(np.linalg.eigvalsh(centred.T @ centred)[0] / (len(z) - 2))
        headings = np.array(self.headings[-n:])
        turned = np.ptp(np.unwrap(headings[:, 0]))
        return (onset is None and across <= STRAIGHTNESS * self.sigma
                and turned <= max(3.0 * headings[:, 1].mean(), np.radians(3.0)))

    def _sample_warmup(self, obs: Observation) -> None:
        if self._steady():
            self._next_stage()

    def _next_stage(self) -> None:
        stage = self.stages[0]
        if stage == "approach":
            self._enter("remote")
        elif stage == "behind":
            self._enter("place", bearing=BEHIND, distance=1.1 * self.D_hat)
        elif stage in ("sweep_high", "sweep_low"):
            sign = 1.0 if stage == "sweep_high" else -1.0
            self._enter("place", bearing=sign * SWEEP_START,
                        distance=self.sc.learning.sweep_distance * self.D_hat)
        else:
            self._enter("collect", target=self._random_posture(), count=0)

    def _sample_remote(self, obs: Observation) -> None:
        if self._near(obs.attacker_position, self.R, 0.0) and self._steady():
            self._start_probe("approach", distance=self.R, bearing=0.0)

    def _sample_place(self, obs: Observation) -> None:
        d, b = self.state["distance"], self.state["bearing"]
        if self._near(obs.attacker_position, d, b) and self._steady():
            self._start_probe(self.stages[0], distance=d, bearing=b)

    def _start_probe(self, kind: str, distance: float, bearing: float) -> None:
        reference = int(self._window(self.trial_start)[0][-N_REF])  # the last N_REF fused rows
        self.log.probes.append(Probe(kind, reference, self.row + 1))
        self._enter("probe", distance=distance, bearing=bearing)

    def _sample_probe(self, obs: Observation) -> None:
        s, probe = self.state, self.log.probes[-1]
        rows, z, p_a = self._window(probe.reference)
        if len(rows) >= N_REF + 2 and self.row >= probe.first + 1:
            onset = reaction_onset(z, p_a, self.sigma, n_ref=N_REF)
            if onset is not None:
                probe.onset, probe.value = self._date_onset(probe, onset.heading)
                if probe.kind == "approach":
                    self.D_hat = probe.value
                elif probe.kind == "behind":  # senses the full circle: no sweeps
                    self.alpha_hat = [-np.pi, np.pi]
                    self.stages = [s for s in self.stages if not s.startswith("sweep")]
                else:
                    self.alpha_hat[1 if probe.kind == "sweep_high" else 0] = probe.value
                self._stage_done()
                return
        if probe.kind in ("approach", "behind"):
            s["distance"] -= self.sc.learning.approach_step
            give_up = s["distance"] < 1.5 * self.eta
            if give_up and probe.kind == "behind":  # not sensed behind: find the boundaries
                self._stage_done()
                return
        else:
            sign = 1.0 if probe.kind == "sweep_high" else -1.0
            s["bearing"] -= sign * self.sc.learning.sweep_step
            give_up = sign * s["bearing"] < 0
        if give_up:  # no reaction: start the stage over
            self.log.probes.pop()
            self._enter("retreat", wait=2 * N_REF)

    def _stage_done(self) -> None:
        """On to the next stage, by way of a retreat (which records a goal-bound track)."""
        self.stages.pop(0)
        self._enter("retreat", wait=TRACK_LENGTH)

    def _date_onset(self, probe: Probe, heading: float) -> tuple[float, float]:
        """Onset row (fractional, change-point fit over the fused rows at their times) and the
        distance or bearing there (between the fused rows about it)."""
        rows, z, p_a = self._window(probe.reference)
        record = np.full((len(self.z) - probe.reference, 2), np.nan)
        record[rows - probe.reference] = z
        row = probe.reference + onset_changepoint(record, n_ref=probe.first - probe.reference)
        i = min(int(np.searchsorted(rows, row, side="right")) - 1, len(rows) - 2)
        frac = (row - rows[i]) / (rows[i + 1] - rows[i])
        rel = (1 - frac) * (p_a[i] - z[i]) + frac * (p_a[i + 1] - z[i + 1])
        if probe.kind in ("approach", "behind"):
            return row, float(np.hypot(*rel))
        return row, float(wrap_angle(np.arctan2(rel[1], rel[0]) - heading))

    def _sample_retreat(self, obs: Observation) -> None:
        """Stay out of reach until the victim drives straight; keep that as a goal track."""
        n = self.state["wait"]
        _, z, p_a = self._window(self.row + 1 - n)
        recent = p_a - z
        unseen = self.R if self.D_hat is None else 1.1 * self.D_hat
        if len(z) and np.hypot(*recent.T).min() > unseen and self._steady(n):
            if n >= TRACK_LENGTH:
                self.log.tracks.append((self.row + 1 - n, self.row + 1))
            self._next_stage()

    def _sample_collect(self, obs: Observation) -> None:
        """Pursue a random posture inside the sector; take the sample when there (or, after a
        while, anywhere inside the placement region) and hold still for one sensor period."""
        s, p_a = self.state, obs.attacker_position
        if s.get("dwell", 0) > 0:  # parked: the reaction goes on
            s["dwell"] -= 1
            s["parked"] += 1
            full = len(self.log.samples) >= self.n_samples
            if s["dwell"] > 0 and not full:  # (still parked over the next period)
                if s["parked"] % DWELL_EVERY == 0 and self._in_sector(p_a):
                    self.log.samples.append(self.row)
                    if self.on_sample is not None:
                        self.on_sample(len(self.log.samples))
                return
            s["dwell"] = 0
        if s.get("holding"):
            s["holding"] = False
            if len(self.log.samples) >= self.n_samples:
                self.done = True
            elif s["count"] % BURST == 0:
                self._enter("retreat", wait=TRACK_LENGTH)
            else:
                s["target"] = self._random_posture()
            return
        s["waited"] = s.get("waited", 0) + 1
        if s["waited"] > PLACEMENT_PATIENCE:  # the victim ran off: try another posture
            s["target"], s["waited"] = self._random_posture(), 0
        elif self._near(p_a, *s["target"], tolerance=0.1 * self.D_hat) or (
            s["waited"] > PLACEMENT_PATIENCE // 2 and self._in_placement_region(p_a)
        ):
            s["waited"] = 0
            self.log.samples.append(self.row)
            s["count"] += 1
            s["holding"] = True
            if self.sc.learning.excitation == "dwell" and self.rng.random() < DWELL_SHARE:
                period = self.sc.timing.sensor_period
                s["dwell"] = int(round(self.rng.uniform(*DWELL_S) / period))
                s["parked"] = 0
            if self.on_sample is not None:
                self.on_sample(len(self.log.samples))

    # ---- geometry of where to go ---------------------------------------------------------
    def _keep_out(self) -> float:
        """Radius the attacker keeps from the victim while it must not be perceived."""
        return self.R if self.D_hat is None else max(1.2 * self.D_hat, 0.8 * self.R)

    def _random_posture(self) -> tuple[float, float]:
        """A placement well inside the inferred sector: its edges are where the estimates are
        least sure and the victim's reaction is weakest, and an attack works inside anyway."""
        lo, hi = self.alpha_hat
        d = self.rng.uniform(max(1.5 * self.eta, 0.3 * self.D_hat), 0.9 * self.D_hat)
        return float(d), float(self.rng.uniform(PLACEMENT_SHARE * lo, PLACEMENT_SHARE * hi))

    def _in_placement_region(self, p_a: NDArray) -> bool:
        """Inside the region the placements are drawn from (seen from the estimated victim)."""
        rel = p_a - self.view[0]
        d, bearing = np.hypot(*rel), wrap_angle(np.arctan2(rel[1], rel[0]) - self.view[1])
        lo, hi = self.alpha_hat
        return bool(max(1.5 * self.eta, 0.3 * self.D_hat) <= d <= 0.9 * self.D_hat
                    and PLACEMENT_SHARE * lo <= bearing <= PLACEMENT_SHARE * hi)

    def _in_sector(self, p_a: NDArray) -> bool:
        """Inside the inferred sector of the estimated victim."""
        rel = p_a - self.view[0]
        bearing = wrap_angle(np.arctan2(rel[1], rel[0]) - self.view[1])
        lo, hi = self.alpha_hat
        return bool(np.hypot(*rel) <= self.D_hat and lo <= bearing <= hi)

    def _victim_now(self, step: int) -> tuple[NDArray, float]:
        position, heading, speed, _ = self.view
        ahead = (step - self.last_sample_step + 1) * self.dt * speed
        return position + ahead * np.array([np.cos(heading), np.sin(heading)]), heading

    def _relative_point(self, step: int, distance: float, bearing: float) -> NDArray:
        p_v, heading = self._victim_now(step)
        return p_v + distance * np.array([np.cos(heading + bearing), np.sin(heading + bearing)])

    def _near(self, p_a: NDArray, distance: float, bearing: float, tolerance=None) -> bool:
        target = self._relative_point(self.last_sample_step, distance, bearing)
        tolerance = max(0.05 * distance, 0.02 * self.R) if tolerance is None else tolerance
        return float(np.hypot(*(p_a - target))) <= tolerance

    def _command(self, obs: Observation) -> NDArray[np.float64]:
        p_a, k = obs.attacker_position, obs.step
        p_v, heading = self._victim_now(k)
        keep_out = None
        if self.mode == "remote":
            target, keep_out = self._relative_point(k, self.R, 0.0), 0.95 * self.R
        elif self.mode == "place":
            d, b = self.state["distance"], self.state["bearing"]
            outer = self._relative_point(k, 1.05 * self._keep_out(), b)
            if np.hypot(*(p_a - outer)) < 0.05 * self._keep_out():
                self.state["inbound"] = True
            if self.state.get("inbound"):  # radially in along the sweep's start bearing
                target = self._relative_point(k, d, b)
            else:
                target, keep_out = outer, 0.95 * self._keep_out()
        elif self.mode == "probe":
            target = self._relative_point(k, self.state["distance"], self.state["bearing"])
        elif self.mode == "retreat":
            side = np.sign(wrap_angle(np.arctan2(*(p_a - p_v)[::-1]) - heading)) or 1.0
            target = self._relative_point(k, 1.1 * self._keep_out(), side * 0.75 * np.pi)
            keep_out = self._keep_out()
        else:  # collect
            if self.state.get("holding") or self.state.get("dwell", 0) > 0:
                return np.zeros(2)
            target, keep_out = self._relative_point(k, *self.state["target"]), 1.2 * self.eta
        return self._steer(p_a, target, p_v, keep_out)

    def _steer(self, p_a, target, centre, keep_out) -> NDArray[np.float64]:
        """Velocity towards ``target``, going round the disc ``keep_out`` about ``centre``."""
        to_target = target - p_a
        dist = float(np.hypot(*to_target))
        if keep_out is not None:
            off = p_a - centre
            r = float(np.hypot(*off))
            if r < keep_out:  # inside: leave radially
                return self.mu * off / max(r, 1e-12)
            t = np.clip(-(off @ to_target) / max(dist**2, 1e-18), 0.0, 1.0)
            if np.hypot(*(off + t * to_target)) < keep_out and dist > 0:  # segment cuts the disc
                beta = np.arcsin(min(1.0, keep_out / r))
                base = np.arctan2(-off[1], -off[0])
                goal_dir = np.arctan2(to_target[1], to_target[0])
                best = min((base + beta, base - beta), key=lambda a: abs(wrap_angle(a - goal_dir)))
                return self.mu * np.array([np.cos(best), np.sin(best)])
        speed = min(self.mu, dist / self.dt)
        return speed * to_target / dist if dist > 0 else np.zeros(2)
