"""Fixtures for the model tests (synthetic data from models_synth.py)."""

from __future__ import annotations

import numpy as np
import pytest
from models_synth import plane_terrain, synthetic

from joulepath.terrain import Terrain


@pytest.fixture(scope="session")
def data() -> dict[str, np.ndarray]:
    return synthetic(1500, seed=0)


@pytest.fixture(scope="session")
def terrain() -> Terrain:
    return plane_terrain()


@pytest.fixture(scope="session")
def small_models(data):
    """A quickly trained conv1d and conv1d+ (3 epochs on 400 samples: enough for contract tests, not accuracy)."""
    from joulepath.models import Conv1DEnergyModel

    out = {}
    for v in ("conv1d", "conv1d+"):
        out[v] = Conv1DEnergyModel(variant=v, epochs=3, learning_rate=1e-3, seed=1).fit(
            data["grids"][:400], data["ec"][:400], data["er"][:400], curvature=data["curvature"][:400],
            speed=data["speed"][:400])
    return out
