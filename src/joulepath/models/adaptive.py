"""`AdaptiveEnergyModel`: a model corrected online, in closed form, from the energy measured on each driven edge.

The measured net energy y of an edge is modelled as the wrapped model's prediction plus a linear correction::

    y = net(edge) + φ(edge) · w + ε,    ε ~ N(0, σ(edge)²),    w ~ N(m₀, S₀)

with φ = [1, E_c / 10 J, E_r / 10 J] by default (`default_basis`): an offset per edge (rolling resistance, hotel
losses in the drivetrain) and scale factors on the predicted consumption and recovery (a heavier rover, softer
ground: energy roughly proportional to mass and resistance), or any ``basis(edges, prediction) -> (n, k)`` — the
network's penultimate features for a Bayesian last layer. `net_basis` ([1, net / 10 J]) is the physically reduced
form (`joulepath.rover.bounds`: W = m·g·Δz + D with D ≥ Crr·m·g·L; a payload scales the whole net by the mass
ratio, and since every lattice arc has the same length L, softer ground adds a constant per edge); measured on
fresh missions it is no better than the default (docs/battery.md), so it is an option, not the default.

σ(edge) is the model's `ResidualSpread` when it has one, else ``noise_std``, with ``extra_std`` and an optional
relative part ``relative_std``·|net| added in quadrature. `update` is the conjugate Gaussian update (Bishop, PRML
eq. 3.50–3.51, with a diagonal heteroscedastic noise)::

    S_n⁻¹ = S₀⁻¹ + Φᵀ D⁻¹ Φ,    m_n = S_n (S₀⁻¹ m₀ + Φᵀ D⁻¹ (y − net)),    D = diag(σ²)

so updating edge by edge equals one batch update, and with no data the model is the prior (m₀ = 0: the wrapped
model itself, with variance σ² + φ S₀ φᵀ). The predictive distribution of a new edge's net energy is
N(net + φ m_n, σ² + φ S_n φᵀ).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from joulepath.features.edges import EdgeBatch
from joulepath.models.base import EnergyModel, EnergyPrediction, bounded
from joulepath.models.uncertainty import ResidualSpread, shift_net, spread_features

Basis = Callable[[EdgeBatch, EnergyPrediction], np.ndarray]

DEFAULT_PRIOR_STD = np.array([10.0, 5.0, 5.0])
"""Prior σ of the default basis's weights: offset [J per edge], and the weights of E_c / 10 J and E_r / 10 J — a
weight w scales E_c by 1 + w/10, so 5 is ±50 % at one σ (a payload of half the rover's mass, ground twice as soft).
It was 1.0 (±10 %) until the mission benchmark showed a 12 kg payload (×1.4 on E_c) being learned as an offset."""

NET_PRIOR_STD = np.array([10.0, 2.0])
"""Prior σ for `net_basis`: ±10 J of offset per edge, ±20 % on the net energy at one σ (the candidate selected on
replays of the mission benchmark's seeds 270–284 with ``relative_std`` 0.3; docs/battery.md)."""


def default_basis(edges: EdgeBatch, prediction: EnergyPrediction) -> np.ndarray:
    """(n, 3) float64: [1, E_c / 10 J, E_r / 10 J] of the wrapped model's prediction."""
    c = np.asarray(prediction.energy_consumed, dtype=np.float64).reshape(-1)
    r = np.asarray(prediction.energy_recovered, dtype=np.float64).reshape(-1)
    return np.stack([np.ones_like(c), c / 10.0, r / 10.0], axis=1)


def net_basis(edges: EdgeBatch, prediction: EnergyPrediction) -> np.ndarray:
    """(n, 2) float64: [1, net / 10 J] of the wrapped model's prediction (an offset per edge and a scale)."""
    net = np.asarray(prediction.net, dtype=np.float64).reshape(-1)
    return np.stack([np.ones_like(net), net / 10.0], axis=1)


class AdaptiveEnergyModel:
    """Bayesian linear correction of a model's net energy, updated in closed form from measured edges.

    Parameters
    ----------
    model : EnergyModel
        The wrapped (prior) model; never modified.
    spread : ResidualSpread or None
        Per-edge noise σ of a measurement about the corrected prediction; None: ``noise_std`` for every edge.
    noise_std : float
        Constant σ [J] when ``spread`` is None.
    extra_std : float
        σ [J] added in quadrature to every measurement's noise: what a measurement holds beyond what the spread
        describes (the `DriveOverhead` spread τ when the measurements come from closed-loop drives, not edges
        driven alone). Also part of the predictive variance.
    relative_std : float
        κ: κ·|net| [J] (the wrapped model's net prediction) is added in quadrature to every measurement's noise
        and to the predictive variance (default 0: the spread's noise alone).
    prior_std : float or (k,) float or None
        Prior standard deviation of each weight (S₀ = diag(prior_std²)); None: `DEFAULT_PRIOR_STD` for the
        default basis (±10 J of offset per edge and ±50 % on E_c and E_r at one σ), `NET_PRIOR_STD` for
        `net_basis`, 1.0 for any other.
    basis : callable or None
        ``basis(edges, prediction) -> (n, k)``; None: `default_basis` (k = 3).
    prior_mean : (k,) float or None
        m₀ (default zeros: no correction).
    k : int or None
        Number of weights; None: 2 for `net_basis`, 3 for the default basis and any other.

    Attributes
    ----------
    mean_ : (k,) float64
        Posterior mean m_n of the weights.
    cov_ : (k, k) float64
        Posterior covariance S_n.
    n_updates_ : int
        Edges absorbed so far.
    """

    def __init__(self, model: EnergyModel, *, spread: ResidualSpread | None = None, noise_std: float = 5.0,
                 prior_std: float | np.ndarray | None = None, basis: Basis | None = None,
                 prior_mean: np.ndarray | None = None, k: int | None = None, extra_std: float = 0.0,
                 relative_std: float = 0.0) -> None:
        self.model = model
        self.spread = spread
        self.noise_std = float(noise_std)
        self.extra_std = float(extra_std)
        self.relative_std = float(relative_std)
        self.basis: Basis = basis or default_basis
        if k is None:
            k = NET_PRIOR_STD.size if self.basis is net_basis else 3
        if prior_std is None:
            prior_std = (DEFAULT_PRIOR_STD if self.basis is default_basis
                         else NET_PRIOR_STD if self.basis is net_basis else 1.0)
        ps = np.broadcast_to(np.asarray(prior_std, dtype=np.float64), (k,)).copy()
        self.prior_mean = np.zeros(k) if prior_mean is None else np.asarray(prior_mean, dtype=np.float64).reshape(k)
        self.prior_cov = np.diag(ps**2)
        self.name = f"{getattr(model, 'name', type(model).__name__)}+adapt"
        self.reset()

    def reset(self) -> AdaptiveEnergyModel:
        """Forget every update (back to the prior); returns self."""
        self.mean_ = self.prior_mean.copy()
        self.cov_ = self.prior_cov.copy()
        self._precision = np.linalg.inv(self.prior_cov)
        self._shift = self._precision @ self.prior_mean  # S⁻¹ m, the natural parameter
        self.n_updates_ = 0
        return self

    def _noise(self, edges: EdgeBatch, pred: EnergyPrediction) -> np.ndarray:
        """(n,) measurement σ [J]: the spread's (or ``noise_std``), with ``extra_std`` and ``relative_std``·|net|
        in quadrature."""
        base = (np.full(len(edges), self.noise_std) if self.spread is None
                else self.spread.std(spread_features(edges, pred)))
        rel = self.relative_std * np.abs(np.asarray(pred.net, dtype=np.float64).reshape(-1))
        return np.sqrt(base**2 + self.extra_std**2 + rel**2)

    def update(self, edges: EdgeBatch, measured_net: np.ndarray) -> AdaptiveEnergyModel:
        """Absorb measured net energies [J] of driven edges ((n,), the same order as ``edges``); returns self.

        Non-finite measurements (a faulted edge) are skipped.
        """
        y = np.asarray(measured_net, dtype=np.float64).reshape(-1)
        if y.size != len(edges):
            raise ValueError(f"{len(edges)} edges but {y.size} measurements")
        keep = np.isfinite(y)
        if not keep.any():
            return self
        sub = edges if keep.all() else edges.subset(keep)
        pred = self.model.predict(sub)
        phi = np.asarray(self.basis(sub, pred), dtype=np.float64)
        d = 1.0 / self._noise(sub, pred) ** 2
        self._precision = self._precision + (phi * d[:, None]).T @ phi
        self._shift = self._shift + phi.T @ (d * (y[keep] - np.asarray(pred.net, dtype=np.float64)))
        self.cov_ = np.linalg.inv(self._precision)
        self.cov_ = 0.5 * (self.cov_ + self.cov_.T)
        self.mean_ = np.linalg.solve(self._precision, self._shift)
        self.n_updates_ += int(keep.sum())
        return self

    def predict_net(self, edges: EdgeBatch) -> tuple[np.ndarray, np.ndarray, EnergyPrediction]:
        """Predictive mean (n,) [J] and variance (n,) [J²] of each edge's net energy, and the wrapped prediction."""
        pred = self.model.predict(edges)
        phi = np.asarray(self.basis(edges, pred), dtype=np.float64)
        mean = np.asarray(pred.net, dtype=np.float64) + phi @ self.mean_
        var = self._noise(edges, pred) ** 2 + np.einsum("ij,jk,ik->i", phi, self.cov_, phi)
        return mean, var, pred

    def predict(self, edges: EdgeBatch) -> EnergyPrediction:
        """The corrected prediction (an `EnergyModel`): a positive correction adds to E_c, a negative one to E_r,
        so ``net`` is the predictive mean and both stay ≥ 0; a correction never takes the net energy below the
        physics floor (`joulepath.models.base.bounded`)."""
        mean, _, pred = self.predict_net(edges)
        return bounded(shift_net(pred, mean - np.asarray(pred.net, dtype=np.float64)), edges)

    def predict_distribution(self, edges: EdgeBatch) -> tuple[EnergyPrediction, np.ndarray]:
        """(corrected prediction, predictive std (n,) [J]) — the `DistributionModel` interface."""
        mean, var, pred = self.predict_net(edges)
        return bounded(shift_net(pred, mean - np.asarray(pred.net, dtype=np.float64)), edges), np.sqrt(var)

    def state(self) -> dict[str, Any]:
        """JSON-ready posterior (for a mission log)."""
        return {"mean": self.mean_.tolist(), "cov": self.cov_.tolist(), "n_updates": self.n_updates_}

    def load_state(self, state: dict[str, Any]) -> AdaptiveEnergyModel:
        """Continue from a posterior written by `state` (a resumed campaign); returns self."""
        k = self.prior_mean.size
        mean = np.asarray(state["mean"], dtype=np.float64).reshape(k)
        cov = np.asarray(state["cov"], dtype=np.float64).reshape(k, k)
        self.mean_, self.cov_ = mean, cov
        self._precision = np.linalg.inv(cov)
        self._shift = self._precision @ mean
        self.n_updates_ = int(state.get("n_updates", 0))
        return self

