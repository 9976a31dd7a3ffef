"""``AvoidanceModel``: the learned avoidance map f^ (eq. 26), scikit-learn style.

Features (``features.feature_map``) are standardised, each Q_out component is standardised and
fitted by its own RBF ``SVR`` with C, epsilon and gamma chosen by seeded K-fold cross-validation
over ``param_grid``. Two choices keep the fit from hinging on the last digits of the data (J
computed under another BLAS kernel differs by up to 1e-9; docs/decisions/svr-fit-stability.md):

- candidates whose mean fold MSE is within ``tie_band`` (relative) of the best are treated as
  tied and the most regular of them is taken (smallest C, then smallest gamma, then largest
  epsilon), since 5-fold CV cannot rank them and their order flipped with the kernel;
- the chosen SVR is refitted on all data with its dual solved to ``svr_tol`` (1e-7, not
  libsvm's 1e-3, which is kept for the many selection fits): a loosely solved dual depends on
  the solver's path, and the two kernels' data gave other support vectors and predictions 1e-3
  apart; solved tightly, they give the same support vectors and agree to 5e-9.

After fitting, the model *is* its RBF expansions with the scalers folded in
(``y = sum_i a_i exp(-||w * (x - c_i)||^2) + b``), which is exactly ``SVR.predict``; ``predict``
evaluates that expansion, so a saved and reloaded model predicts bit-identically. Files are npz
arrays plus JSON metadata with a format version and a SHA-256 checksum — never pickle.
"""

from __future__ import annotations

import hashlib
import json
import math
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from joblib import Parallel, delayed
from numpy.typing import ArrayLike, NDArray
from sklearn.cluster import KMeans
from sklearn.model_selection import KFold, ParameterGrid
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVR
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from mpcattack.errors import InputError
from mpcattack.files import MB, atomic_open, check_size, one_line
from mpcattack.model.features import FEATURES, Q_OUT, feature_map
from mpcattack.provenance import provenance

FORMAT_VERSION = 1
MODEL_FILE_LIMIT = 200 * MB  # bytes a model file may be, packed or unpacked
ARRAY_KINDS = ("centres", "coef", "scale", "bias")  # the arrays of each output's expansion
DEFAULT_GRID = {
    "C": [1.0, 3.0, 10.0, 30.0, 100.0, 300.0],
    "epsilon": [0.01, 0.02, 0.05, 0.1],
    "gamma": [0.01, 0.03, 0.1, 0.3],
}
SVR_TOL = 1e-7  # libsvm's stopping tolerance for the final fits (its default, 1e-3, for CV)
TIE_BAND = 0.01  # relative CV-MSE band within which candidates count as tied


def _fold_mse(params: dict, x: NDArray, y: NDArray, train: NDArray, test: NDArray) -> float:
    svr = SVR(kernel="rbf", **params).fit(x[train], y[train])
    return float(np.mean((svr.predict(x[test]) - y[test]) ** 2))


def select(candidates: list[dict], mse: NDArray, tie_band: float = TIE_BAND) -> int:
    """Index of the chosen candidate: among those whose mean CV MSE is at most
    ``(1 + tie_band)`` times the best, the smallest C, then smallest gamma, then largest
    epsilon (the first of equal ones)."""
    mse = np.asarray(mse, dtype=float)
    tied = np.flatnonzero(mse <= mse.min() * (1.0 + tie_band))
    return int(min(tied, key=lambda i: (candidates[i]["C"], candidates[i]["gamma"],
                                        -candidates[i]["epsilon"], i)))


@dataclass(frozen=True)
class RBFExpansion:
    """One output: ``y = bias + sum_i coef_i exp(-sum_f scale_f (x_f - centres_if)^2)`` on raw
    features ``x`` (the scaler and gamma are folded into ``centres`` and ``scale``)."""

    centres: NDArray[np.float64]  # (m, n_features), raw feature space
    coef: NDArray[np.float64]  # (m,)
    scale: NDArray[np.float64]  # (n_features,) = gamma / feature_std^2
    bias: float

    def __call__(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        d2 = (((x[:, None, :] - self.centres[None, :, :]) ** 2) * self.scale).sum(axis=2)
        return np.exp(-d2) @ self.coef + self.bias


@dataclass
class AvoidanceModel:
    """f^: Q_in (n, 6) -> Q_out (n, 2). Carries what the attacker learned alongside it."""

    param_grid: dict[str, list[float]] = field(default_factory=lambda: dict(DEFAULT_GRID))
    cv: int = 5
    random_state: int = 0
    kinematics: str = "unicycle"
    detection_radius: float | None = None  # D^
    detection_angle: tuple[float, float] | None = None  # alpha^ (rad)
    goal: tuple[float, float] | None = None  # p^_g
    sensor_period: float | None = None  # T~, s
    info: dict[str, Any] = field(default_factory=dict)  # how it was learned
    expansions_: list[RBFExpansion] = field(default_factory=list)
    hyperparameters_: list[dict[str, float]] = field(default_factory=list)
    turn_limit_: float | None = None  # largest |delta_theta| seen in the data, rad per T~
    provenance_: dict | None = None  # packages, BLAS and threads of the fit (provenance())
    svr_tol: float = SVR_TOL
    tie_band: float = TIE_BAND
    n_jobs: int | None = None  # processes of the cross-validated grid search (joblib; not saved)
    verbose: bool = False  # a progress bar over the model selection's fits (not saved)

    def fit(self, q_in: ArrayLike, q_out: ArrayLike) -> AvoidanceModel:
        """Fit one SVR per Q_out column; q_in (n, 6), q_out (n, 2)."""
        x = feature_map(q_in)
        y = np.asarray(q_out, dtype=float)
        if len(x) != len(y) or y.ndim != 2 or y.shape[1] != len(Q_OUT):
            raise ValueError(f"q_out: expected shape ({len(x)}, {len(Q_OUT)}), got {y.shape}")
        self.turn_limit_ = float(np.max(np.abs(y[:, 1])))
        if len(x) < 2 * self.cv:
            raise ValueError(f"q_in: need at least {2 * self.cv} samples, got {len(x)}")
        xs = StandardScaler().fit(x)
        xz = xs.transform(x)
        folds = list(KFold(self.cv, shuffle=True, random_state=self.random_state).split(xz))
        candidates = list(ParameterGrid(self.param_grid))
        self.expansions_, self.hyperparameters_ = [], []
        self.svrs_ = []
        self.provenance_ = provenance()
        bar = tqdm(total=y.shape[1] * len(candidates) * len(folds), disable=not self.verbose,
                   desc=f"model selection ({len(x)} samples)", leave=False)
        for j in range(y.shape[1]):
            ys = StandardScaler().fit(y[:, j : j + 1])
            yz = ys.transform(y[:, j : j + 1]).ravel()
            bar.set_postfix_str(Q_OUT[j])
            mse = []
            for value in Parallel(n_jobs=self.n_jobs, return_as="generator")(
                delayed(_fold_mse)(p, xz, yz, train, test)
                for p in candidates for train, test in folds
            ):
                mse.append(value)
                bar.update()
            score = np.asarray(mse).reshape(len(candidates), len(folds)).mean(axis=1)
            best = candidates[select(candidates, score, self.tie_band)]
            svr = SVR(kernel="rbf", tol=self.svr_tol, **best).fit(xz, yz)
            self.svrs_.append((xs, ys, svr))
            self.hyperparameters_.append({k: float(v) for k, v in best.items()})
            gamma = float(svr.gamma)
            self.expansions_.append(RBFExpansion(
                centres=xs.mean_ + xs.scale_ * svr.support_vectors_,
                coef=ys.scale_[0] * svr.dual_coef_.ravel(),
                scale=gamma / xs.scale_**2,
                bias=float(ys.mean_[0] + ys.scale_[0] * svr.intercept_[0]),
            ))
        bar.close()
        return self

    def predict(self, q_in: ArrayLike) -> NDArray[np.float64]:
        """Q_out (n, 2) for Q_in (n, 6)."""
        if not self.expansions_:
            raise RuntimeError("AvoidanceModel is not fitted")
        x = feature_map(q_in)
        return np.column_stack([e(x) for e in self.expansions_])

    @property
    def n_support_vectors(self) -> list[int]:
        return [len(e.coef) for e in self.expansions_]

    def compress(self, n_centres: int, random_state: int = 0) -> AvoidanceModel:
        """A copy whose expansions use ``n_centres`` k-means centres of the support vectors,
        with weights refit by least squares to the full model on its own centres and SVs."""
        out = AvoidanceModel(**{k: getattr(self, k) for k in (
            "param_grid", "cv", "random_state", "kinematics", "detection_radius",
            "detection_angle", "goal", "sensor_period", "turn_limit_", "provenance_",
            "svr_tol", "tie_band")}, info=dict(self.info))
        for e in self.expansions_:
            w = np.sqrt(e.scale)
            k = min(n_centres, len(e.coef))
            if k == len(e.coef):  # every support vector is a centre: the expansion is exact
                out.expansions_.append(e)
                continue
            # k-means sums its clusters in OpenMP threads, whose count changes the rounding;
            # the closed loop grows that 1e-16 into another run, so one thread, everywhere
            with threadpool_limits(limits=1, user_api="openmp"):
                km = KMeans(k, n_init=4, random_state=random_state).fit(e.centres * w)
            centres = km.cluster_centers_ / w
            fit_points = np.vstack([e.centres, centres])
            target = e(fit_points) - e.bias
            phi = np.exp(-(((fit_points[:, None] - centres[None]) ** 2) * e.scale).sum(axis=2))
            design = np.column_stack([phi, np.ones(len(phi))])
            ridge = 1e-8 * np.eye(design.shape[1])
            sol = np.linalg.solve(design.T @ design + ridge, design.T @ target)
            out.expansions_.append(RBFExpansion(centres, sol[:-1], e.scale, e.bias + sol[-1]))
        out.hyperparameters_ = list(self.hyperparameters_)
        out.info["compressed_from"] = self.n_support_vectors
        return out

    # ---- files -----------------------------------------------------------------------------
    def _arrays(self) -> dict[str, NDArray[np.float64]]:
        arrays = {}
        for j, e in enumerate(self.expansions_):
            arrays[f"centres_{j}"] = e.centres
            arrays[f"coef_{j}"] = e.coef
            arrays[f"scale_{j}"] = e.scale
            arrays[f"bias_{j}"] = np.array([e.bias])
        return arrays

    def _metadata(self) -> dict[str, Any]:
        return {
            "format": "mpcattack.AvoidanceModel", "format_version": FORMAT_VERSION,
            "features": list(FEATURES), "outputs": list(Q_OUT),
            "kinematics": self.kinematics, "detection_radius": self.detection_radius,
            "detection_angle": None if self.detection_angle is None else list(self.detection_angle),
            "goal": None if self.goal is None else list(self.goal),
            "sensor_period": self.sensor_period, "hyperparameters": self.hyperparameters_,
            "cv": self.cv, "random_state": self.random_state, "info": self.info,
            "turn_limit": self.turn_limit_, "svr_tol": self.svr_tol, "tie_band": self.tie_band,
            "provenance": self.provenance_,
        }

    @staticmethod
    def _checksum(arrays: dict[str, NDArray], metadata: dict[str, Any]) -> str:
        h = hashlib.sha256(json.dumps(metadata, sort_keys=True).encode())
        for name in sorted(arrays):
            h.update(name.encode())
            h.update(np.ascontiguousarray(arrays[name], dtype="<f8").tobytes())
        return h.hexdigest()

    def save(self, path: str | Path) -> Path:
        """Write ``path`` (npz): arrays, JSON metadata and its checksum, atomically (a killed
        write leaves the previous file)."""
        if not self.expansions_:
            raise RuntimeError("AvoidanceModel is not fitted")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays, meta = self._arrays(), self._metadata()
        meta_text = json.dumps({**meta, "sha256": self._checksum(arrays, meta)}, sort_keys=True)
        with atomic_open(path) as fh:
            np.savez(fh, **arrays, metadata=np.array(meta_text))
        return path

    @classmethod
    def load(cls, path: str | Path) -> AvoidanceModel:
        """Read a model file; a tampered, foreign, oversized or wrong-version file, or one whose
        fields have the wrong types or ranges, raises a one-line InputError naming the file
        (and the field). Nothing in the file is executed: its members are read as plain npy
        arrays (no pickle) and its metadata as JSON."""
        where = f"model: {path}"
        arrays, meta = _read_model_file(Path(path), where)
        stored = meta.pop("sha256", None)
        computed = cls._checksum(arrays, meta)
        if stored != computed:
            raise InputError(f"{where} fails its checksum (stored sha256 "
                             f"{str(stored)[:16]!r}, computed {computed[:16]!r}: altered or "
                             "corrupt)")
        if meta.get("features") != list(FEATURES):
            raise InputError(
                f"{where} was fitted on the features {_short(meta.get('features'))}; this "
                f"mpcattack fits on {list(FEATURES)} (learn it again)"
            )
        _check_metadata(meta, where)
        expansions = _expansions(arrays, where)
        model = cls(
            cv=meta["cv"], random_state=meta["random_state"], kinematics=meta["kinematics"],
            detection_radius=meta["detection_radius"],
            detection_angle=None if meta["detection_angle"] is None
            else tuple(meta["detection_angle"]),
            goal=None if meta["goal"] is None else tuple(meta["goal"]),
            sensor_period=meta["sensor_period"], info=meta["info"],
        )
        model.hyperparameters_ = meta["hyperparameters"]
        model.turn_limit_ = meta.get("turn_limit")
        model.svr_tol = meta.get("svr_tol", SVR_TOL)
        model.tie_band = meta.get("tie_band", TIE_BAND)
        model.provenance_ = meta.get("provenance")
        model.expansions_ = expansions
        return model


def _short(value: Any, width: int = 80) -> str:
    """``repr(value)``, cut to ``width`` characters."""
    text = repr(value)
    return text if len(text) <= width else text[:width - 3] + "..."


def _members() -> set[str]:
    """The npy members of a model file."""
    arrays = {f"{kind}_{j}" for kind in ARRAY_KINDS for j in range(len(Q_OUT))}
    return {f"{name}.npy" for name in arrays | {"metadata"}}


def _read_array(zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> NDArray:
    """A member's npy array, its header checked against the member's size before any data is
    read; no pickle."""
    with zf.open(info) as fh:
        version = np.lib.format.read_magic(fh)
        if version not in ((1, 0), (2, 0)):
            raise ValueError(f"npy format version {version}")
        read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                       else np.lib.format.read_array_header_2_0)
        shape, _, dtype = read_header(fh)
        if dtype.hasobject:
            raise ValueError(f"{info.filename} holds Python objects (pickle), never loaded")
        if np.prod(shape, dtype=np.float64) * dtype.itemsize > info.file_size:
            raise ValueError(f"{info.filename} declares {shape} of {dtype}, more than it holds")
    with zf.open(info) as fh:
        array = np.lib.format.read_array(fh, allow_pickle=False)
        if fh.read(1):
            raise ValueError(f"{info.filename} holds data after its array")
    return array


def _read_model_file(path: Path, where: str) -> tuple[dict[str, NDArray], dict[str, Any]]:
    """The arrays and the metadata of a model file, its size and zip members checked."""
    try:
        check_size(path, MODEL_FILE_LIMIT, "model")
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
            names = [info.filename for info in infos]
            unexpected = sorted(set(names) - _members())
            if unexpected:
                raise InputError(f"{where} holds an unexpected member {_short(unexpected[0])} "
                                 "(not an mpcattack model file)")
            if len(set(names)) != len(names):
                raise InputError(f"{where} holds a member twice (not an mpcattack model file)")
            unpacked = sum(info.file_size for info in infos)
            if unpacked > MODEL_FILE_LIMIT:
                raise InputError(f"{where} unpacks to {unpacked / MB:.3g} MB, more than the "
                                 f"{MODEL_FILE_LIMIT / MB:g} MB a model file may hold")
            if "metadata.npy" not in names:
                raise InputError(f"{where} is not an mpcattack model file (no metadata)")
            text = _read_array(zf, zf.getinfo("metadata.npy"))
            if text.dtype.kind != "U" or text.shape != ():
                raise InputError(f"{where} is not an mpcattack model file (its metadata is "
                                 "not a JSON text)")
            meta = json.loads(str(text[()]))
            if not isinstance(meta, dict) or meta.get("format") != "mpcattack.AvoidanceModel":
                raise InputError(f"{where} is not an mpcattack model file")
            version = meta.get("format_version")
            if type(version) is not int or version != FORMAT_VERSION:
                raise InputError(f"{where} has format_version {_short(version)}, this "
                                 f"mpcattack reads version {FORMAT_VERSION}")
            missing = sorted(_members() - set(names))
            if missing:
                raise InputError(f"{where} lacks the member {missing[0]}")
            arrays = {name[:-4]: _read_array(zf, zf.getinfo(name))
                      for name in names if name != "metadata.npy"}
            for name, array in arrays.items():
                if array.dtype != np.float64:
                    raise _fail(where, name, "an array of float64 numbers", array.dtype)
    except InputError:
        raise
    except (OSError, ValueError, EOFError, RecursionError, zipfile.BadZipFile, zlib.error,
            NotImplementedError) as exc:
        # a missing or damaged file (bad CRC, truncated, not a zip), a malformed npy header or
        # JSON text; NotImplementedError: a zip compression method zipfile lacks
        raise InputError(f"model: cannot read {path} as a model file ({one_line(exc)[:200]})"
                         ) from None
    return arrays, meta


def _fail(where: str, key: str, what: str, value: Any) -> InputError:
    return InputError(f"{where}: {key}: must be {what} (got {_short(value)})")


def _is_number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float) and (
        math.isfinite(value))


def _is_point(value: Any) -> bool:
    return isinstance(value, list) and len(value) == 2 and all(map(_is_number, value))


def _is_angle_range(value: Any) -> bool:
    return _is_point(value) and -math.pi - 1e-9 <= value[0] < value[1] <= math.pi + 1e-9


def _is_hyperparameters(value: Any) -> bool:
    return isinstance(value, list) and all(
        isinstance(h, dict) and all(_is_number(v) for v in h.values()) for h in value)


# the metadata's fields: (test, what it must be, required, None allowed)
_FIELDS = {
    "outputs": (lambda v: v == list(Q_OUT), f"{list(Q_OUT)}", True, False),
    "kinematics": (lambda v: v in ("unicycle", "holonomic"), "unicycle or holonomic", True,
                   False),
    "cv": (lambda v: type(v) is int and v >= 2, "an integer >= 2", True, False),
    "random_state": (lambda v: type(v) is int and v >= 0, "an integer >= 0", True, False),
    "detection_radius": (lambda v: _is_number(v) and v > 0, "a finite number > 0", True, True),
    "detection_angle": (_is_angle_range, "[low, high] in rad, -pi <= low < high <= pi", True,
                        True),
    "goal": (_is_point, "a point [x, y] of finite numbers", True, True),
    "sensor_period": (lambda v: _is_number(v) and v > 0, "a finite number > 0", True, True),
    "info": (lambda v: isinstance(v, dict), "a table", True, False),
    "hyperparameters": (_is_hyperparameters, "a list of tables of finite numbers", True,
                        False),
    "turn_limit": (lambda v: _is_number(v) and v >= 0, "a finite number >= 0", False, True),
    "svr_tol": (lambda v: _is_number(v) and v > 0, "a finite number > 0", False, False),
    "tie_band": (lambda v: _is_number(v) and v >= 0, "a finite number >= 0", False, False),
    "provenance": (lambda v: isinstance(v, dict), "a table", False, True),
}


def _check_metadata(meta: dict[str, Any], where: str) -> None:
    """Each metadata field of its type and range (InputError naming the field)."""
    for key, (test, what, required, nullable) in _FIELDS.items():
        if key not in meta:
            if required:
                raise InputError(f"{where}: {key}: missing (required: {what})")
            continue
        value = meta[key]
        if not ((value is None and nullable) or test(value)):
            raise _fail(where, key, what + (" or null" if nullable else ""), value)


def _expansions(arrays: dict[str, NDArray], where: str) -> list[RBFExpansion]:
    """The RBF expansions of the arrays, each checked: finite, shapes that agree."""
    n = len(FEATURES)
    out = []
    for j in range(len(Q_OUT)):
        a = {kind: arrays[f"{kind}_{j}"] for kind in ARRAY_KINDS}
        for kind, array in a.items():
            if not np.all(np.isfinite(array)):
                raise InputError(f"{where}: {kind}_{j}: must be finite numbers (holds NaN or "
                                 "inf)")
        if a["coef"].ndim != 1 or len(a["coef"]) < 1:
            raise _fail(where, f"coef_{j}", "an array of shape (m,), m >= 1", a["coef"].shape)
        m = len(a["coef"])
        for kind, shape in {"centres": (m, n), "scale": (n,), "bias": (1,)}.items():
            if a[kind].shape != shape:
                raise _fail(where, f"{kind}_{j}", f"an array of shape {shape}", a[kind].shape)
        if np.any(a["scale"] < 0):
            raise _fail(where, f"scale_{j}", "numbers >= 0", float(a["scale"].min()))
        out.append(RBFExpansion(a["centres"], a["coef"], a["scale"], float(a["bias"][0])))
    return out
