"""A recorded closed-loop run and its ``.npz`` file."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from mpcattack.files import atomic_open

_ARRAYS = (
    "time", "victim_pose", "victim_control", "attacker_position", "attacker_velocity",
    "attacker_active", "observation_step", "observation", "trial",
)


@dataclass
class Trajectory:
    """Arrays over K control steps (K + 1 instants).

    ``time`` (K+1,) s; ``victim_pose`` (K+1, 3) x, y, heading; ``victim_control`` (K, 2);
    ``attacker_position`` (K+1, 2); ``attacker_velocity`` (K, 2) applied velocity;
    ``attacker_active`` (K,) bool, nonzero move; ``observation_step`` (M,) control step of each
    sensor sample (the step the victim was measured at, earlier than its sensor instant under
    period jitter) and ``observation`` (M, 2) the noisy victim positions, one row per sensor
    instant (NaN where the sample was lost); ``trial`` (K+1,) the trial each instant belongs
    to (the victim restarts from its start after reaching its goal when a run repeats trials).
    ``meta`` counts ``observations_missing``, the ``sensor_faults`` by kind and the
    ``observations_rejected`` by the planner's tracker.
    """

    time: NDArray[np.float64]
    victim_pose: NDArray[np.float64]
    victim_control: NDArray[np.float64]
    attacker_position: NDArray[np.float64]
    attacker_velocity: NDArray[np.float64]
    attacker_active: NDArray[np.bool_]
    observation_step: NDArray[np.int64]
    observation: NDArray[np.float64]
    trial: NDArray[np.int64]
    meta: dict = field(default_factory=dict)  # scenario, victim, planner, seed, outcome, counts

    @property
    def steps(self) -> int:
        return len(self.victim_control)

    def save(self, path: str | Path) -> Path:
        """Write the run to ``path`` (npz), atomically (a killed write leaves the previous
        file); returns the path written."""
        path = Path(path)
        if path.suffix != ".npz":  # numpy appends it; return the file actually written
            path = path.with_name(path.name + ".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {k: getattr(self, k) for k in _ARRAYS}
        with atomic_open(path) as fh:
            np.savez_compressed(fh, **arrays, meta=np.array(json.dumps(self.meta)))
        return path

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in _ARRAYS}
            meta = json.loads(str(data["meta"]))
        return cls(**arrays, meta=meta)

    def sha256(self) -> str:
        """sha256 over the arrays (name, dtype, shape and bytes of each, in order), not
        ``meta``: two runs with the same digest took the same closed-loop path, bit for bit."""
        h = hashlib.sha256()
        for name in _ARRAYS:
            a = np.ascontiguousarray(getattr(self, name))
            h.update(f"{name}:{a.dtype.str}:{a.shape}\0".encode())
            h.update(a.tobytes())
        return h.hexdigest()

    def to_dict(self) -> dict:
        return asdict(self)
