"""onset_changepoint: a change-point fit dates a gentle reaction without threshold lag."""

import numpy as np
import pytest

from estimation import detect_reaction_onset, onset_changepoint


def _record(t0: float, accel: tuple[float, float], sigma: float, rng, n: int = 60):
    t = np.arange(n, dtype=float)
    p = np.column_stack([0.06 * t, np.zeros(n)])
    p += 0.5 * np.outer(np.maximum(t - t0, 0.0) ** 2, accel)
    return p + rng.normal(0.0, sigma, p.shape)


def test_noise_free_onset_is_exact_on_the_grid():
    z = _record(30.25, (-0.002, 0.004), 0.0, np.random.default_rng(0))
    assert onset_changepoint(z, n_ref=10, resolution=4) == pytest.approx(30.25, abs=1e-12)


def test_unbiased_and_earlier_than_a_threshold_test():
    rng = np.random.default_rng(1)
    t0, errors, lags = 30.3, [], []
    for _ in range(100):
        z = _record(t0, (-0.002, 0.004), 0.02, rng)
        errors.append(onset_changepoint(z[:50], n_ref=10) - t0)
        lags.append(detect_reaction_onset(z, 0.02, n_ref=10) - t0)
    assert abs(np.mean(errors)) < 0.3  # unbiased within 0.3 samples
    assert np.std(errors) < 1.0
    assert np.mean(lags) > np.mean(errors) + 1.0  # the 3-sigma test dates a gentle turn late


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"positions": np.zeros((3, 2))}, "positions"), ({"n_ref": 1}, "n_ref"),
     ({"resolution": 0}, "resolution"), ({"n_ref": 59}, "positions")],
)
def test_bad_input_names_the_argument(kwargs, match):
    args = {"positions": _record(30.0, (0.0, 0.004), 0.01, np.random.default_rng(2)), **kwargs}
    with pytest.raises(ValueError, match=match):
        onset_changepoint(**args)


def test_missing_rows_are_fitted_at_their_own_times():
    """A noise-free record with its onset at 30.25: every third row missing (NaN), the fit
    on the others at their times finds the same onset; a record without 4 rows is refused."""
    z = _record(30.25, (-0.002, 0.004), 0.0, np.random.default_rng(0), n=50)
    assert onset_changepoint(z, n_ref=10) == 30.25
    gappy = z.copy()
    gappy[1::3] = np.nan
    assert onset_changepoint(gappy, n_ref=10) == 30.25
    gappy[3:] = np.nan
    with pytest.raises(ValueError, match="^positions: expected at least 4 non-missing rows"):
        onset_changepoint(gappy, n_ref=2)
