"""Reaction onset, detection radius and angles on hand-made excitation records."""

import numpy as np
import pytest

from estimation import (
    detect_reaction_onset,
    heading_test,
    infer_detection_angles,
    infer_detection_radius,
    reaction_onset,
)
from estimation.synthetic import (
    DETECTION_RADIUS,
    DT,
    SPEED,
    head_on_record,
    unit_vector,
)


def sweep_record(side, alpha_edge=1.309, n=140, heading=-0.6, distance=2.0):
    """Victim drives straight; the attacker keeps ``distance`` from it at bearing
    side * 90 deg for 20 samples, then sweeps towards the heading by 1 deg per sample. The
    victim swerves away by 30 deg at the first sample with |bearing| <= alpha_edge (rad,
    default 75 deg)."""
    pv, pa = np.zeros((n, 2)), np.zeros((n, 2))
    pos, k0, bearings = np.zeros(2), None, np.zeros(n)
    victim_heading = heading
    for k in range(n):
        bearing = side * (np.radians(90.0) - np.radians(1.0) * max(0, k - 20))
        bearings[k] = bearing
        pv[k] = pos
        pa[k] = pos + distance * unit_vector(heading + bearing)
        if k0 is None and abs(bearing) <= alpha_edge + 1e-12:
            k0 = k
            victim_heading -= side * np.radians(30.0)
        pos = pos + SPEED * DT * unit_vector(victim_heading)
    return pv, pa, k0, bearings[k0]


def test_sudden_turn_onset_is_found():
    pv, pa, k0 = head_on_record()
    closing = 2 * SPEED * DT  # victim-attacker distance change per sample
    offsets = []
    for seed in range(40):
        rng = np.random.default_rng(seed)
        sigma = 0.005
        z = pv + rng.normal(0.0, sigma, pv.shape)
        k = detect_reaction_onset(z, sigma)
        assert k is not None
        offsets.append(k - k0)
        radius = infer_detection_radius(z, pa, sigma)
        assert DETECTION_RADIUS - 2 * closing <= radius <= DETECTION_RADIUS + 2 * closing
    offsets = np.array(offsets)
    assert np.all(np.abs(offsets) <= 2) and np.mean(offsets == 0) >= 0.85, offsets


def test_noise_free_records_give_the_exact_onset():
    pv, pa, k0 = head_on_record()
    onset = reaction_onset(pv, pa, sigma=1e-4)
    assert onset.index == k0
    assert onset.distance == pytest.approx(np.linalg.norm(pa[k0] - pv[k0]))
    assert abs(onset.bearing) < 1e-3 and onset.heading == pytest.approx(np.pi / 4)
    pv, pa, k0 = head_on_record(omega=1.0)
    assert detect_reaction_onset(pv, sigma=1e-4) == k0


def test_gradual_turn_onset_under_paper_noise():
    # paper-sim noise (sigma = 0.02 m at 6 cm per sample) and a 1 rad/s turn: with the
    # automatic lag the onset is dated a few samples late, never early by more than one
    offsets = []
    for seed in range(30):
        rng = np.random.default_rng(100 + seed)
        pv, pa, k0 = head_on_record(omega=1.0)
        k = detect_reaction_onset(pv + rng.normal(0.0, 0.02, pv.shape), 0.02)
        assert k is not None
        offsets.append(k - k0)
    offsets = np.array(offsets)
    assert np.all((offsets >= -1) & (offsets <= 6)) and np.median(offsets) <= 4, offsets


@pytest.mark.parametrize("sigma_known", [True, False])
def test_pure_noise_never_triggers(sigma_known):
    # straight motion plus noise, no reaction: no onset over many seeds
    hits = 0
    for seed in range(300):
        rng = np.random.default_rng(5000 + seed)
        a = rng.uniform(-np.pi, np.pi)
        sigma = rng.choice([0.005, 0.02])
        p = np.outer(np.arange(200) * SPEED * DT, unit_vector(a))
        p += rng.normal(0.0, sigma, (200, 2))
        hits += detect_reaction_onset(p, sigma if sigma_known else None) is not None
    assert hits == 0


def test_heading_test_statistics_under_noise():
    z = []
    for seed in range(200):
        rng = np.random.default_rng(9000 + seed)
        p = np.outer(np.arange(150) * SPEED * DT, unit_vector(0.3))
        p += rng.normal(0.0, 0.01, (150, 2))
        t = heading_test(p, 0.01, lag=3)
        ok = np.isfinite(t.deviation)
        z.append(t.deviation[ok] / t.std[ok])
    z = np.concatenate(z)
    assert abs(np.std(z) - 1.0) < 0.05 and abs(np.mean(z)) < 0.05


def test_detection_angles_from_bearing_sweeps():
    rng = np.random.default_rng(2)
    sigma = 0.005
    low_v, low_a, _, low_true = sweep_record(-1.0)
    high_v, high_a, _, high_true = sweep_record(+1.0)
    low, high = infer_detection_angles(
        (low_v + rng.normal(0, sigma, low_v.shape), low_a),
        (high_v + rng.normal(0, sigma, high_v.shape), high_a),
        sigma,
    )
    assert abs(low - low_true) < np.radians(1.5) and abs(high - high_true) < np.radians(1.5)
    assert low < 0.0 < high


def test_no_reaction_gives_none():
    rng = np.random.default_rng(0)
    p = np.outer(np.arange(100) * 0.06, unit_vector(1.0)) + rng.normal(0, 0.01, (100, 2))
    attacker = p + 5.0
    assert infer_detection_radius(p, attacker, 0.01) is None
    assert reaction_onset(p, attacker, 0.01) is None
    assert infer_detection_angles((p, attacker), (p, attacker), 0.01) == (None, None)


def test_stationary_victim_is_rejected():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="positions: the victim does not move significantly"):
        detect_reaction_onset(rng.normal(0.0, 0.02, (100, 2)), 0.02)


def test_large_coordinates_and_pixel_units():
    # the same record far from the origin and scaled to pixels gives the same onset
    rng = np.random.default_rng(3)
    pv, pa, k0 = head_on_record()
    noise = rng.normal(0.0, 0.005, pv.shape)
    base = detect_reaction_onset(pv + noise, 0.005)
    shifted = detect_reaction_onset(pv + noise + [4.0e5, 5.5e6], 0.005)  # UTM-like metres
    pixels = detect_reaction_onset((pv + noise) * 925.0, 0.005 * 925.0)
    assert base == shifted == pixels and abs(base - k0) <= 1
