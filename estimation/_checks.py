"""Input validation shared by every public function of :mod:`estimation`.

Each helper raises :class:`ValueError` whose message starts with the argument's name, e.g.
``"positions: expected shape (n, 2) with n >= 3, got (2, 2)"``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray


def as_points(
    value: ArrayLike,
    name: str,
    *,
    min_samples: int = 3,
    allow_missing: bool = False,
) -> NDArray[np.float64]:
    """Return ``value`` as a float array of shape (n, 2) with n >= ``min_samples``.

    With ``allow_missing`` a row holding a NaN means "no measurement at this sample"; the row is
    returned as all-NaN. Infinite values are always rejected.
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"{name}: expected a numeric array of shape (n, 2), got {value!r}"
        ) from exc
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < min_samples:
        raise ValueError(f"{name}: expected shape (n, 2) with n >= {min_samples}, got {arr.shape}")
    if np.isinf(arr).any():
        row = int(np.flatnonzero(np.isinf(arr).any(axis=1))[0])
        raise ValueError(f"{name}: non-finite value in row {row}")
    nan_rows = np.isnan(arr).any(axis=1)
    if nan_rows.any():
        if not allow_missing:
            row = int(np.flatnonzero(nan_rows)[0])
            raise ValueError(f"{name}: non-finite value in row {row}")
        arr[nan_rows] = np.nan
    return arr


def as_measurement(value: ArrayLike | None, name: str = "z") -> NDArray[np.float64] | None:
    """Return one position measurement as shape (2,), or ``None`` if it is missing (None/NaN)."""
    if value is None:
        return None
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a position of shape (2,), got {value!r}") from exc
    if arr.shape != (2,):
        raise ValueError(f"{name}: expected a position of shape (2,), got shape {arr.shape}")
    if np.isinf(arr).any():
        raise ValueError(f"{name}: non-finite value {arr.tolist()}")
    if np.isnan(arr).any():
        return None
    return arr


def positive(value: Any, name: str) -> float:
    """Return ``value`` as a finite float > 0."""
    number = _as_float(value, name)
    if not number > 0.0:
        raise ValueError(f"{name}: expected a finite number > 0, got {value!r}")
    return number


def nonnegative(value: Any, name: str) -> float:
    """Return ``value`` as a finite float >= 0."""
    number = _as_float(value, name)
    if not number >= 0.0:
        raise ValueError(f"{name}: expected a finite number >= 0, got {value!r}")
    return number


def probability(value: Any, name: str) -> float:
    """Return ``value`` as a float in the open interval (0, 1)."""
    number = _as_float(value, name)
    if not 0.0 < number < 1.0:
        raise ValueError(f"{name}: expected a probability in (0, 1), got {value!r}")
    return number


def integer(value: Any, name: str, *, minimum: int) -> int:
    """Return ``value`` as an int >= ``minimum`` (bools are rejected)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return int(value)


def choice(value: Any, name: str, options: Iterable[str]) -> str:
    """Return ``value`` if it is one of ``options``."""
    opts = tuple(options)
    if value not in opts:
        raise ValueError(f"{name}: expected one of {opts}, got {value!r}")
    return str(value)


def state(value: ArrayLike, name: str, dim: int) -> NDArray[np.float64]:
    """Return a finite state vector of shape (dim,)."""
    arr = np.array(value, dtype=float).reshape(-1)
    if arr.shape != (dim,):
        raise ValueError(f"{name}: expected shape ({dim},), got {np.shape(value)}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: non-finite value {arr.tolist()}")
    return arr


def covariance(value: ArrayLike, name: str, dim: int) -> NDArray[np.float64]:
    """Return a finite, symmetric, positive semi-definite matrix of shape (dim, dim)."""
    arr = np.array(value, dtype=float)
    if arr.shape != (dim, dim):
        raise ValueError(f"{name}: expected shape ({dim}, {dim}), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: non-finite value")
    if not np.allclose(arr, arr.T, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(arr).max())):
        raise ValueError(f"{name}: matrix is not symmetric")
    if np.linalg.eigvalsh(arr).min() < -1e-9 * max(1.0, np.abs(arr).max()):
        raise ValueError(f"{name}: matrix is not positive semi-definite")
    return 0.5 * (arr + arr.T)


def _as_float(value: Any, name: str) -> float:
    if isinstance(value, bool):
        raise ValueError(f"{name}: expected a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a number, got {value!r}") from exc
    if not math.isfinite(number):
        raise ValueError(f"{name}: expected a finite number, got {value!r}")
    return number
