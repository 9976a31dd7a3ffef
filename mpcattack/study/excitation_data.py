"""What J holds: how much of the learned heading change is persistence (the victim keeping its
turn rate), how many samples fall in each band of the attacker's bearing or distance, and how
much of the lost directional accuracy the noisy inputs and the noisy labels each cost.
``studies/learning_data.py`` is its command line.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpcattack.learning.dataset import Dataset
from mpcattack.metrics import mean_directional_accuracy
from mpcattack.model.avoidance import AvoidanceModel
from mpcattack.model.features import Q_IN

V2, BEARING, DISTANCE = (Q_IN.index(n) for n in ("v2", "bearing", "distance"))


def persistence(q_in: ArrayLike, q_out: ArrayLike, period: float) -> dict[str, float]:
    """Correlation of delta_theta with ``period * v2``, the std of delta_theta and the std of
    the residual delta_theta - period * v2 (rad); q_in (n, 6), q_out (n, 2)."""
    q, y = np.asarray(q_in, dtype=float), np.asarray(q_out, dtype=float)
    held = period * q[:, V2]
    residual = y[:, 1] - held
    corr = float(np.corrcoef(y[:, 1], held)[0, 1]) if held.std() > 0 and y[:, 1].std() > 0 \
        else float("nan")
    return {"correlation": corr, "delta_theta_std": float(y[:, 1].std()),
            "residual_std": float(residual.std()),
            "residual_max": float(np.abs(residual).max())}


def counts(values: ArrayLike, edges: ArrayLike) -> NDArray[np.int64]:
    """Samples per band [edges[i], edges[i+1]) (the last band includes its upper edge); values
    outside every band are not counted."""
    return np.histogram(np.asarray(values, dtype=float), bins=np.asarray(edges, dtype=float))[0]


def noise_split(data: Dataset, folds: int = 5, seed: int = 0,
                n_jobs: int | None = None) -> dict[tuple[str, str], float]:
    """Out-of-fold MDA against the true heading changes of f^ fitted (as ``learn`` fits it) on
    each pairing of Q_in and Q_out, estimated or true: ``{("estimated", "true"): mda, ...}``
    (inputs first). Estimated-estimated is ``learn``'s MDA, true-true its oracle's; the two
    mixed pairings show what the noisy inputs alone and the noisy labels alone cost."""
    from sklearn.model_selection import KFold

    q_in = {"estimated": data.q_in, "true": data.q_in_true}
    q_out = {"estimated": data.q_out, "true": data.q_out_true}
    split = list(KFold(folds, shuffle=True, random_state=seed).split(data.q_in))
    out = {}
    for x_name, x in q_in.items():
        for y_name, y in q_out.items():
            pred = np.empty_like(y)
            for train, test in split:
                model = AvoidanceModel(n_jobs=n_jobs, random_state=seed).fit(x[train], y[train])
                pred[test] = model.predict(x[test])
            out[(x_name, y_name)] = mean_directional_accuracy(pred[:, 1], data.q_out_true[:, 1])
    return out
