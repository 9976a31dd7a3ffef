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
from mpcattack.model.features import FEATURES, Q_OUT, feature_map
from mpcattack.provenance import provenance

FORMAT_VERSION = 1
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
        """Write ``path`` (npz): arrays, JSON metadata and its checksum."""
        if not self.expansions_:
            raise RuntimeError("AvoidanceModel is not fitted")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays, meta = self._arrays(), self._metadata()
        meta_text = json.dumps({**meta, "sha256": self._checksum(arrays, meta)}, sort_keys=True)
        with path.open("wb") as fh:
            np.savez(fh, **arrays, metadata=np.array(meta_text))
        return path

    @classmethod
    def load(cls, path: str | Path) -> AvoidanceModel:
        """Read a model file; a tampered, foreign or wrong-version file raises InputError."""
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files if k != "metadata"}
                meta = json.loads(str(data["metadata"]))
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error,
                TypeError) as exc:  # a damaged zip (bad CRC, truncated); TypeError: a bare .npy
            raise InputError(f"model: cannot read {path} as a model file ({exc})") from None
        if not isinstance(meta, dict) or meta.get("format") != "mpcattack.AvoidanceModel":
            raise InputError(f"model: {path} is not an mpcattack model file")
        if meta.get("format_version") != FORMAT_VERSION:
            raise InputError(
                f"model: {path} has format_version {meta.get('format_version')!r}, "
                f"this mpcattack reads version {FORMAT_VERSION}"
            )
        stored = meta.pop("sha256", None)
        if stored != cls._checksum(arrays, meta):
            raise InputError(f"model: {path} fails its checksum (altered or corrupt)")
        if meta.get("features") != list(FEATURES):
            raise InputError(
                f"model: {path} was fitted on the features {meta.get('features')}; this "
                f"mpcattack fits on {list(FEATURES)} (learn it again)"
            )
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
        model.expansions_ = [
            RBFExpansion(arrays[f"centres_{j}"], arrays[f"coef_{j}"], arrays[f"scale_{j}"],
                         float(arrays[f"bias_{j}"][0]))
            for j in range(len(meta["outputs"]))
        ]
        return model
