"""The measured numbers behind the estimation tests (same setups and seeds as tests/estimation).

    python studies/estimation_checks.py
"""

import sys
from pathlib import Path

import numpy as np
from scipy.stats import chi2

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "estimation")]  # the tests' own helpers
import test_est_detection as td
import test_est_goal as tg
import test_est_kalman as tk
import test_est_unicycle as tu

from estimation import (
    ConstantVelocityKF,
    UnicycleUKF,
    detect_reaction_onset,
    estimate_goal,
    finite_difference,
    steady_state_gain,
)

DT, SIGMA = 0.1, 0.02
# 1. KF / FD velocity RMSE (test setup, seed 1; and mean over 50 seeds)
ratios = []
for seed in [1] + list(range(100, 150)):
    rng = np.random.default_rng(seed); n = 200
    truth = np.zeros((n, 4)); truth[:, 2:] = [0.6 * np.cos(0.8), 0.6 * np.sin(0.8)]
    truth[:, :2] = np.arange(n)[:, None] * DT * truth[0, 2:]
    z = truth[:, :2] + rng.normal(0.0, SIGMA, (n, 2))
    s, _ = ConstantVelocityKF(DT, SIGMA, q=1e-3).filter(z)
    fd = finite_difference(z, DT)
    r_kf = tk.rmse(s[1:, 2:], truth[1:, 2:]); r_fd = tk.rmse(np.c_[fd.vx, fd.vy][1:], truth[1:, 2:])
    ratios.append(r_kf / r_fd)
    if seed == 1:
        print(f"KF/FD velocity RMSE (test seed): {r_kf:.4f} / {r_fd:.4f} = {r_kf / r_fd:.3f}")
print(f"KF/FD ratio over 50 other seeds: mean {np.mean(ratios[1:]):.3f}, max {np.max(ratios[1:]):.3f}")

# 2. NEES
runs, n, q = 200, 60, 0.05
nees = np.zeros((runs, n))
for seed in range(runs):
    rng = np.random.default_rng(1000 + seed)
    truth = tk.dwna_track(rng, n, q); z = truth[:, :2] + rng.normal(0.0, SIGMA, (n, 2))
    st, cv = ConstantVelocityKF(DT, SIGMA, q).filter(z)
    e = st[1:] - truth[1:]
    nees[seed, 1:] = np.einsum("ki,kij,kj->k", e, np.linalg.inv(cv[1:]), e)
anees = nees[:, 1:].mean(axis=0)
lo, hi = chi2.ppf([0.025, 0.975], runs * 4) / runs
print(f"ANEES (200 runs, dim 4): time-mean {anees.mean():.3f}, range [{anees.min():.3f}, {anees.max():.3f}], "
      f"band [{lo:.3f}, {hi:.3f}], steps inside {np.mean((anees >= lo) & (anees <= hi)):.2%}")

# 3. gain
for model in ("cv", "ca"):
    kf = ConstantVelocityKF(DT, SIGMA, q=0.1, model=model)
    kf.set_state(np.zeros(kf.dim_x), np.eye(kf.dim_x))
    for _ in range(3000):
        kf.predict(); kf.update(np.zeros(2))
    print(f"steady-state gain |K_filter - K_dlqe|max ({model}): {np.abs(kf.gain - steady_state_gain(DT, SIGMA, 0.1, model=model)).max():.2e}")

# 4. goal slopes
n_ts = np.array([10, 20, 40, 80, 160, 320])
e_t = np.array([tg.mean_error(nt, 3) for nt in n_ts])
print("goal mean error vs n_t", dict(zip(n_ts.tolist(), np.round(e_t, 4).tolist())),
      f"slope {np.polyfit(np.log(n_ts), np.log(e_t), 1)[0]:.3f}")
n_zs = np.array([2, 4, 8, 16])
e_z = np.array([tg.mean_error(30, nz, offset=10_000) for nz in n_zs])
print("goal mean error vs n_z", dict(zip(n_zs.tolist(), np.round(e_z, 4).tolist())),
      f"slope {np.polyfit(np.log(n_zs), np.log(e_z), 1)[0]:.3f}")
g_nees = []
for s in range(300):
    est = estimate_goal(tg.straight_tracks(np.random.default_rng(20_000 + s), 30, 3))
    d = est.position - tg.GOAL; g_nees.append(d @ np.linalg.solve(est.covariance, d))
print(f"goal covariance NEES mean (2 dof expected 2): {np.mean(g_nees):.3f}")
plain, robust = [], []
for s in range(40):
    rng = np.random.default_rng(30_000 + s); tracks = tg.straight_tracks(rng, 30, 3)
    for t in tracks:
        bad = rng.choice(30, 4, replace=False); t[bad] += rng.normal(0.0, 1.0, (4, 2))
    plain.append(np.linalg.norm(estimate_goal(tracks).position - tg.GOAL))
    robust.append(np.linalg.norm(estimate_goal(tracks, robust=True).position - tg.GOAL))
print(f"goal with 13% outliers: median error plain {np.median(plain):.3f} m, Huber {np.median(robust):.3f} m")

# 5. UKF heading
worst = []
for direction in (1.0, -1.0):
    for seed in range(4):
        rng = np.random.default_rng(seed); pos, heading, omega = tu.circle(500, direction=direction)
        z = pos + rng.normal(0.0, 0.01, pos.shape)
        st, _ = UnicycleUKF(DT, 0.01, 1e-3, 1e-3).filter(z)
        err = np.degrees(tu.angle_error(st[100:, 2], heading[100:]))
        worst.append(err.max())
print(f"UKF heading error after 100 samples (sigma 1 cm, 8 runs): max {max(worst):.2f} deg, per run {np.round(worst, 2).tolist()}")
w2 = []
for seed in range(8):
    rng = np.random.default_rng(seed); pos, heading, omega = tu.circle(500)
    st, _ = UnicycleUKF(DT, 0.02, 1e-3, 1e-3).filter(pos + rng.normal(0.0, 0.02, pos.shape))
    w2.append(np.degrees(tu.angle_error(st[100:, 2], heading[100:])).max())
print(f"UKF heading error at paper noise 2 cm (8 runs): max {max(w2):.2f} deg, mean of maxima {np.mean(w2):.2f}")

# 6. smoother vs filter
rng = np.random.default_rng(7); truth = tk.dwna_track(rng, 300, q=0.05)
z = truth[:, :2] + rng.normal(0.0, SIGMA, (300, 2)); kf = ConstantVelocityKF(DT, SIGMA, q=0.05)
f, _ = kf.filter(z); s, _ = kf.smooth(z)
print(f"KF position RMSE filter {tk.rmse(f[1:, :2], truth[1:, :2]):.4f} smoother {tk.rmse(s[1:, :2], truth[1:, :2]):.4f}; "
      f"velocity filter {tk.rmse(f[1:, 2:], truth[1:, 2:]):.4f} smoother {tk.rmse(s[1:, 2:], truth[1:, 2:]):.4f}")
rng = np.random.default_rng(21); pos, heading, _ = tu.circle(400); z = pos + rng.normal(0.0, 0.02, pos.shape)
u = UnicycleUKF(DT, 0.02, 1e-2, 1e-2); f, _ = u.filter(z); s, _ = u.smooth(z)
rm = lambda a: np.sqrt(np.mean(np.sum((a[50:, :2] - pos[50:]) ** 2, axis=1)))
hd = lambda a: np.degrees(np.sqrt(np.mean(tu.angle_error(a[50:, 2], heading[50:]) ** 2)))
print(f"UKF position RMSE filter {rm(f):.4f} smoother {rm(s):.4f}; heading RMSE filter {hd(f):.2f} deg smoother {hd(s):.2f} deg")

# 7. dropped samples
rng = np.random.default_rng(3); n = 400; truth = tk.dwna_track(rng, n, q=0.05)
z = truth[:, :2] + rng.normal(0.0, SIGMA, (n, 2)); drop = np.zeros(n, dtype=bool); drop[2 + rng.choice(n - 2, n // 5, replace=False)] = True; z[drop] = np.nan
st, _ = ConstantVelocityKF(DT, SIGMA, q=0.05).filter(z)
print(f"KF with {drop.mean():.0%} dropped: position RMSE {tk.rmse(st[1:, :2], truth[1:, :2]):.4f}, velocity RMSE {tk.rmse(st[1:, 2:], truth[1:, 2:]):.4f}")

# 8. detection
pv, pa, k0 = td.head_on_record(); off = []
for seed in range(40):
    rng = np.random.default_rng(seed); off.append(detect_reaction_onset(pv + rng.normal(0, 0.005, pv.shape), 0.005) - k0)
print("sudden-turn onset offsets (sigma 5 mm, 40 seeds):", np.unique(off, return_counts=True))
off = []
for seed in range(30):
    rng = np.random.default_rng(100 + seed); pv, pa, k0 = td.head_on_record(omega=1.0)
    off.append(detect_reaction_onset(pv + rng.normal(0, 0.02, pv.shape), 0.02) - k0)
print("1 rad/s turn onset offsets (paper noise 2 cm, 30 seeds):", np.unique(off, return_counts=True))
hits = [0, 0]
for seed in range(1000):
    rng = np.random.default_rng(50_000 + seed); a = rng.uniform(-np.pi, np.pi); sg = rng.choice([0.005, 0.02])
    p = np.outer(np.arange(200) * 0.06, [np.cos(a), np.sin(a)]) + rng.normal(0.0, sg, (200, 2))
    hits[0] += detect_reaction_onset(p, sg) is not None; hits[1] += detect_reaction_onset(p, None) is not None
print(f"false onsets in 1000 noise-only records of 200 samples: sigma known {hits[0]}, sigma estimated {hits[1]}")
