"""The `EnergyModel` protocol shared by training, evaluation and planning."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from joulepath.features.edges import EdgeBatch


@dataclass(frozen=True)
class EnergyPrediction:
    """Predicted energies of n edges.

    Attributes
    ----------
    energy_consumed : (n,) float64
        E_c ≥ 0 [J].
    energy_recovered : (n,) float64
        E_r ≥ 0 [J], magnitude of the energy recovered.
    """

    energy_consumed: np.ndarray
    energy_recovered: np.ndarray

    @property
    def net(self) -> np.ndarray:
        """(n,) float64 net energy E_c − E_r [J] (the planning cost; may be negative)."""
        return self.energy_consumed - self.energy_recovered


@runtime_checkable
class EnergyModel(Protocol):
    """Anything that predicts (E_c, E_r) for a batch of edges."""

    name: str

    def predict(self, edges: EdgeBatch) -> EnergyPrediction: ...
