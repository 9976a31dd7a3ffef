"""Goal estimate from straight (or polynomial) victim tracks, Theorem 1 of the paper."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from estimation import _checks

_HUBER_K = 1.345  # Huber threshold in units of the residual std (95% efficiency)
_MAD_TO_STD = 1.4826


@dataclass(frozen=True)
class TrackFit:
    """One fitted track: the curve ``c + t d + P(t) n`` with ``P = np.poly1d(coefficients)``.

    ``centroid`` (2,), unit ``direction`` d (2,) pointing along the motion, unit ``normal`` n (2,)
    (d rotated by +90 deg), ``coefficients`` (order + 1,) highest power first, ``sigma`` the
    residual std across the track (length units), ``n_points`` the number of points,
    ``gram_inverse`` the inverse of ``X^T X`` for the fit's design matrix X (for the leverage).
    """

    centroid: NDArray[np.float64]
    direction: NDArray[np.float64]
    normal: NDArray[np.float64]
    coefficients: NDArray[np.float64]
    sigma: float
    n_points: int
    gram_inverse: NDArray[np.float64]

    def offset(self, p: NDArray[np.float64]) -> float:
        """Signed distance (along ``normal``) of point ``p`` (2,) from the fitted curve."""
        rel = p - self.centroid
        return float(rel @ self.normal - np.polyval(self.coefficients, rel @ self.direction))

    def offset_std(self, p: NDArray[np.float64]) -> float:
        """Std of :meth:`offset` at ``p`` due to the fit (regression prediction std)."""
        t = float((p - self.centroid) @ self.direction)
        basis = t ** np.arange(len(self.coefficients) - 1, -1, -1)
        return self.sigma * float(np.sqrt(basis @ self.gram_inverse @ basis))


@dataclass(frozen=True)
class GoalEstimate:
    """Least-squares goal estimate p^_g.

    ``position`` (2,) and its ``covariance`` (2, 2) (length units, length^2), ``n_tracks`` used,
    polynomial ``order``, whether the ``robust`` (Huber) fit was used, ``residual_rms`` the rms
    offset of ``position`` from the fitted tracks (length units), and the per-track ``fits``.
    """

    position: NDArray[np.float64]
    covariance: NDArray[np.float64]
    n_tracks: int
    order: int
    robust: bool
    residual_rms: float
    fits: tuple[TrackFit, ...]


def estimate_goal(
    tracks: Sequence[ArrayLike] | ArrayLike,
    order: int = 1,
    robust: bool = False,
) -> GoalEstimate:
    """Theorem 1: fit each track, then intersect the fitted tracks in the least-squares sense.

    ``tracks`` is a sequence of arrays of shape (n_t, 2) (n_t >= max(3, order + 2)), each the
    noisy positions of the victim driving towards its goal. Each track is fitted in its own
    principal-axis frame (so vertical tracks are fine): for ``order=1`` this is the total
    least-squares line ``n . p = n . c`` (normal form), for ``order > 1`` the offset across the
    track is a polynomial of that order in the coordinate along it (eq. 33). The goal is the
    point closest to all fitted tracks (eq. 43), each track weighted by the inverse variance of
    its fitted offset at the goal (the residual variance of the track fit times the regression
    leverage there); ``covariance`` follows from the same weights (Gauss-Newton). ``robust=True``
    uses a Huber loss (``scipy.optimize.least_squares(loss="huber")``) in every track fit and in
    the intersection, for tracks containing outliers.

    Raises ``ValueError`` for fewer than two tracks or when all fitted tracks are parallel.
    """
    order = _checks.integer(order, "order", minimum=1)
    robust = bool(robust)
    if isinstance(tracks, np.ndarray) and tracks.ndim != 3:
        raise ValueError(f"tracks: expected a sequence of (n, 2) arrays, got shape {tracks.shape}")
    if isinstance(tracks, str | bytes) or not isinstance(tracks, Sequence | np.ndarray):
        raise ValueError(f"tracks: expected a sequence of (n, 2) arrays, got {type(tracks)!r}")
    if len(tracks) < 2:
        raise ValueError(f"tracks: need at least two non-parallel tracks, got {len(tracks)}")
    min_points = max(3, order + 2)
    fits = tuple(
        _fit_track(
            _checks.as_points(t, f"tracks[{i}]", min_samples=min_points),
            order,
            robust,
            f"tracks[{i}]",
        )
        for i, t in enumerate(tracks)
    )
    normals = np.array([f.normal for f in fits])
    spread = np.linalg.eigvalsh(normals.T @ normals / len(fits))[0]
    if spread < 1e-10:
        raise ValueError(
            "tracks: need at least two non-parallel tracks; all fitted tracks are parallel"
        )
    # eq. (43) in normal form, unweighted: the starting point
    offsets = np.array([f.normal @ f.centroid for f in fits])
    p = np.linalg.lstsq(normals, offsets, rcond=None)[0]
    scale = float(max(np.abs(np.concatenate([f.centroid for f in fits])).max(), 1.0))
    loss = "huber" if robust and len(fits) > 2 else "linear"
    p, covariance = _intersect(fits, p, loss, scale)
    residuals = np.array([f.offset(p) for f in fits])
    return GoalEstimate(
        position=np.array(p, dtype=float),
        covariance=covariance,
        n_tracks=len(fits),
        order=order,
        robust=robust,
        residual_rms=float(np.sqrt(np.mean(residuals**2))),
        fits=fits,
    )


def _intersect(
    fits: tuple[TrackFit, ...], p: NDArray[np.float64], loss: str, scale: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Weighted least-squares point closest to all fitted tracks, and its covariance.

    The weights (inverse offset variances) depend on where the point is, so the problem is
    re-solved with the weights at the previous solution until it stops moving.
    """
    linear = loss == "linear" and all(len(f.coefficients) == 2 for f in fits)
    for _ in range(50):
        stds = np.array([max(f.offset_std(p), 1e-12 * scale) for f in fits])
        if linear:  # offsets are affine in p: n . (p - c) - P(t) with P of degree 1
            rows = np.array([f.normal - f.coefficients[0] * f.direction for f in fits])
            jac = rows / stds[:, None]
            rhs = -np.array([f.offset(np.zeros(2)) for f in fits]) / stds
            new = np.linalg.lstsq(jac, rhs, rcond=None)[0]
        else:
            # solve for the step from p: scipy's trust region starts with radius |x0 / x_scale|,
            # which would be ~0 for a goal near the origin
            result = least_squares(
                lambda step, s=stds, base=p: np.array([f.offset(base + step) for f in fits]) / s,
                np.zeros(2),
                loss=loss,
                f_scale=_HUBER_K,
                x_scale=float(np.median(stds)),
            )
            new, jac = p + result.x, np.asarray(result.jac, dtype=float)
        moved = float(np.linalg.norm(new - p))
        p = np.asarray(new, dtype=float)
        if moved <= 1e-10 * scale:
            break
    covariance = np.linalg.pinv(jac.T @ jac)
    return p, 0.5 * (covariance + covariance.T)


def _fit_track(points: NDArray[np.float64], order: int, robust: bool, name: str) -> TrackFit:
    """Fit one track in its principal-axis frame (see :func:`estimate_goal`)."""
    n = points.shape[0]
    centroid = points.mean(axis=0)
    rel = points - centroid
    lam, vec = np.linalg.eigh(rel.T @ rel)
    if lam[1] <= 1e-24 * max(1.0, float(np.abs(points).max()) ** 2) or lam[1] <= 4.0 * lam[0]:
        raise ValueError(f"{name}: points do not spread along a direction (no usable track)")
    direction = vec[:, 1]
    if direction @ (points[-1] - points[0]) < 0.0:
        direction = -direction
    normal = np.array([-direction[1], direction[0]])
    t = rel @ direction
    r = rel @ normal
    X = np.vander(t, order + 1)
    coef = np.linalg.lstsq(X, r, rcond=None)[0]
    residual = r - X @ coef
    dof = n - order - 1
    if robust:
        floor = 1e-12 * max(1.0, float(np.abs(points).max()))
        span = max(float(np.abs(t).max()), 1e-300)
        for _ in range(3):  # Huber fit, scale re-estimated from its residuals (MAD)
            scale = max(_MAD_TO_STD * float(np.median(np.abs(residual))), floor)
            f_scale = _HUBER_K * scale
            # solve for the correction to the current coefficients (see _intersect)
            fit = least_squares(
                lambda dc, c0=coef: X @ (c0 + dc) - r,
                np.zeros(order + 1),
                jac=lambda dc: X,
                loss="huber",
                f_scale=f_scale,
                x_scale=f_scale / span ** np.arange(order, -1, -1),
            )
            coef = coef + fit.x
            residual = r - X @ coef
        scale = max(_MAD_TO_STD * float(np.median(np.abs(residual))), floor)
        inliers = np.abs(residual) <= 3.0 * scale
        dof_in = max(int(inliers.sum()) - order - 1, 1)
        sigma = float(np.sqrt(np.sum(residual[inliers] ** 2) / dof_in))
    else:
        sigma = float(np.sqrt(np.sum(residual**2) / dof))
    return TrackFit(
        centroid=centroid,
        direction=direction,
        normal=normal,
        coefficients=np.asarray(coef, dtype=float),
        sigma=sigma,
        n_points=n,
        gram_inverse=np.linalg.inv(X.T @ X),
    )


def goal_on_track(positions: ArrayLike, prior: ArrayLike) -> NDArray[np.float64]:
    """The goal (2,) of a robot that drives straight toward it, from one straight track of
    noisy positions (n, 2) (n >= 3, in the order driven; NaN rows skipped): on the track's
    total least-squares line (Theorem 1's track fit), the point closest to ``prior`` (2,), the
    goal believed before. One track gives the goal's direction only; its distance along the
    line comes from the prior (two or more tracks: :func:`estimate_goal`). Raises
    ``ValueError`` when the points do not spread along a direction.
    """
    p = _checks.as_points(positions, "positions", allow_missing=True)
    p = p[~np.isnan(p[:, 0])]
    if len(p) < 3:
        raise ValueError(f"positions: need at least three rows without NaN, got {len(p)}")
    g0 = np.asarray(prior, dtype=float).reshape(-1)
    if g0.shape != (2,) or not np.isfinite(g0).all():
        raise ValueError(f"prior: expected a finite point (2,), got {prior!r}")
    fit = _fit_track(p, 1, False, "positions")
    return fit.centroid + float((g0 - fit.centroid) @ fit.direction) * fit.direction
