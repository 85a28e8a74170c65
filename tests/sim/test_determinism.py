"""A drive's result depends only on its own pose and primitive: not on batch, batch size or thread count."""

import numpy as np

from joulepath.sim import Simulator
from joulepath.terrain.families import generate


def test_results_independent_of_batching_and_threads():
    hm = generate("met", size=8.0, seed=2)
    rng = np.random.default_rng(4)
    poses = np.stack([rng.uniform(2.5, 5.5, 4), rng.uniform(2.5, 5.5, 4), rng.uniform(-np.pi, np.pi, 4)], axis=1)
    prims = np.array([0, 4, 8, 2])
    with Simulator(hm, nthread=2, batch_size=4) as sim:
        together = sim.drive(poses, prims)
    with Simulator(hm, nthread=1, batch_size=1) as sim:
        alone = sim.drive(poses[[2, 0, 3, 1]], prims[[2, 0, 3, 1]])
    order = np.argsort([2, 0, 3, 1])
    np.testing.assert_array_equal(together.energy_consumed, alone.energy_consumed[order])
    np.testing.assert_array_equal(together.energy_recovered, alone.energy_recovered[order])
    np.testing.assert_array_equal(together.end_poses, alone.end_poses[order])
    assert (together.status == alone.status[order]).all()
    assert (together.energy_consumed > 0).all()
