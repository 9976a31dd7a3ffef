"""The measured numbers behind the estimation tests: the same setups and seeds as tests/estimation
(the synthetic tracks and the averaged NEES of ``estimation.synthetic``).

    python studies/estimation_checks.py
"""

import numpy as np

from estimation import (
    ConstantVelocityKF,
    UnicycleUKF,
    detect_reaction_onset,
    estimate_goal,
    finite_difference,
    steady_state_gain,
)
from estimation.synthetic import (
    DT,
    GOAL,
    SIGMA,
    angle_error,
    averaged_nees,
    circle_track,
    dwna_track,
    head_on_record,
    mean_goal_error,
    rmse,
    straight_tracks,
)


# 1. KF vs finite-difference velocity RMSE
def _kf_fd_velocity_rmse(seed, n=200):
    """Velocity RMSE of the CV Kalman filter and of finite differences on a straight track."""
    rng = np.random.default_rng(seed)
    truth = np.zeros((n, 4))
    truth[:, 2:] = [0.6 * np.cos(0.8), 0.6 * np.sin(0.8)]
    truth[:, :2] = np.arange(n)[:, None] * DT * truth[0, 2:]
    z = truth[:, :2] + rng.normal(0.0, SIGMA, (n, 2))
    s, _ = ConstantVelocityKF(DT, SIGMA, q=1e-3).filter(z)
    fd = finite_difference(z, DT)
    r_kf = rmse(s[1:, 2:], truth[1:, 2:])
    r_fd = rmse(np.c_[fd.vx, fd.vy][1:], truth[1:, 2:])
    return r_kf, r_fd


def check_kf_fd_test_seed():
    r_kf, r_fd = _kf_fd_velocity_rmse(1)
    return f"KF/FD velocity RMSE (test seed): {r_kf:.4f} / {r_fd:.4f} = {r_kf / r_fd:.3f}"


def check_kf_fd_other_seeds():
    ratios = []
    for seed in range(100, 150):
        r_kf, r_fd = _kf_fd_velocity_rmse(seed)
        ratios.append(r_kf / r_fd)
    return f"KF/FD ratio over 50 other seeds: mean {np.mean(ratios):.3f}, max {np.max(ratios):.3f}"


# 2. Averaged NEES vs the chi-square band
def check_anees(runs=200):
    anees, lo, hi = averaged_nees(runs)
    inside = np.mean((anees >= lo) & (anees <= hi))
    return (
        f"ANEES ({runs} runs, dim 4): time-mean {anees.mean():.3f}, "
        f"range [{anees.min():.3f}, {anees.max():.3f}], "
        f"band [{lo:.3f}, {hi:.3f}], steps inside {inside:.2%}"
    )


# 3. Steady-state gain vs control.dlqe
def check_steady_state_gain(model, q=0.1, steps=3000):
    kf = ConstantVelocityKF(DT, SIGMA, q=q, model=model)
    kf.set_state(np.zeros(kf.dim_x), np.eye(kf.dim_x))
    for _ in range(steps):
        kf.predict()
        kf.update(np.zeros(2))
    diff = np.abs(kf.gain - steady_state_gain(DT, SIGMA, q, model=model)).max()
    return f"steady-state gain |K_filter - K_dlqe|max ({model}): {diff:.2e}"


# 4. Goal estimate: error slopes, covariance NEES, Huber vs plain with outliers
def _error_table(sizes, errors):
    return dict(zip(sizes.tolist(), np.round(errors, 4).tolist(), strict=True))


def _log_slope(sizes, errors):
    return np.polyfit(np.log(sizes), np.log(errors), 1)[0]


def check_goal_slope_n_t():
    n_ts = np.array([10, 20, 40, 80, 160, 320])
    e_t = np.array([mean_goal_error(nt, 3) for nt in n_ts])
    return f"goal mean error vs n_t {_error_table(n_ts, e_t)} slope {_log_slope(n_ts, e_t):.3f}"


def check_goal_slope_n_z():
    n_zs = np.array([2, 4, 8, 16])
    e_z = np.array([mean_goal_error(30, nz, offset=10_000) for nz in n_zs])
    return f"goal mean error vs n_z {_error_table(n_zs, e_z)} slope {_log_slope(n_zs, e_z):.3f}"


def check_goal_nees(runs=300):
    g_nees = []
    for s in range(runs):
        est = estimate_goal(straight_tracks(np.random.default_rng(20_000 + s), 30, 3))
        d = est.position - GOAL
        g_nees.append(d @ np.linalg.solve(est.covariance, d))
    return f"goal covariance NEES mean (2 dof expected 2): {np.mean(g_nees):.3f}"


def check_goal_outliers(runs=40):
    plain, robust = [], []
    for s in range(runs):
        rng = np.random.default_rng(30_000 + s)
        tracks = straight_tracks(rng, 30, 3)
        for t in tracks:
            bad = rng.choice(30, 4, replace=False)
            t[bad] += rng.normal(0.0, 1.0, (4, 2))
        plain.append(np.linalg.norm(estimate_goal(tracks).position - GOAL))
        robust.append(np.linalg.norm(estimate_goal(tracks, robust=True).position - GOAL))
    return (
        f"goal with 13% outliers: median error plain {np.median(plain):.3f} m, "
        f"Huber {np.median(robust):.3f} m"
    )


# 5. UKF heading error on a circle
def _ukf_max_heading_error(seed, sigma, direction=1.0):
    """Largest heading error (deg) after the first 100 samples of a 500-sample circle."""
    rng = np.random.default_rng(seed)
    pos, heading, _ = circle_track(500, direction=direction)
    z = pos + rng.normal(0.0, sigma, pos.shape)
    st, _ = UnicycleUKF(DT, sigma, 1e-3, 1e-3).filter(z)
    return np.degrees(angle_error(st[100:, 2], heading[100:])).max()


def check_ukf_heading_1cm():
    worst = [
        _ukf_max_heading_error(seed, 0.01, direction)
        for direction in (1.0, -1.0)
        for seed in range(4)
    ]
    return (
        f"UKF heading error after 100 samples (sigma 1 cm, 8 runs): max {max(worst):.2f} deg, "
        f"per run {np.round(worst, 2).tolist()}"
    )


def check_ukf_heading_2cm():
    worst = [_ukf_max_heading_error(seed, 0.02) for seed in range(8)]
    return (
        f"UKF heading error at paper noise 2 cm (8 runs): max {max(worst):.2f} deg, "
        f"mean of maxima {np.mean(worst):.2f}"
    )


# 6. Smoother vs filter RMSE
def check_kf_smoother(n=300, q=0.05):
    rng = np.random.default_rng(7)
    truth = dwna_track(rng, n, q=q)
    z = truth[:, :2] + rng.normal(0.0, SIGMA, (n, 2))
    kf = ConstantVelocityKF(DT, SIGMA, q=q)
    f, _ = kf.filter(z)
    s, _ = kf.smooth(z)
    return (
        f"KF position RMSE filter {rmse(f[1:, :2], truth[1:, :2]):.4f} "
        f"smoother {rmse(s[1:, :2], truth[1:, :2]):.4f}; "
        f"velocity filter {rmse(f[1:, 2:], truth[1:, 2:]):.4f} "
        f"smoother {rmse(s[1:, 2:], truth[1:, 2:]):.4f}"
    )


def check_ukf_smoother(n=400, sigma=0.02, skip=50):
    rng = np.random.default_rng(21)
    pos, heading, _ = circle_track(n)
    z = pos + rng.normal(0.0, sigma, pos.shape)
    ukf = UnicycleUKF(DT, sigma, 1e-2, 1e-2)
    f, _ = ukf.filter(z)
    s, _ = ukf.smooth(z)

    def pos_rmse(a):
        return np.sqrt(np.mean(np.sum((a[skip:, :2] - pos[skip:]) ** 2, axis=1)))

    def heading_rmse(a):
        return np.degrees(np.sqrt(np.mean(angle_error(a[skip:, 2], heading[skip:]) ** 2)))

    return (
        f"UKF position RMSE filter {pos_rmse(f):.4f} smoother {pos_rmse(s):.4f}; "
        f"heading RMSE filter {heading_rmse(f):.2f} deg smoother {heading_rmse(s):.2f} deg"
    )


# 7. 20% dropped samples
def check_dropped_samples(n=400, q=0.05):
    rng = np.random.default_rng(3)
    truth = dwna_track(rng, n, q=q)
    z = truth[:, :2] + rng.normal(0.0, SIGMA, (n, 2))
    drop = np.zeros(n, dtype=bool)
    drop[2 + rng.choice(n - 2, n // 5, replace=False)] = True
    z[drop] = np.nan
    st, _ = ConstantVelocityKF(DT, SIGMA, q=q).filter(z)
    return (
        f"KF with {drop.mean():.0%} dropped: "
        f"position RMSE {rmse(st[1:, :2], truth[1:, :2]):.4f}, "
        f"velocity RMSE {rmse(st[1:, 2:], truth[1:, 2:]):.4f}"
    )


# 8. Reaction-onset offsets and false onsets
def _onset_offsets(pv, k0, sigma, seeds):
    offsets = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        offsets.append(detect_reaction_onset(pv + rng.normal(0, sigma, pv.shape), sigma) - k0)
    return np.unique(offsets, return_counts=True)


def check_onset_sudden_turn():
    pv, _, k0 = head_on_record()
    counts = _onset_offsets(pv, k0, 0.005, range(40))
    return f"sudden-turn onset offsets (sigma 5 mm, 40 seeds): {counts}"


def check_onset_gradual_turn():
    pv, _, k0 = head_on_record(omega=1.0)
    counts = _onset_offsets(pv, k0, 0.02, range(100, 130))
    return f"1 rad/s turn onset offsets (paper noise 2 cm, 30 seeds): {counts}"


def check_false_onsets(records=1000, n=200):
    known = estimated = 0
    for seed in range(records):
        rng = np.random.default_rng(50_000 + seed)
        a = rng.uniform(-np.pi, np.pi)
        sigma = rng.choice([0.005, 0.02])
        p = np.outer(np.arange(n) * 0.06, [np.cos(a), np.sin(a)]) + rng.normal(0.0, sigma, (n, 2))
        known += detect_reaction_onset(p, sigma) is not None
        estimated += detect_reaction_onset(p, None) is not None
    return (
        f"false onsets in {records} noise-only records of {n} samples: "
        f"sigma known {known}, sigma estimated {estimated}"
    )


def main():
    print(check_kf_fd_test_seed())
    print(check_kf_fd_other_seeds())
    print(check_anees())
    print(check_steady_state_gain("cv"))
    print(check_steady_state_gain("ca"))
    print(check_goal_slope_n_t())
    print(check_goal_slope_n_z())
    print(check_goal_nees())
    print(check_goal_outliers())
    print(check_ukf_heading_1cm())
    print(check_ukf_heading_2cm())
    print(check_kf_smoother())
    print(check_ukf_smoother())
    print(check_dropped_samples())
    print(check_onset_sudden_turn())
    print(check_onset_gradual_turn())
    print(check_false_onsets())


if __name__ == "__main__":
    main()
