"""Learning: the eq. (24) features, the SVR avoidance model and its files, the learning metrics,
the dataset helpers, and Algorithm 1 end to end on the paper-sim preset."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import chi2
from sklearn.compose import TransformedTargetRegressor
from sklearn.model_selection import GridSearchCV, KFold
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVR
from threadpoolctl import threadpool_limits

from mpcattack.errors import InputError, LearningFailed
from mpcattack.learning.dataset import (
    _rate,
    _samples,
    build_dataset,
    online_record,
    smoothed_record,
    true_record,
)
from mpcattack.learning.excitation import ExcitationLog
from mpcattack.metrics import learning_metrics, mean_directional_accuracy
from mpcattack.model.avoidance import FORMAT_VERSION, AvoidanceModel, RBFExpansion
from mpcattack.model.features import (
    CHORD_FACTOR,
    FEATURES,
    Q_IN,
    Q_OUT,
    displacement,
    feature_map,
    q_in,
    q_out,
)
from mpcattack.scenarios import load_scenario
from mpcattack.tracking import VictimTracker
from mpcattack.victims import make_victim
from mpcattack.world.simulator import Simulator

T = 0.1  # sensor period of the synthetic victim, s
GRID = {"C": [1.0, 10.0], "epsilon": [0.05], "gamma": [0.1, 0.3]}


def true_map(q: np.ndarray) -> np.ndarray:
    """The synthetic victim's noiseless Q_out of Q_in (n, 6)."""
    theta_dev, v, _, a, d, b = q.T
    ds = T * (v + 0.5 * a * T) * (1 - 0.3 * np.exp(-d) * (1 + np.cos(b)) / 2)
    dth = -0.6 * np.sin(b) * np.exp(-0.5 * d) - 0.3 * np.sin(theta_dev)
    return np.column_stack([ds, dth])


def synthetic(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Q_in in the ranges of a real excitation run, Q_out from a smooth known map plus noise."""
    rng = np.random.default_rng(seed)
    q = np.column_stack([
        rng.uniform(-1, 1, n), rng.uniform(0.3, 0.6, n), rng.uniform(-1, 1, n),
        rng.normal(0, 0.3, n), rng.uniform(0.5, 2.5, n), rng.uniform(-1.2, 1.2, n),
    ])
    return q, true_map(q) + rng.normal(0, [0.002, 0.01], (n, 2))


@pytest.fixture(scope="module")
def data():
    return synthetic(150, seed=0)


@pytest.fixture(scope="module")
def model(data):
    return AvoidanceModel(
        param_grid=GRID, kinematics="holonomic", detection_radius=2.5,
        detection_angle=(-1.3, 1.25), goal=(12.0, 11.5), sensor_period=T,
        info={"scenario": "synthetic", "seed": 0, "nested": {"a": [1, 2]}},
    ).fit(*data)


@pytest.fixture(scope="module")
def test_q():
    return synthetic(300, seed=1)[0]


# ---- features ----------------------------------------------------------------------------------
def test_names_follow_notation():
    assert Q_IN == ("theta_dev", "v1", "v2", "accel", "distance", "bearing")
    assert Q_OUT == ("delta_s", "delta_theta")
    assert len(FEATURES) == 10


def test_feature_map_hand_values():
    row = [0.5, 0.4, -0.2, 0.1, 1.5, -0.7]
    expected = [math.sin(0.5), math.cos(0.5), 0.4, -0.2, 0.1, 1.5, math.sin(-0.7), math.cos(-0.7),
                math.sin(-0.2), math.cos(-0.2)]  # bearing from the goal direction: -0.7 + 0.5
    np.testing.assert_allclose(feature_map(row), [expected], rtol=0, atol=1e-15)
    # +-pi are the same angle: no branch cut in the features
    a, b = feature_map([[math.pi, 0, 0, 0, 1, -math.pi]]), feature_map([[-math.pi, 0, 0, 0, 1,
                                                                          math.pi]])
    np.testing.assert_allclose(a, b, atol=1e-15)
    assert feature_map(np.zeros((4, 6))).shape == (4, 10)


def test_a_holonomic_robots_inputs_come_from_the_online_tracker():
    """J's Q_in of a holonomic victim is what ``VictimTracker`` reported at each row (restarted
    per trial, as in an attack), its Q_out the smoothed record's."""
    sc = load_scenario("paper-sim")
    traj = Simulator(sc, make_victim("apf"), seed=2).run()
    online = online_record(traj, sc, "holonomic")
    smooth = smoothed_record(traj, sc, "holonomic")
    tracker = VictimTracker("holonomic", sc)
    first = np.flatnonzero(traj.trial[traj.observation_step] == 0)
    for r in first:
        est = tracker.update(traj.observation[r])
    np.testing.assert_array_equal(online.position[r], est.pose[:2])
    np.testing.assert_array_equal(online.velocity[r], est.vel[:2])
    assert (online.heading[r], online.accel[r]) == (est.pose[2], est.vel[2])
    assert np.nanmedian(np.abs(online.accel[first])) > 2 * np.nanmedian(np.abs(smooth.accel[first]))
    rows = first[10:20]
    attacker = traj.attacker_position[traj.observation_step]
    qi, qo = _samples(smooth, rows, attacker, (12.0, 12.0), online)
    np.testing.assert_array_equal(qi, q_in(online.position[rows], online.heading[rows],
                                           online.velocity[rows], online.accel[rows],
                                           attacker[rows], (12.0, 12.0)))
    np.testing.assert_array_equal(qo, _samples(smooth, rows, attacker, (12.0, 12.0))[1])


def test_a_holonomic_robots_true_heading_is_its_motion_over_the_last_sensor_period():
    """Eq. (10) on the true positions, as its estimate is defined: on paper-lab-shortest a
    sensor period spans two control steps, and the heading at each sample is the direction of
    the displacement since the previous one, not the last control's direction; with one
    control step per period (paper-sim) the two coincide."""
    for preset, spans in (("paper-lab-shortest", 2), ("paper-sim", 1)):
        sc = load_scenario(preset)
        assert sc.timing.sensor_every == spans
        traj = Simulator(sc, make_victim("apf"), seed=3).run()
        rec = true_record(traj, sc, "holonomic")
        p = traj.victim_pose[traj.observation_step, :2]
        step = np.diff(p, axis=0)
        np.testing.assert_allclose(rec.heading[1:], np.arctan2(step[:, 1], step[:, 0]),
                                   atol=1e-12)
        np.testing.assert_allclose(rec.velocity[1:, 0], np.hypot(*step.T) / sc.timing.sensor_period,
                                   rtol=1e-12)
        assert np.isnan(rec.heading[0])
        last = traj.victim_control[traj.observation_step[1:] - 1]
        gap = np.abs(np.angle(np.exp(1j * (rec.heading[1:] - np.arctan2(last[:, 1], last[:, 0])))))
        moving = np.hypot(*last.T) > 0
        if spans == 1:
            assert gap[moving].max() < 1e-9
        else:
            assert gap[moving].max() > 1e-3  # the victim turned within some period


def test_q_in_hand_placed():
    # victim at (1, 1) facing +y (pi/2); goal at (2, 2) is at pi/4 -> theta_dev = +pi/4
    pos, heading, goal = [[1.0, 1.0]] * 3, [math.pi / 2] * 3, (2.0, 2.0)
    attackers = [
        [1.0, 3.0],  # straight ahead, 2 away -> bearing 0
        [0.0, 1.0],  # to the victim's left (world -x) -> bearing +pi/2
        [1.0 + math.sqrt(3.0), 2.0],  # world angle pi/6, distance 2 -> bearing pi/6 - pi/2
    ]
    vel = [[0.5, 0.2], [0.4, -0.1], [0.3, 0.0]]
    accel = [0.1, -0.2, 0.0]
    q = q_in(pos, heading, vel, accel, attackers, goal)
    expected = [
        [math.pi / 4, 0.5, 0.2, 0.1, 2.0, 0.0],
        [math.pi / 4, 0.4, -0.1, -0.2, 1.0, math.pi / 2],
        [math.pi / 4, 0.3, 0.0, 0.0, 2.0, -math.pi / 3],
    ]
    np.testing.assert_allclose(q, expected, atol=1e-12)


def test_q_in_wraps_angles():
    # heading 3 rad, goal direction -3 rad (across the -pi/pi cut): 6 rad -> 6 - 2 pi
    goal = (math.cos(-3.0), math.sin(-3.0))
    attacker = (math.cos(-3.1), math.sin(-3.1))  # world angle -3.1: bearing -6.1 + 2 pi
    q = q_in([0.0, 0.0], 3.0, [0.5, 0.0], 0.0, attacker, goal)
    np.testing.assert_allclose(q[0, 0], 6.0 - 2 * math.pi, atol=1e-12)
    np.testing.assert_allclose(q[0, 5], -6.1 + 2 * math.pi, atol=1e-12)
    np.testing.assert_allclose(q[0, 4], 1.0, atol=1e-12)


def test_q_out_straight_line():
    pos = np.array([[0.0, 0.0], [0.1, 0.1], [0.2, 0.2], [0.3, 0.3]])
    heading = np.full(4, math.pi / 4)
    out = q_out(pos, heading)
    assert out.shape == (3, 2)
    np.testing.assert_allclose(out[:, 0], 0.1 * math.sqrt(2), atol=1e-15)
    np.testing.assert_allclose(out[:, 1], 0.0, atol=1e-15)


def test_q_out_left_turn():
    # a holonomic robot (heading = direction of the last period's motion): east, east, then
    # 0.06 at 30 deg to the left -> delta_theta = +pi/6 over the second period
    pos = np.array([[0.0, 1.0], [1.0, 1.0], [1.0 + 0.03 * math.sqrt(3.0), 1.03]])
    out = q_out(pos, [0.0, 0.0, math.pi / 6])
    np.testing.assert_allclose(out, [[1.0, 0.0], [0.06, math.pi / 6]], atol=1e-14)
    # a unicycle on a circular arc of radius R turning by phi: chord 2 R sin(phi / 2)
    R, phi, th0 = 1.5, 0.4, 0.3
    centre = R * np.array([-math.sin(th0), math.cos(th0)])
    p1 = centre + R * np.array([math.sin(th0 + phi), -math.cos(th0 + phi)])
    out = q_out(np.vstack([np.zeros(2), p1]), [th0, th0 + phi])
    np.testing.assert_allclose(out, [[2 * R * math.sin(phi / 2), phi]], atol=1e-14)
    # a right turn is negative; a left turn across the +-pi cut is still small and positive
    np.testing.assert_allclose(q_out(np.zeros((2, 2)), [0.0, -0.25])[0, 1], -0.25, atol=1e-15)
    np.testing.assert_allclose(q_out(np.zeros((2, 2)), [3.0, -3.0])[0, 1], 2 * math.pi - 6.0,
                               atol=1e-14)


def test_chord_factor():
    assert CHORD_FACTOR == {"unicycle": 0.5, "holonomic": 1.0}


def test_displacement_hand_values():
    # 0.5 with heading pi/2 and a heading change of -pi/2
    np.testing.assert_allclose(displacement(math.pi / 2, [0.5, -math.pi / 2], "holonomic"),
                               [[0.5, 0.0]], atol=1e-15)  # along the new heading (east)
    np.testing.assert_allclose(displacement(math.pi / 2, [0.5, -math.pi / 2], "unicycle"),
                               [[0.5 / math.sqrt(2), 0.5 / math.sqrt(2)]], atol=1e-15)  # chord
    np.testing.assert_allclose(displacement([0.0, 1.0], [[0.2, 0.0], [0.3, 0.0]], "unicycle"),
                               [[0.2, 0.0], [0.3 * math.cos(1.0), 0.3 * math.sin(1.0)]],
                               atol=1e-15)


def test_displacement_inverts_q_out_holonomic():
    """Headings that are the last period's motion direction: positions rebuilt exactly."""
    rng = np.random.default_rng(3)
    step = rng.normal(0, 0.1, (49, 2))
    pos = np.vstack([[4.0, -2.0], [4.0, -2.0] + np.cumsum(step, axis=0)])
    heading = np.concatenate([[0.7], np.arctan2(step[:, 1], step[:, 0])])  # first one arbitrary
    disp = displacement(heading[:-1], q_out(pos, heading), "holonomic")
    np.testing.assert_allclose(disp, step, atol=1e-14)
    np.testing.assert_allclose(pos[0] + np.cumsum(disp, axis=0), pos[1:], atol=1e-12)


def test_displacement_inverts_q_out_unicycle():
    """A unicycle with (v, omega) held over each period drives circular arcs: rebuilt exactly."""
    rng = np.random.default_rng(4)
    n, period = 40, 0.1
    v, w = rng.uniform(0.3, 0.6, n), rng.uniform(-1.0, 1.0, n)
    pos, heading = np.zeros((n + 1, 2)), np.zeros(n + 1)
    pos[0], heading[0] = [1.0, 2.0], 2.5
    for k in range(n):  # exact arc integration
        th, dth = heading[k], w[k] * period
        pos[k + 1] = pos[k] + v[k] / w[k] * np.array([math.sin(th + dth) - math.sin(th),
                                                      math.cos(th) - math.cos(th + dth)])
        heading[k + 1] = th + dth
    heading = wrap(heading)
    out = q_out(pos, heading)
    np.testing.assert_allclose(out[:, 1], w * period, atol=1e-13)
    disp = displacement(heading[:-1], out, "unicycle")
    np.testing.assert_allclose(pos[0] + np.cumsum(disp, axis=0), pos[1:], atol=1e-12)


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


# ---- AvoidanceModel ----------------------------------------------------------------------------
def test_predict_equals_sklearn(model, data, test_q):
    x = feature_map(test_q)
    pred = model.predict(test_q)
    assert pred.shape == (300, 2)
    assert len(model.svrs_) == 2
    for j, (xs, ys, svr) in enumerate(model.svrs_):
        ref = ys.inverse_transform(svr.predict(xs.transform(x)).reshape(-1, 1)).ravel()
        np.testing.assert_allclose(pred[:, j], ref, rtol=0, atol=1e-10)
        assert model.n_support_vectors[j] == len(svr.support_)


def test_predict_equals_independent_sklearn_fit(model, data, test_q):
    """An sklearn pipeline built from scratch with the selected hyperparameters is the same f^."""
    q, y = data
    pred = model.predict(test_q)
    for j, hp in enumerate(model.hyperparameters_):
        assert set(hp) == {"C", "epsilon", "gamma"}
        assert all(hp[k] in GRID[k] for k in hp)
        ref = TransformedTargetRegressor(
            make_pipeline(StandardScaler(), SVR(kernel="rbf", tol=model.svr_tol, **hp)),
            transformer=StandardScaler(),
        ).fit(feature_map(q), y[:, j]).predict(feature_map(test_q))
        np.testing.assert_allclose(pred[:, j], ref, rtol=0, atol=1e-8)


def test_model_selection_is_sklearns_grid_search(model, data):
    """The selection is GridSearchCV's: the same folds, mean fold MSE, the first best."""
    q, y = data
    x = StandardScaler().fit_transform(feature_map(q))
    folds = KFold(model.cv, shuffle=True, random_state=model.random_state)
    for j, hp in enumerate(model.hyperparameters_):
        yz = StandardScaler().fit_transform(y[:, j : j + 1]).ravel()
        search = GridSearchCV(SVR(kernel="rbf", tol=model.svr_tol), GRID, cv=folds,
                              scoring="neg_mean_squared_error").fit(x, yz)
        assert hp == {k: float(v) for k, v in search.best_params_.items()}


def test_a_tight_dual_makes_the_fit_continuous_in_the_data(data, test_q):
    """Data moved by 1e-9 (the size by which another BLAS kernel under the smoother moves J)
    move a fit solved to svr_tol by little more than the solver's own tolerance: libsvm stops
    when no KKT condition of the standardised problem is violated by more than tol, so each
    fit's predictions lie within a few tol of the optimum's (in units of each output's std)."""
    q, y = data
    moved = q + 1e-9 * np.random.default_rng(5).standard_normal(q.shape)
    fits = [AvoidanceModel(param_grid=GRID).fit(a, y) for a in (q, moved)]
    gap = np.abs(fits[0].predict(test_q) - fits[1].predict(test_q)).max(axis=0)
    assert fits[0].hyperparameters_ == fits[1].hyperparameters_
    assert np.all(gap <= 10 * fits[0].svr_tol * y.std(axis=0)), gap / y.std(axis=0)


def test_model_learns_the_map(model, test_q):
    """Held-out R^2 against the noiseless map above 0.9 for both outputs."""
    truth = true_map(test_q)
    r2 = 1 - np.mean((model.predict(test_q) - truth) ** 2, axis=0) / np.var(truth, axis=0)
    assert np.all(r2 > 0.9), r2


def test_predict_shapes(model, test_q):
    assert model.predict(test_q[0]).shape == (1, 2)  # one Q_in row as a 1-D array
    np.testing.assert_array_equal(model.predict(test_q[0]), model.predict(test_q[:1]))
    # the batch size only changes the BLAS summation order
    np.testing.assert_allclose(model.predict(test_q[:7]), model.predict(test_q)[:7],
                               rtol=0, atol=1e-14)


def test_fit_errors(data):
    q, y = data
    m = AvoidanceModel(param_grid=GRID)
    with pytest.raises(ValueError, match="q_out"):
        m.fit(q, y[:, :1])  # one output column
    with pytest.raises(ValueError, match="q_out"):
        m.fit(q, np.column_stack([y, y[:, 0]]))  # three
    with pytest.raises(ValueError, match="q_out"):
        m.fit(q, y[:-1])  # length mismatch
    with pytest.raises(ValueError, match="q_out"):
        m.fit(q, y[:, 0])  # 1-D
    with pytest.raises(ValueError, match="at least 10"):
        m.fit(q[:9], y[:9])  # cv = 5 needs 2 * 5 samples
    with pytest.raises(ValueError, match="at least 6"):
        AvoidanceModel(param_grid=GRID, cv=3).fit(q[:5], y[:5])
    with pytest.raises(RuntimeError, match="not fitted"):
        AvoidanceModel().predict(q)
    with pytest.raises(RuntimeError, match="not fitted"):
        AvoidanceModel().save("never-written.npz")


def test_q_in_wrong_width_is_a_value_error(model, data):
    q, y = data
    with pytest.raises(ValueError):
        model.predict(q[:, :5])
    with pytest.raises(ValueError):
        model.predict(np.column_stack([q, q[:, 0]]))


def test_fit_is_seeded(data):
    q, y = data
    a = AvoidanceModel(param_grid=GRID, random_state=4).fit(q, y)
    b = AvoidanceModel(param_grid=GRID, random_state=4).fit(q, y)
    assert a.hyperparameters_ == b.hyperparameters_
    np.testing.assert_array_equal(a.predict(q), b.predict(q))


# ---- model files -------------------------------------------------------------------------------
def _resave(src, dst, edit):
    with np.load(src, allow_pickle=False) as d:
        arrays = {k: d[k].copy() for k in d.files}
    edit(arrays)
    with open(dst, "wb") as fh:
        np.savez(fh, **arrays)
    return dst


def test_save_load_round_trip(model, test_q, tmp_path):
    path = model.save(tmp_path / "sub" / "f_hat.npz")
    assert path.exists()
    loaded = AvoidanceModel.load(path)
    assert np.array_equal(loaded.predict(test_q), model.predict(test_q))
    assert loaded.goal == (12.0, 11.5)
    assert loaded.detection_radius == 2.5
    assert loaded.detection_angle == (-1.3, 1.25)
    assert loaded.sensor_period == T
    assert loaded.kinematics == "holonomic"
    assert loaded.hyperparameters_ == model.hyperparameters_
    assert loaded.info == {"scenario": "synthetic", "seed": 0, "nested": {"a": [1, 2]}}
    assert loaded.cv == model.cv and loaded.random_state == model.random_state
    assert loaded.n_support_vectors == model.n_support_vectors
    # a second save of the loaded model is the same file content
    again = AvoidanceModel.load(loaded.save(tmp_path / "again.npz"))
    assert np.array_equal(again.predict(test_q), model.predict(test_q))


def test_unset_metadata_round_trips(data, tmp_path):
    q, y = data
    m = AvoidanceModel(param_grid=GRID).fit(q, y)
    loaded = AvoidanceModel.load(m.save(tmp_path / "bare.npz"))
    assert loaded.goal is None and loaded.detection_angle is None
    assert loaded.detection_radius is None and loaded.sensor_period is None
    assert loaded.kinematics == "unicycle"


def test_model_file_is_not_pickle(model, tmp_path):
    path = model.save(tmp_path / "m.npz")
    with np.load(path, allow_pickle=False) as d:  # would raise on object arrays
        meta = json.loads(str(d["metadata"]))
        assert all(d[k].dtype != object for k in d.files)
    assert meta["format"] == "mpcattack.AvoidanceModel"
    assert meta["format_version"] == FORMAT_VERSION
    assert len(meta["sha256"]) == 64


def test_untouched_resave_still_loads(model, test_q, tmp_path):
    """Control for the tamper tests: unpacking and re-saving with np.savez keeps a valid file."""
    src = model.save(tmp_path / "m.npz")
    dst = _resave(src, tmp_path / "copy.npz", lambda arrays: None)
    assert np.array_equal(AvoidanceModel.load(dst).predict(test_q), model.predict(test_q))


def test_tampered_array_fails_checksum(model, tmp_path):
    src = model.save(tmp_path / "m.npz")

    def edit(arrays):
        arrays["coef_1"][0] += 1e-9

    dst = _resave(src, tmp_path / "bad.npz", edit)
    with pytest.raises(InputError, match="checksum"):
        AvoidanceModel.load(dst)


def test_tampered_metadata_fails_checksum(model, tmp_path):
    src = model.save(tmp_path / "m.npz")

    def edit(arrays):
        meta = json.loads(str(arrays["metadata"]))
        meta["goal"] = [0.0, 0.0]
        arrays["metadata"] = np.array(json.dumps(meta))

    dst = _resave(src, tmp_path / "bad.npz", edit)
    with pytest.raises(InputError, match="checksum"):
        AvoidanceModel.load(dst)


def test_wrong_format_version(model, tmp_path):
    src = model.save(tmp_path / "m.npz")

    def edit(arrays):
        meta = json.loads(str(arrays["metadata"]))
        meta["format_version"] = FORMAT_VERSION + 1
        arrays["metadata"] = np.array(json.dumps(meta))

    dst = _resave(src, tmp_path / "future.npz", edit)
    with pytest.raises(InputError, match="format_version"):
        AvoidanceModel.load(dst)


def test_model_fitted_on_other_features_is_refused(model, tmp_path):
    """A model file (checksum intact) whose features are not the ones this version fits on
    (here an older holonomic file without the turn rate and acceleration) is refused with a
    clear message, not predicted with."""
    src = model.save(tmp_path / "m.npz")

    def edit(arrays):
        meta = json.loads(str(arrays["metadata"]))
        meta.pop("sha256")
        meta["features"] = [f for f in FEATURES if f not in ("v2", "accel")]
        numeric = {k: v for k, v in arrays.items() if k != "metadata"}
        meta["sha256"] = AvoidanceModel._checksum(numeric, meta)
        arrays["metadata"] = np.array(json.dumps(meta))

    dst = _resave(src, tmp_path / "old.npz", edit)
    with pytest.raises(InputError, match="fitted on the features"):
        AvoidanceModel.load(dst)


def test_non_model_files(tmp_path):
    plain = tmp_path / "plain.npz"
    np.savez(plain, a=np.arange(3.0))  # no metadata at all
    with pytest.raises(InputError):
        AvoidanceModel.load(plain)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, metadata=np.array(json.dumps({"format": "something.else"})))
    with pytest.raises(InputError, match="not an mpcattack model"):
        AvoidanceModel.load(foreign)
    garbled = tmp_path / "garbled.npz"
    np.savez(garbled, metadata=np.array("{not json"))
    with pytest.raises(InputError):
        AvoidanceModel.load(garbled)
    text = tmp_path / "model.npz"
    text.write_text("not a zip file\n")
    with pytest.raises(InputError):
        AvoidanceModel.load(text)
    with pytest.raises(InputError):
        AvoidanceModel.load(tmp_path / "missing.npz")


# ---- compression -------------------------------------------------------------------------------
def test_compress_approaches_full_model(model, test_q):
    full = model.predict(test_q)
    span = np.ptp(full, axis=0)

    def error(k):
        return np.max(np.abs(model.compress(k).predict(test_q) - full) / span)

    e5, e40 = error(5), error(40)
    assert e40 < e5
    assert e5 > 1e-3  # five centres cannot reproduce the model


def test_compress_is_the_same_on_any_number_of_threads():
    # k-means' OpenMP reduction rounds differently per thread count (1e-16 on these 400 support
    # vectors), and the closed loop grew that into another outcome of one seed (mpc-p1, (5,12),
    # seed 17, before compress ran k-means on one thread)
    rng = np.random.default_rng(0)
    full = AvoidanceModel()
    full.expansions_ = [RBFExpansion(rng.normal(size=(400, 6)), rng.normal(size=400),
                                     np.full(6, 0.5), 0.1) for _ in range(2)]
    fits = []
    for threads in (1, 2, 3):
        with threadpool_limits(limits=threads, user_api="openmp"):
            fits.append(full.compress(15))
    for other in fits[1:]:
        for a, b in zip(fits[0].expansions_, other.expansions_, strict=True):
            assert np.array_equal(a.centres, b.centres) and np.array_equal(a.coef, b.coef)


def test_compress_keeps_metadata(model, test_q):
    small = model.compress(12)
    assert small.n_support_vectors == [12, 12]
    assert small.info["compressed_from"] == model.n_support_vectors
    assert "compressed_from" not in model.info  # the original is untouched
    assert small.info["scenario"] == "synthetic"
    for name in ("goal", "detection_radius", "detection_angle", "sensor_period", "kinematics"):
        assert getattr(small, name) == getattr(model, name)
    assert small.hyperparameters_ == model.hyperparameters_
    assert small.predict(test_q).shape == (300, 2)


def test_compress_with_all_centres_is_exact_on_the_centres(model):
    """k = every support vector: k-means returns the support vectors themselves, and the refit is
    exact on the points it is fitted on."""
    full_k = max(model.n_support_vectors)
    small = model.compress(full_k)
    assert small.n_support_vectors == model.n_support_vectors
    for e, s in zip(model.expansions_, small.expansions_, strict=True):
        # every compressed centre is one of the support vectors
        d = np.abs(s.centres[:, None, :] - e.centres[None]).max(axis=2).min(axis=1)
        assert d.max() < 1e-12
        span = np.ptp(e(e.centres))
        assert np.max(np.abs(s(e.centres) - e(e.centres))) <= 1e-6 * span


def test_compress_with_all_centres_equals_full_model(model, test_q):
    full = model.predict(test_q)
    small = model.compress(max(model.n_support_vectors))
    err = np.abs(small.predict(test_q) - full) / np.ptp(full, axis=0)
    assert err.max() <= 1e-6


def test_compressed_model_round_trips(model, test_q, tmp_path):
    small = model.compress(8)
    loaded = AvoidanceModel.load(small.save(tmp_path / "small.npz"))
    assert np.array_equal(loaded.predict(test_q), small.predict(test_q))
    assert loaded.info["compressed_from"] == model.n_support_vectors


# ---- metrics -----------------------------------------------------------------------------------
def test_mean_directional_accuracy_hand_values():
    pred = [0.1, -0.2, 0.3, 0.5, -0.4]
    true = [0.2, -0.1, -0.3, 0.0, 0.0]  # the two zeros are not scored
    assert mean_directional_accuracy(pred, true) == pytest.approx(2 / 3, abs=1e-15)
    assert mean_directional_accuracy([1.0, 2.0], [3.0, 4.0]) == 1.0
    assert mean_directional_accuracy([-1.0, 2.0], [3.0, -4.0]) == 0.0
    # a predicted 0 has no sign: it does not agree with a true turn
    assert mean_directional_accuracy([0.0, 1.0], [0.5, 0.5]) == 0.5
    # |true| <= tol counts as straight
    assert mean_directional_accuracy([1.0, -1.0], [1e-12, -0.5]) == 1.0
    assert mean_directional_accuracy([1.0, -1.0], [1e-3, -0.5], tol=1e-2) == 1.0
    assert mean_directional_accuracy([-1.0, -1.0], [1e-3, -0.5]) == 0.5


def test_mean_directional_accuracy_all_straight_is_nan():
    assert math.isnan(mean_directional_accuracy([0.3, -0.1], [0.0, 0.0]))
    assert math.isnan(mean_directional_accuracy([], []))


def test_learning_metrics_hand_values():
    pred = np.array([[1.0, 0.1], [2.0, -0.2]])
    true = np.array([[1.5, 0.1], [1.0, 0.2]])
    pd = np.array([[3.0, 4.0], [0.0, 0.0]])
    td = np.array([[0.0, 0.0], [0.0, 1.0]])
    m = learning_metrics(pred, true, pd, td)
    assert m["rmse"]["delta_s"] == pytest.approx(math.sqrt((0.25 + 1.0) / 2), abs=1e-15)
    assert m["rmse"]["delta_theta"] == pytest.approx(math.sqrt(0.16 / 2), abs=1e-15)
    assert m["rmse_position"] == pytest.approx(math.sqrt((25.0 + 1.0) / 2), abs=1e-14)
    assert m["mda"] == 0.5
    perfect = learning_metrics(true, true, td, td)
    assert perfect["rmse"] == {"delta_s": 0.0, "delta_theta": 0.0}
    assert perfect["rmse_position"] == 0.0 and perfect["mda"] == 1.0


# ---- dataset helpers ---------------------------------------------------------------------------
def test_rate_within_trials():
    values = np.array([0.0, 1.0, 3.0, 6.0, 10.0, 15.0])
    trial = np.array([0, 0, 0, 1, 1, 1])
    np.testing.assert_allclose(_rate(values, trial, 0.5),
                               [np.nan, 2.0, 4.0, np.nan, 8.0, 10.0], equal_nan=True)
    # one trial throughout: only the first sample has no backward difference
    np.testing.assert_allclose(_rate(values, np.zeros(6, int), 1.0),
                               [np.nan, 1, 2, 3, 4, 5], equal_nan=True)
    # three trials of two samples
    np.testing.assert_allclose(_rate(values, np.array([0, 0, 1, 1, 2, 2]), 1.0),
                               [np.nan, 1, np.nan, 3, np.nan, 5], equal_nan=True)


def test_rate_angular_wrap():
    heading = np.array([3.0, -3.0, -2.9, 3.1, 3.0])
    trial = np.zeros(5, int)
    rate = _rate(heading, trial, 0.1, angular=True)
    expected = [np.nan, (2 * math.pi - 6.0) / 0.1, 1.0, (6.0 - 2 * math.pi) / 0.1, -1.0]
    np.testing.assert_allclose(rate, expected, rtol=1e-12, equal_nan=True)
    # without angular=True the same array is differenced plainly
    np.testing.assert_allclose(_rate(heading, trial, 0.1)[1], -60.0, rtol=1e-12)


def test_rate_propagates_missing_samples():
    values = np.array([0.0, np.nan, 2.0, 3.0])
    rate = _rate(values, np.zeros(4, int), 1.0)
    np.testing.assert_allclose(rate, [np.nan, np.nan, np.nan, 1.0], equal_nan=True)


# ---- Algorithm 1 end to end --------------------------------------------------------------------
def _without_seconds(metrics):
    return {k: v for k, v in metrics.items() if k != "seconds"}


def _same(a, b):
    """Equality of nested metrics, NaN equal to NaN."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return a == b


@pytest.mark.slow
def test_learn_end_to_end_paper_sim(monkeypatch):
    """The APF victim senses the full circle: Algorithm 1's probe from behind finds that it
    has no angle boundary. The SVRs are selected on the small ``GRID``: what is checked of the
    fit (what the model carries, finite scores, the same numbers twice) does not depend on how
    many candidates the cross-validation compares; the default grid is learned end to end by
    the session's ``dwa_learning``, which the attack tests plan through."""
    from mpcattack.learning.runner import learn
    from mpcattack.victims import make_victim

    monkeypatch.setattr("mpcattack.model.avoidance.DEFAULT_GRID", GRID)

    def run():
        return learn(load_scenario("paper-sim"), make_victim("apf"), n_samples=40, seed=0,
                     progress=False)

    res = run()
    m = res.metrics
    assert abs(m["detection_radius_hat"] - 2.5) < 0.3
    assert m["detection_radius_true"] == 2.5
    assert m["alpha_hat"] == [-180.0, 180.0] == m["alpha_true"]
    assert m["detection_area_hat"] == "full circle (no angle boundary found)"
    assert m["alpha_error"] == 0.0
    # Theorem 1 with few, nearly parallel tracks: the goal is pinned across the victim's line
    # to the goal and loose along it; the error must sit inside the estimate's own ellipse
    err = np.asarray(m["goal_hat"]) - 12.0
    across = abs(err @ np.array([1.0, -1.0]) / math.sqrt(2.0))
    assert across < 0.3
    cov = res.dataset.goal_covariance
    assert err @ np.linalg.solve(cov, err) < chi2.ppf(0.9999, 2)
    assert m["goal_error"] == pytest.approx(math.hypot(m["goal_hat"][0] - 12.0,
                                                       m["goal_hat"][1] - 12.0))
    # the model carries what was learned
    assert res.model.goal == tuple(m["goal_hat"])
    assert res.model.detection_radius == m["detection_radius_hat"]
    np.testing.assert_allclose(np.degrees(res.model.detection_angle), m["alpha_hat"],
                               rtol=1e-12)
    assert res.model.kinematics == "holonomic"
    assert res.model.sensor_period == pytest.approx(0.1)
    assert res.model.n_support_vectors == m["n_support_vectors"]
    assert res.oracle_model.goal == res.model.goal
    # the dataset
    assert 20 <= m["n_samples"] <= 40
    assert m["n_samples"] == len(res.dataset.q_in) == res.model.info["n_samples"]
    assert np.all(res.dataset.q_in[:, 4] <= res.dataset.detection_radius)  # eq. (25)
    assert all(np.isfinite(v) for v in m["rmse"].values())
    assert np.isfinite(m["rmse_position"])
    assert all(np.isfinite(v) for v in m["oracle"]["rmse"].values())
    assert np.isfinite(m["oracle"]["rmse_position"])
    assert 0.0 <= m["mda"] <= 1.0
    # reproducible
    again = run()
    assert _same(_without_seconds(m), _without_seconds(again.metrics))
    q = res.dataset.q_in
    assert np.array_equal(res.model.predict(q), again.model.predict(q))


@pytest.mark.slow
def test_learn_a_holonomic_victim_with_a_motion_facing_sector(monkeypatch):
    """The labelled variant: an APF victim that senses only a sector about its motion direction;
    the probe from behind sees no reaction, and the sweeps find the sector's edges. alpha^ is
    read off the excitation run, before any fit, so the SVRs are selected on the small ``GRID``
    (not the default 96 points)."""
    from mpcattack.learning.runner import learn
    from mpcattack.victims import make_victim

    monkeypatch.setattr("mpcattack.model.avoidance.DEFAULT_GRID", GRID)
    sc = load_scenario("paper-sim", ["victim.holonomic_detection_angle_deg=[-75, 75]"])
    m = learn(sc, make_victim("apf"), n_samples=20, seed=0, progress=False).metrics
    lo, hi = m["alpha_hat"]
    assert abs(lo + 75.0) < 12.0 and abs(hi - 75.0) < 12.0
    assert m["alpha_true"] == pytest.approx([-75.0, 75.0])
    assert m["detection_area_hat"] == "sector"


@pytest.mark.parametrize("kinematics", ["holonomic", "unicycle"])
def test_offline_smoother_uses_smoother_accel(kinematics):
    """The filter under the learning data's RTS smoother is the tracker built with
    ``learning.smoother_accel``; the online tracker keeps ``learning.tracker_accel``."""
    from dataclasses import replace

    from estimation import ConstantVelocityKF, UnicycleUKF
    from mpcattack.scenarios import load_scenario
    from mpcattack.tracking import make_tracker

    sc = load_scenario("paper-sim")
    sc = replace(sc, learning=replace(sc.learning, tracker_accel=1.0, smoother_accel=0.25))
    rng = np.random.default_rng(3)
    t = np.arange(60) * sc.timing.sensor_period
    z = np.column_stack([0.5 * t + 0.3 * np.sin(t), 0.2 * t]) + rng.normal(0, 0.02, (60, 2))
    sigma, dt, yaw = sc.sensor.noise_sigma, sc.timing.sensor_period, sc.learning.tracker_yaw_accel

    def by_hand(accel):
        if kinematics == "unicycle":
            return UnicycleUKF(dt, sigma, accel**2, yaw**2)
        return ConstantVelocityKF(dt, sigma, accel**2)

    offline = make_tracker(kinematics, sc, offline=True).smooth(z)[0]
    online = make_tracker(kinematics, sc).smooth(z)[0]
    np.testing.assert_array_equal(offline, by_hand(0.25).smooth(z)[0])
    np.testing.assert_array_equal(online, by_hand(1.0).smooth(z)[0])
    ok = np.isfinite(offline[:, 0])
    assert np.abs(offline[ok] - online[ok]).max() > 1e-4  # the setting does reach the smoother


@pytest.mark.slow
def test_checkpoint_resumes_across_smoother_settings_only(tmp_path, monkeypatch):
    """A saved excitation run is reused when only the offline smoother changes (the run does
    not depend on it), and the dataset then differs; a change the run depends on simulates.
    What is checked (the run, the dataset) comes before any fit, so the SVRs are selected on
    the small ``GRID`` (not the default 96 points)."""
    from dataclasses import replace

    from mpcattack.learning import runner
    from mpcattack.scenarios import load_scenario
    from mpcattack.victims import make_victim

    monkeypatch.setattr("mpcattack.model.avoidance.DEFAULT_GRID", GRID)
    sc = load_scenario("paper-sim")
    path = tmp_path / "excitation.npz"
    first = runner.learn(sc, make_victim("dwa"), n_samples=30, progress=False, checkpoint=path)

    def no_simulation(*args, **kwargs):
        raise AssertionError("simulated again")

    monkeypatch.setattr(runner, "_excite", no_simulation)
    smoother = replace(sc, learning=replace(sc.learning, smoother_accel=0.25))
    again = runner.learn(smoother, make_victim("dwa"), n_samples=30, progress=False,
                         checkpoint=path)
    np.testing.assert_array_equal(again.trajectory.observation, first.trajectory.observation)
    assert np.abs(again.dataset.q_in - first.dataset.q_in).max() > 1e-6
    with pytest.raises(AssertionError, match="simulated again"):
        runner.learn(sc, make_victim("dwa"), n_samples=30, sigma=0.03, progress=False,
                     checkpoint=path)


def test_too_few_goal_tracks_is_a_learning_failure(dwa_learning):
    """p^_g is the least-squares crossing of the goal-bound tracks (line 10 of Algorithm 1), so
    one track cannot give it: learning fails with one line (exit 1 from the CLI), not with
    estimation's ValueError."""
    traj = dwa_learning.trajectory
    log = ExcitationLog.from_dict(traj.meta["excitation_log"])
    assert len(log.tracks) >= 2
    with pytest.raises(LearningFailed, match=r"^goal estimate p\^_g: tracks: need at least two "
                                             r"non-parallel tracks, got 1$"):
        build_dataset(traj, replace(log, tracks=log.tracks[:1]), load_scenario("paper-sim"),
                      "unicycle")


def test_unscored_learning_fits_the_same_model_without_the_references(dwa_learning):
    """``score=False`` skips the oracle fit and the out-of-fold scores, not the model: f^ is
    the scored run's, prediction for prediction, and what Algorithm 1 inferred is reported."""
    from mpcattack.learning.runner import learn

    res = learn(load_scenario("paper-sim"), make_victim("dwa"), n_samples=60, seed=0,
                progress=False, score=False)
    assert res.oracle_model is None
    assert "mda" not in res.metrics and "oracle" not in res.metrics
    for key in ("detection_radius_hat", "alpha_hat", "goal_hat", "goal_error", "n_samples"):
        assert res.metrics[key] == dwa_learning.metrics[key]
    q = dwa_learning.dataset.q_in
    np.testing.assert_array_equal(res.model.predict(q), dwa_learning.model.predict(q))
