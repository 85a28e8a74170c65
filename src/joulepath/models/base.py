"""The `EnergyModel` protocol shared by training, evaluation and planning, and the physics floor of predictions."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from joulepath.features.edges import EdgeBatch


@dataclass(frozen=True)
class EnergyPrediction:
    """Predicted energies of n edges, optionally with per-edge standard deviations.

    Attributes
    ----------
    energy_consumed : (n,) float64
        E_c ≥ 0 [J].
    energy_recovered : (n,) float64
        E_r ≥ 0 [J], magnitude of the energy recovered.
    std_consumed, std_recovered, std_net : (n,) float64 or None
        Predictive standard deviations [J] of E_c, E_r and the net energy E_c − E_r (None: the model gives no
        uncertainty). The net's is its own array, not derived from the other two: E_c and E_r are correlated.
    """

    energy_consumed: np.ndarray
    energy_recovered: np.ndarray
    std_consumed: np.ndarray | None = None
    std_recovered: np.ndarray | None = None
    std_net: np.ndarray | None = None

    @property
    def net(self) -> np.ndarray:
        """(n,) float64 net energy E_c − E_r [J] (the planning cost; may be negative)."""
        return self.energy_consumed - self.energy_recovered

    @property
    def has_std(self) -> bool:
        """Whether the prediction carries the net energy's standard deviation."""
        return self.std_net is not None


@runtime_checkable
class EnergyModel(Protocol):
    """Anything that predicts (E_c, E_r) for a batch of edges."""

    name: str

    def predict(self, edges: EdgeBatch) -> EnergyPrediction: ...


def net_floor(edges: EdgeBatch) -> np.ndarray:
    """(n,) float64 physics lower bound [J] on each edge's net energy (NaN where it is unknown).

    `joulepath.rover.bounds.net_energy_lower_bound` (the one bound, validated on the simulator's edges) between
    each edge's start pose and its primitive's nominal end pose, on the edges' terrain height map. NaN for edges
    off the map, and for every edge when the terrain has no height map.
    """
    from joulepath.rover.bounds import net_energy_lower_bound

    n = len(edges)
    hm = getattr(edges.terrain, "heightmap", None)
    if hm is None or n == 0:
        return np.full(n, np.nan)
    ends = edges.lattice.end_poses(edges.poses, edges.primitives)
    return np.asarray(net_energy_lower_bound(hm, edges.poses, ends, edges.lattice.length, edges.spec),
                      dtype=np.float64)


def bound_prediction(prediction: EnergyPrediction, floor: np.ndarray) -> EnergyPrediction:
    """``prediction`` with every net energy below ``floor`` (n,) [J] raised to it (NaN floors leave it alone).

    The shortfall is added to E_c; E_r is kept as predicted (it is not bounded by the net drop: the simulator
    recovers energy on uphill edges too, braking over bumps and between wheels). Standard deviations are kept.
    """
    f = np.asarray(floor, dtype=np.float64).reshape(-1)
    ec = np.asarray(prediction.energy_consumed, dtype=np.float64)
    short = np.where(np.isfinite(f), f - (ec - prediction.energy_recovered), 0.0)
    if not (short > 0.0).any():
        return prediction
    return EnergyPrediction(ec + np.maximum(short, 0.0), prediction.energy_recovered, prediction.std_consumed,
                            prediction.std_recovered, prediction.std_net)


def bounded(prediction: EnergyPrediction, edges: EdgeBatch) -> EnergyPrediction:
    """``bound_prediction(prediction, net_floor(edges))``: what every learned model's ``predict`` returns."""
    return bound_prediction(prediction, net_floor(edges))
