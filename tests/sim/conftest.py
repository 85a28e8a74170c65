"""Shared terrains for the simulator tests."""

import pytest

from joulepath.sim.analytic import plane_heightmap


@pytest.fixture(scope="session")
def flat_sim():
    from joulepath.sim import Simulator

    with Simulator(plane_heightmap(0.0)) as sim:
        yield sim
