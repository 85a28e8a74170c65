"""The models shipped inside the package: they load, honour the contract, and know basic physics."""

from __future__ import annotations

import numpy as np
import pytest

from joulepath.features.edges import EdgeBatch
from joulepath.models import check_energy_model, load_model
from joulepath.rover import default_spec
from joulepath.sim.analytic import plane_heightmap, ramp_energy
from joulepath.terrain import Terrain

SHIPPED = ["conv1d", "conv1d+", "conv1d-paper", "ramp"]


def straight_edge(pitch: float) -> EdgeBatch:
    """One straight primitive from the centre of a plane whose path pitch is ``pitch`` [rad] at heading 0."""
    hm = plane_heightmap(pitch, 0.0, 0.0, half=3.0)
    terrain = Terrain.from_heightmap(hm, density=256.0, seed=0)
    return EdgeBatch(np.array([[-0.7, 0.0, 0.0]]), np.array([4]), terrain)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_model_loads_for_this_rover_and_passes_the_contract(name):
    model = load_model(name)
    terrain = Terrain.from_heightmap(plane_heightmap(0.08, 0.03, 0.4, half=3.0), seed=1)
    edges = EdgeBatch(np.tile([-0.7, 0.0, 0.0], (9, 1)), np.arange(9), terrain)
    check_energy_model(model, edges)


def predicted_net(name: str, pitches: np.ndarray) -> np.ndarray:
    model = load_model(name)
    return np.array([model.predict(straight_edge(p)).net[0] for p in pitches])


PITCHES = np.radians([-10.0, -5.0, 0.0, 5.0, 10.0])


def test_shipped_ramp_model_matches_the_analytic_ramp_energy():
    """Straight drives on planes of −10°…+10°: within 15 % (or 3 J) of the steady-state energy."""
    expected = ramp_energy(PITCHES, default_spec(), 1.375).net  # the lattice's 1.375 m is horizontal
    np.testing.assert_allclose(predicted_net("ramp", PITCHES), expected, rtol=0.15, atol=3.0)


@pytest.mark.parametrize("name", ["conv1d", "conv1d+"])
def test_shipped_networks_learned_the_work_against_gravity(name):
    """Net energy rises with pitch, and the +10° minus −10° difference is the analytic one within 10 %.

    (Their absolute level on perfectly smooth planes is not asserted: the MET training terrain is never smooth, and
    on a flat plane both networks predict ~25 J against 8.2 J — docs/results.md.)
    """
    net = predicted_net(name, PITCHES)
    expected = ramp_energy(PITCHES, default_spec(), 1.375).net
    assert np.all(np.diff(net) > 0), net
    assert abs((net[-1] - net[0]) - (expected[-1] - expected[0])) < 0.10 * (expected[-1] - expected[0])
