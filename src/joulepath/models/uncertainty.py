"""Per-edge predictive uncertainty of an energy model: a heteroscedastic residual spread.

`ResidualSpread` models the residual r = (simulated net energy − predicted net energy) [J] of an edge as
N(φ·b, σ²) with ``log σ = φ(edge) · w``, φ the model's own features (`spread_features`: its predicted energy, the
edge's curvature, the plane fit's pitch, roll and RMS residual). The bias ``b`` (optional, ``fit_mean``: weighted
least squares) and ``w`` (maximum likelihood: Newton's method on the convex Gaussian negative log-likelihood) are
fitted alternately on simulated drives the model did not train on (``benchmarks/budget.py``). The fitted spread
of a shipped model is a small JSON file beside it (``shipped/<model>.spread.json``, `spread_path`); the model
files themselves are untouched.

`UncertainEnergyModel` pairs a model with its spread: an `EnergyModel` (same ``predict``) that also gives
``predict_distribution(edges) -> (prediction + bias, std (n,) [J])``, the interface `joulepath.planning.budget`
plans with.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from scipy.stats import norm

from joulepath.errors import ModelFileError
from joulepath.features.edges import EdgeBatch
from joulepath.models.base import EnergyModel, EnergyPrediction, bounded

FEATURE_NAMES = ("const", "log_abs_net", "abs_curvature", "plane_residual", "abs_pitch", "abs_roll")
"""Columns of `spread_features`."""

SPREAD_VERSION = 1


def spread_features(edges: EdgeBatch, prediction: EnergyPrediction) -> np.ndarray:
    """Features of the residual spread, (n, 6) float64, all of order 1.

    Columns (`FEATURE_NAMES`): 1; log(1 + |predicted net| / 10 J); |curvature| / 1.14 m⁻¹; RMS residual of the
    swath's plane fit / 0.02 m; |pitch| / 0.2 rad; |roll| / 0.2 rad. Reads the edges' features (computed once).
    """
    f = edges.features
    net = np.asarray(prediction.net, dtype=np.float64).reshape(-1)
    cols = [
        np.ones_like(net),
        np.log1p(np.abs(net) / 10.0),
        np.abs(edges.curvatures) / 1.14,
        np.nan_to_num(np.asarray(f.residual, dtype=np.float64), nan=0.0) / 0.02,
        np.abs(np.nan_to_num(np.asarray(f.pitch, dtype=np.float64))) / 0.2,
        np.abs(np.nan_to_num(np.asarray(f.roll, dtype=np.float64))) / 0.2,
    ]
    return np.stack(cols, axis=1)


@dataclass
class ResidualSpread:
    """Heteroscedastic Gaussian residual model: r ~ N(φ · b, exp(2 φ · w)) [J].

    Parameters
    ----------
    fit_mean : bool
        Also fit the bias ``b`` (else b = 0: the model's own prediction is the mean).
    ridge : float
        L2 penalty on the non-constant weights (regularises small data sets).
    min_std : float
        Floor on σ [J].

    Attributes
    ----------
    coef_ : (6,) float64
        ``w`` after `fit`.
    mean_coef_ : (6,) float64
        ``b`` after `fit` (zeros without ``fit_mean``).
    n_fit_ : int
        Residuals it was fitted on.
    meta : dict
        Where it was fitted (datasets, model), written to and read from its JSON file.
    """

    fit_mean: bool = True
    ridge: float = 1e-3
    min_std: float = 0.25
    coef_: np.ndarray | None = None
    mean_coef_: np.ndarray | None = None
    n_fit_: int = 0
    edge_correlation: float = 0.0
    """Correlation of consecutive edges' residuals along one driven path (measured, not fitted by `fit`)."""
    meta: dict[str, Any] = field(default_factory=dict)

    def fit(self, features: np.ndarray, residual: np.ndarray, *, rounds: int = 5) -> ResidualSpread:
        """``b`` and ``w`` for residuals ``r ~ N(φ·b, exp(2 φ·w))``, alternating WLS and ML; returns self.

        Parameters
        ----------
        features : (n, k) float
            `spread_features` rows.
        residual : (n,) float
            Simulated minus predicted net energy [J].
        """
        x = np.asarray(features, dtype=np.float64)
        r = np.asarray(residual, dtype=np.float64).reshape(-1)
        if x.ndim != 2 or x.shape[0] != r.size or r.size < x.shape[1]:
            raise ValueError(f"need (n, k) features with n ≥ k and (n,) residuals, got {x.shape} and {r.shape}")
        b = np.zeros(x.shape[1])
        self.coef_ = self._fit_log_std(x, r**2)
        for _ in range(rounds if self.fit_mean else 0):
            wt = 1.0 / self.std(x) ** 2
            pen = np.full(x.shape[1], self.ridge * r.size * float(np.mean(wt)))
            pen[0] = 0.0
            b = np.linalg.solve((x * wt[:, None]).T @ x + np.diag(pen), x.T @ (wt * r))
            self.coef_ = self._fit_log_std(x, (r - x @ b) ** 2)
        self.mean_coef_ = b
        self.n_fit_ = int(r.size)
        return self

    def _fit_log_std(self, x: np.ndarray, r2: np.ndarray, max_iter: int = 100) -> np.ndarray:
        """Newton's method for the ML ``w`` of zero-mean residuals with squares ``r2``."""
        k = x.shape[1]
        pen = np.full(k, self.ridge * r2.size)
        pen[0] = 0.0
        w = np.zeros(k)
        w[0] = 0.5 * np.log(max(float(np.mean(r2)), self.min_std**2))

        def nll(v: np.ndarray) -> float:
            s = x @ v
            return float(np.sum(s + 0.5 * r2 * np.exp(-2.0 * s)) + 0.5 * np.sum(pen * v * v))

        f = nll(w)
        for _ in range(max_iter):
            e = r2 * np.exp(-2.0 * (x @ w))
            grad = x.T @ (1.0 - e) + pen * w
            hess = (x * (2.0 * e)[:, None]).T @ x + np.diag(pen) + 1e-9 * np.eye(k)
            step = np.linalg.solve(hess, grad)
            t = 1.0
            while t > 1e-6:
                cand = w - t * step
                fc = nll(cand)
                if fc <= f:
                    break
                t *= 0.5
            if t <= 1e-6:
                break
            w, f_old, f = cand, f, fc
            if f_old - f < 1e-10 * max(1.0, abs(f)):
                break
        return w

    def bias(self, features: np.ndarray) -> np.ndarray:
        """(n,) float64 expected residual φ·b [J] (add it to the model's net prediction)."""
        if self.mean_coef_ is None:
            return np.zeros(np.asarray(features).shape[0])
        return np.asarray(features, dtype=np.float64) @ self.mean_coef_

    def std(self, features: np.ndarray) -> np.ndarray:
        """(n,) float64 predictive standard deviation σ [J] of the net-energy residual."""
        if self.coef_ is None:
            raise ValueError("ResidualSpread is not fitted")
        s = np.asarray(features, dtype=np.float64) @ self.coef_
        return np.maximum(np.exp(np.clip(s, -20.0, 20.0)), self.min_std)

    def to_dict(self) -> dict[str, Any]:
        if self.coef_ is None:
            raise ValueError("ResidualSpread is not fitted")
        b = np.zeros_like(self.coef_) if self.mean_coef_ is None else self.mean_coef_
        return {"kind": "residual_spread", "version": SPREAD_VERSION, "features": list(FEATURE_NAMES),
                "coef": [float(v) for v in self.coef_], "mean_coef": [float(v) for v in b],
                "fit_mean": self.fit_mean, "ridge": self.ridge, "min_std": self.min_std,
                "n_fit": self.n_fit_, "edge_correlation": self.edge_correlation, "meta": self.meta}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ResidualSpread:
        if d.get("kind") != "residual_spread" or list(d.get("features", [])) != list(FEATURE_NAMES):
            raise ValueError("not a residual_spread file of this version")
        return cls(fit_mean=bool(d.get("fit_mean", True)), ridge=float(d["ridge"]), min_std=float(d["min_std"]),
                   coef_=np.asarray(d["coef"], dtype=float),
                   mean_coef_=np.asarray(d.get("mean_coef", np.zeros(len(FEATURE_NAMES))), dtype=float),
                   n_fit_=int(d.get("n_fit", 0)), edge_correlation=float(d.get("edge_correlation", 0.0)),
                   meta=dict(d.get("meta", {})))

    def save(self, path: str | Path) -> Path:
        from joulepath.fileio import write_json

        return write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | Path) -> ResidualSpread:
        """Raises `ModelFileError` for a missing or malformed file."""
        path = Path(path)
        try:
            return cls.from_dict(json.loads(path.read_text()))
        except FileNotFoundError as exc:
            raise ModelFileError(f"{path}: no such uncertainty file") from exc
        except (ValueError, KeyError, TypeError) as exc:
            raise ModelFileError(f"{path}: not a residual-spread file ({exc})") from exc


@runtime_checkable
class DistributionModel(Protocol):
    """An energy model that also gives each edge's net-energy standard deviation [J]."""

    name: str

    def predict(self, edges: EdgeBatch) -> EnergyPrediction: ...

    def predict_distribution(self, edges: EdgeBatch) -> tuple[EnergyPrediction, np.ndarray]: ...


class UncertainEnergyModel:
    """A model with its fitted `ResidualSpread` (or a fixed σ): ``predict`` unchanged, plus
    ``predict_distribution(edges) -> (prediction, std (n,) [J])``.

    Parameters
    ----------
    model : EnergyModel
    spread : ResidualSpread or float
        Fitted spread, or a constant σ [J] (0 for the simulator's own ground truth).
    """

    def __init__(self, model: EnergyModel, spread: ResidualSpread | float) -> None:
        self.model = model
        self.spread = spread
        self.name = str(getattr(model, "name", type(model).__name__))

    def predict(self, edges: EdgeBatch) -> EnergyPrediction:
        return self.model.predict(edges)

    def predict_distribution(self, edges: EdgeBatch) -> tuple[EnergyPrediction, np.ndarray]:
        """(prediction with the spread's bias added to its net energy, σ (n,) [J]): the predictive
        distribution of each edge's net energy is N(prediction.net, σ²); the bias never takes the net energy below
        the physics floor (`joulepath.models.base.bounded`)."""
        pred = self.model.predict(edges)
        if not isinstance(self.spread, ResidualSpread):
            return pred, np.full(len(edges), float(self.spread))
        x = spread_features(edges, pred)
        return bounded(shift_net(pred, self.spread.bias(x)), edges), self.spread.std(x)


def shift_net(pred: EnergyPrediction, delta: np.ndarray) -> EnergyPrediction:
    """``pred`` with ``delta`` (n,) [J] added to its net energy: a positive shift adds to E_c, a negative one to E_r,
    so both stay ≥ 0."""
    d = np.asarray(delta, dtype=np.float64)
    return EnergyPrediction(np.asarray(pred.energy_consumed, dtype=np.float64) + np.maximum(d, 0.0),
                            np.asarray(pred.energy_recovered, dtype=np.float64) + np.maximum(-d, 0.0))


def spread_path(model_name: str) -> Path:
    """Shipped spread file of a shipped model name (``conv1d`` → ``shipped/conv1d.spread.json``)."""
    from importlib import resources

    stem = {"conv1d+": "conv1d-plus"}.get(model_name, model_name)
    return Path(str(resources.files("joulepath.models").joinpath("shipped", f"{stem}.spread.json")))


def find_spread(source: str | Path) -> ResidualSpread | None:
    """The fitted spread of a model by its ``--model`` value: the shipped one for a shipped name, else
    ``<file>.spread.json`` beside a model file; None when there is none (the simulator, an unfitted file)."""
    from joulepath.models import SHIPPED

    key = str(source)
    path = spread_path(key) if key in SHIPPED else Path(key).with_suffix(".spread.json")
    return ResidualSpread.load(path) if path.is_file() else None


def with_uncertainty(model: EnergyModel, source: str | Path) -> UncertainEnergyModel:
    """``model`` with its spread: the shipped one for a shipped name, ``<file>.spread.json`` beside a model file,
    σ = 0 for the simulator (it *is* the per-edge ground truth); raises `ModelFileError` when none exists."""
    from joulepath.models.sim import SimulatorModel

    if isinstance(model, SimulatorModel):
        return UncertainEnergyModel(model, 0.0)
    key = str(source)
    from joulepath.models import SHIPPED

    path = spread_path(key) if key in SHIPPED else Path(key).with_suffix(".spread.json")
    if not path.is_file():
        raise ModelFileError(f"model {key!r} has no fitted uncertainty ({path} is missing); fit one with "
                             "benchmarks/budget.py")
    return UncertainEnergyModel(model, ResidualSpread.load(path))


def interval_coverage(residual: np.ndarray, std: np.ndarray, levels: tuple[float, ...] = (0.5, 0.8, 0.95)
                      ) -> dict[str, float]:
    """Fraction of residuals inside their central P-interval ±z_{(1+P)/2}·σ, per level P (keys ``"0.5"``, …)."""
    r = np.abs(np.asarray(residual, dtype=np.float64))
    s = np.asarray(std, dtype=np.float64)
    return {f"{p:g}": float(np.mean(r <= norm.ppf(0.5 + 0.5 * p) * s)) for p in levels}


def gaussian_nll(residual: np.ndarray, std: np.ndarray) -> float:
    """Mean Gaussian negative log-likelihood [nats] of residuals under N(0, σ²)."""
    r = np.asarray(residual, dtype=np.float64)
    s = np.asarray(std, dtype=np.float64)
    return float(np.mean(0.5 * np.log(2 * np.pi * s * s) + 0.5 * (r / s) ** 2))
