"""Driving a whole chain continuously agrees with per-edge drives where the curvature does not change."""

import numpy as np

from joulepath.lattice import Lattice


def test_chain_on_flat_ground(flat_sim):
    lat = Lattice()
    prims = np.array([4, 4, 6, 6])
    poses = [np.array([-2.5, 0.0, 0.0])]
    for p in prims[:-1]:
        poses.append(lat.end_poses(poses[-1][None], np.array([p]))[0])
    poses = np.array(poses)
    chain = flat_sim.drive_path(poses, prims)
    single = flat_sim.drive(poses, prims)
    assert (chain.status == "ok").all() and (single.status == "ok").all()
    # Edges that continue the previous curvature cost what a fresh drive costs (within 3 %) ...
    np.testing.assert_allclose(chain.energy_net[[0, 1, 3]], single.energy_net[[0, 1, 3]], rtol=0.03)
    # ... a curvature change pays for its transient (steering swing, set-point step).
    assert chain.energy_net[2] > single.energy_net[2] + 1.0
    # Edge j+1 is metered from where edge j ended; the chain stays on the lattice path.
    np.testing.assert_allclose(chain.start_poses[1:, :2], chain.end_poses[:-1, :2], atol=0.01)
    assert np.linalg.norm(chain.end_poses[:, :2] - lat.end_poses(poses, prims)[:, :2], axis=1).max() < 0.1
