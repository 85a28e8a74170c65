"""Transition-aware edge costs: an additive term for the curvature an edge comes from, wrapping any `EnergyModel`.

An edge's energy depends on the curvature the rover comes from: driven on from κ_prev, the steering swings (and
the wheels work against the swing) where a per-edge drive starts settled with its steering preset. The term is
fitted on consecutive primitive pairs (`joulepath collect --pairs`, docs/dataset.md) as

    T(κ_prev → κ) = E_pair − E_settled(prev) − E_settled(edge)   [J]

(the pair drive's two edges, wheels and steering motor, minus each edge driven alone from a settled start), by
non-negative least squares on an intercept, ``|Δκ|`` and ``Δκ²``. The intercept covers the *two* edges of a
pair (closed-loop driving on rough ground against open-loop settled drives), so half of it is charged per
edge driven on (``offset``); T is ≥ 0 and grows with |Δκ|. It is added to E_c of the edge *after* the change.
`TransitionModel.predict` is the wrapped model's prediction unchanged (the paper's per-edge protocol,
prev = settled); `TransitionModel.predict_from` adds T. Why this design, and its fit: docs/planning.md,
"Transitions".
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.errors import ModelFileError
from joulepath.features.edges import EdgeBatch
from joulepath.fileio import write_json
from joulepath.models.base import EnergyModel, EnergyPrediction

TRANSITION_FORMAT = "joulepath-transition"
SHIPPED_TRANSITION = Path(__file__).parent / "shipped" / "transition.json"
"""The fitted parameters shipped with joulepath (`fit_transition` on the committed pair collection)."""

FEATURES = ("abs_dk", "dk2")
"""Regressors of T: |κ − κ_prev| [1/m] and (κ − κ_prev)² [1/m²]."""


def design(prev_curvature: np.ndarray, curvature: np.ndarray) -> np.ndarray:
    """(n, 2) regressors `FEATURES` of edges of ``curvature`` (n,) [1/m] coming from ``prev_curvature`` (n,)."""
    dk = np.asarray(curvature, dtype=np.float64) - np.asarray(prev_curvature, dtype=np.float64)
    return np.stack([np.abs(dk), dk * dk], axis=-1)


@dataclass(frozen=True)
class TransitionParams:
    """Fitted T = offset + c_abs·|Δκ| + c_sq·Δκ² [J] (clamped at 0) per edge driven on, and how it was fitted.

    Attributes
    ----------
    coef : (2,) tuple of float
        [J·m, J·m²] for `FEATURES`.
    offset : float
        [J] charged on every edge driven on from another (not from a settled start): half the pairs' intercept.
    fit : dict
        Fit report (samples, held-out R² and MAE [J], sources); informational.
    """

    coef: tuple[float, float]
    offset: float = 0.0
    fit: dict[str, Any] = field(default_factory=dict)

    def energy(self, prev_curvature: np.ndarray, curvature: np.ndarray) -> np.ndarray:
        """(n,) transition energy [J] ≥ 0 of edges of ``curvature`` entered from ``prev_curvature`` [1/m]."""
        t = design(prev_curvature, curvature) @ np.asarray(self.coef, dtype=np.float64) + self.offset
        return np.maximum(t, 0.0)

    def pair_energy(self, prev_curvature: np.ndarray, curvature: np.ndarray) -> np.ndarray:
        """(n,) T [J] of a whole pair as `pair_targets` measures it (both edges' offsets)."""
        return self.energy(prev_curvature, curvature) + self.offset

    def to_json(self) -> dict[str, Any]:
        return {"format": TRANSITION_FORMAT, "version": 1, "features": list(FEATURES),
                "coef": [float(c) for c in self.coef], "offset": float(self.offset), "fit": self.fit}

    def save(self, path: str | os.PathLike) -> None:
        """Write the parameters atomically as JSON."""
        write_json(Path(path), self.to_json(), indent=2)

    @classmethod
    def load(cls, path: str | os.PathLike = SHIPPED_TRANSITION) -> TransitionParams:
        """Read parameters written by `save`; ModelFileError (one line) for a missing or malformed file."""
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ModelFileError(f"{path}: cannot read transition parameters ({exc.__class__.__name__})") from None
        coef = data.get("coef") if isinstance(data, dict) else None
        if (data.get("format") != TRANSITION_FORMAT if isinstance(data, dict) else True) or not (
            isinstance(coef, list) and len(coef) == len(FEATURES)
            and all(isinstance(c, int | float) and np.isfinite(c) for c in coef)
        ):
            raise ModelFileError(f"{path}: not a joulepath transition parameter file")
        offset = data.get("offset", 0.0)
        if isinstance(offset, bool) or not isinstance(offset, int | float) or not np.isfinite(offset):
            raise ModelFileError(f"{path}: offset must be a number")
        return cls(coef=(float(coef[0]), float(coef[1])), offset=float(offset), fit=dict(data.get("fit", {})))


def pair_targets(table: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(prev_curvature (m,), curvature (m,), T (m,) [J]) of the usable pair rows of a dataset table.

    Usable: ``status == "ok"``, a previous primitive (not settled) and every energy of the pair finite (both
    settled baselines completed). T is the pair drive's two edges (wheels and steering) minus the two settled
    per-edge drives.
    """
    col = {c: np.asarray(table.column(c).to_numpy(zero_copy_only=False), dtype=np.float64)
           for c in ("prev_curvature", "curvature", "energy_consumed", "energy_recovered", "steering_energy",
                     "prev_energy", "settled_energy", "prev_settled_energy")}
    prev = np.asarray(table.column("prev_primitive").to_numpy())
    status = np.asarray(table.column("status").to_pylist())
    t = (col["prev_energy"] + col["energy_consumed"] - col["energy_recovered"] + col["steering_energy"]
         - col["settled_energy"] - col["prev_settled_energy"])
    ok = (status == "ok") & (prev >= 0) & np.isfinite(t)
    return col["prev_curvature"][ok], col["curvature"][ok], t[ok]


def fit_transition(prev_curvature: np.ndarray, curvature: np.ndarray, target: np.ndarray,
                   fit: dict[str, Any] | None = None, *, intercept: bool = True,
                   weights: np.ndarray | None = None) -> TransitionParams:
    """Non-negative least squares of the pairs' T (`pair_targets`) on [1, `design`] (``intercept``) or `design`:
    every coefficient ≥ 0, so T ≥ 0 and non-decreasing in |Δκ|. The intercept is a pair's (two edges'), so the
    per-edge ``offset`` is half of it. ``weights`` (m,) ≥ 0 weight the squared residuals (e.g. each terrain
    equally)."""
    from scipy.optimize import nnls

    X = design(prev_curvature, curvature)
    if intercept:
        X = np.column_stack([np.ones(X.shape[0]), X])
    y = np.asarray(target, dtype=np.float64)
    if weights is not None:
        w = np.sqrt(np.asarray(weights, dtype=np.float64))
        X, y = X * w[:, None], y * w
    coef, _ = nnls(X, y)
    offset = 0.5 * float(coef[0]) if intercept else 0.0
    c = coef[1:] if intercept else coef
    return TransitionParams(coef=(float(c[0]), float(c[1])), offset=offset, fit=dict(fit or {}))


class TransitionModel:
    """Any `EnergyModel` plus the transition term of `TransitionParams`.

    Parameters
    ----------
    base : EnergyModel
        The per-edge model (settled start, the paper's protocol).
    params : TransitionParams, optional
        Default: the shipped fit (`SHIPPED_TRANSITION`).
    """

    transition_aware = True

    def __init__(self, base: EnergyModel, params: TransitionParams | None = None) -> None:
        self.base = base
        self.params = TransitionParams.load() if params is None else params
        self.name = str(getattr(base, "name", type(base).__name__))

    def predict(self, edges: EdgeBatch) -> EnergyPrediction:
        """The wrapped model's prediction, unchanged: each edge from a settled start (the per-edge protocol)."""
        return self.base.predict(edges)

    def transition_energy(self, prev_curvature: np.ndarray, curvature: np.ndarray) -> np.ndarray:
        """(n,) T [J] ≥ 0 of edges of ``curvature`` [1/m] entered from ``prev_curvature`` [1/m]."""
        return self.params.energy(prev_curvature, curvature)

    def predict_from(self, edges: EdgeBatch, prev_curvature: np.ndarray) -> EnergyPrediction:
        """Prediction of ``edges`` driven on from ``prev_curvature`` (n,) [1/m] (NaN: settled start, no term)."""
        pred = self.base.predict(edges)
        prev = np.asarray(prev_curvature, dtype=np.float64).reshape(-1)
        k = edges.curvatures
        t = np.where(np.isfinite(prev), self.transition_energy(np.where(np.isfinite(prev), prev, k), k), 0.0)
        return EnergyPrediction(np.asarray(pred.energy_consumed, dtype=np.float64) + t,
                                np.asarray(pred.energy_recovered, dtype=np.float64))

    def __getattr__(self, name: str) -> Any:  # the wrapped model's other attributes (spec, card, …)
        if name == "base":
            raise AttributeError(name)
        return getattr(self.base, name)


def is_transition_aware(model: Any) -> bool:
    """Whether ``model`` prices curvature changes (`TransitionModel.transition_energy`)."""
    return bool(getattr(model, "transition_aware", False)) and callable(getattr(model, "transition_energy", None))
