"""What J holds: how much of the learned heading change is persistence (the victim keeping its
turn rate), and how many samples fall in each band of the attacker's bearing or distance.
``studies/learning_data.py`` is its command line.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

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
