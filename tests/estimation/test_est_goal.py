"""estimate_goal (Theorem 1): exactness, convergence rates, robustness, degenerate inputs."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from estimation import estimate_goal
from estimation.synthetic import GOAL, mean_goal_error, straight_tracks


def test_noise_free_tracks_meet_at_the_goal_including_vertical_ones():
    vertical = np.c_[np.full(8, 3.0), np.linspace(0.0, 5.0, 8)]
    horizontal = np.c_[np.linspace(-4.0, 1.0, 8), np.full(8, 7.0)]
    oblique = np.c_[np.linspace(0.0, 2.0, 8), 7.0 - np.linspace(3.0, 1.0, 8)]
    est = estimate_goal([vertical, horizontal, oblique])
    np.testing.assert_allclose(est.position, [3.0, 7.0], atol=1e-9)
    assert est.n_tracks == 3 and est.order == 1 and not est.robust
    assert est.covariance.shape == (2, 2)
    assert est.residual_rms < 1e-9


def test_error_shrinks_with_points_per_track():
    n_ts = np.array([10, 20, 40, 80, 160, 320])
    errors = np.array([mean_goal_error(n_t, 3) for n_t in n_ts])
    slope = np.polyfit(np.log(n_ts), np.log(errors), 1)[0]
    assert slope <= -0.4, (slope, errors)


def test_error_shrinks_with_number_of_tracks():
    n_zs = np.array([2, 4, 8, 16])
    errors = np.array([mean_goal_error(30, n_z, offset=10_000) for n_z in n_zs])
    assert np.all(np.diff(errors) < 0.0), errors
    assert np.polyfit(np.log(n_zs), np.log(errors), 1)[0] <= -0.3, errors


def test_covariance_is_consistent():
    nees = []
    for s in range(300):
        est = estimate_goal(straight_tracks(np.random.default_rng(20_000 + s), 30, 3))
        d = est.position - GOAL
        nees.append(d @ np.linalg.solve(est.covariance, d))
    assert 1.5 < np.mean(nees) < 3.0  # chi-square with 2 dof: mean 2


def test_robust_fit_resists_outliers():
    plain, robust = [], []
    for s in range(40):
        rng = np.random.default_rng(30_000 + s)
        tracks = straight_tracks(rng, 30, 3)
        for t in tracks:
            bad = rng.choice(30, 4, replace=False)
            t[bad] += rng.normal(0.0, 1.0, (4, 2))
        plain.append(np.linalg.norm(estimate_goal(tracks).position - GOAL))
        robust.append(np.linalg.norm(estimate_goal(tracks, robust=True).position - GOAL))
    assert np.median(robust) < 0.3 * np.median(plain), (np.median(robust), np.median(plain))
    assert estimate_goal(tracks, robust=True).robust


def test_polynomial_tracks():
    # parabolic approach paths that pass through the goal: in a local frame the path is
    # (s - s_g, c (s^2 - s_g^2)), observed for s in [-4, 4] (symmetric about the vertex, so the
    # principal axes of the points are the local axes) and reaching the goal at s = s_g = 8;
    # a second-order fit recovers the goal, a straight line does not
    rng = np.random.default_rng(4)
    tracks = []
    for angle, curv in [(0.2, 0.02), (1.9, -0.015), (3.6, 0.01)]:
        s = np.linspace(-4.0, 4.0, 80)
        local = np.c_[s - 8.0, curv * (s**2 - 64.0)]
        rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        tracks.append(GOAL + local @ rot.T + rng.normal(0.0, 0.005, (80, 2)))
    quadratic = estimate_goal(tracks, order=2)
    straight = estimate_goal(tracks, order=1)
    err_quadratic = np.linalg.norm(quadratic.position - GOAL)
    assert err_quadratic < 0.05
    assert np.linalg.norm(straight.position - GOAL) > 5 * err_quadratic
    assert quadratic.order == 2 and len(quadratic.fits[0].coefficients) == 3


def test_fewer_than_two_non_parallel_tracks():
    line = np.c_[np.linspace(0.0, 5.0, 10), np.linspace(0.0, 5.0, 10)]
    with pytest.raises(ValueError, match="tracks: need at least two non-parallel tracks"):
        estimate_goal([line])
    with pytest.raises(ValueError, match="parallel"):
        estimate_goal([line, line + [1.0, 0.0], line + [0.0, 3.0]])
    with pytest.raises(ValueError, match=r"tracks\[1\]: points do not spread"):
        estimate_goal([line, np.ones((10, 2))])


@settings(max_examples=25, deadline=None, database=None)
@given(
    angle=st.floats(-np.pi, np.pi),
    shift=st.tuples(st.floats(-100, 100), st.floats(-100, 100)),
    seed=st.integers(0, 2**16),
)
def test_estimate_is_equivariant_under_rigid_motions(angle, shift, seed):
    # rotating and translating the tracks moves the estimate the same way (the fit has no
    # preferred axis: vertical tracks are as good as any)
    tracks = straight_tracks(np.random.default_rng(seed), 12, 3)
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    moved = [t @ rot.T + np.array(shift) for t in tracks]
    base = estimate_goal(tracks)
    est = estimate_goal(moved)
    np.testing.assert_allclose(est.position, rot @ base.position + np.array(shift), atol=1e-7)
    np.testing.assert_allclose(est.covariance, rot @ base.covariance @ rot.T, atol=1e-10)
