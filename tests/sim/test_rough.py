"""Rough ground costs measurably more than its mean inclination predicts."""

import numpy as np

from joulepath.rover import default_spec
from joulepath.sim import Simulator
from joulepath.sim.analytic import plane_heightmap, ramp_energy
from joulepath.terrain.heightmap import HeightMap

SPEC = default_spec()


def bumpy(base: HeightMap, seed: int, n_bumps: int = 400, amp: float = 0.04) -> HeightMap:
    """``base`` plus seeded Gaussian bumps (σ 0.1–0.25 m, height ~N(0, amp)): a stand-in for the `met` family."""
    rng = np.random.default_rng(seed)
    ny, nx = base.shape
    X, Y = np.meshgrid(base.origin[0] + base.resolution * np.arange(nx),
                       base.origin[1] + base.resolution * np.arange(ny))
    z = base.z.copy()
    for cx, cy, s, h in zip(rng.uniform(X.min(), X.max(), n_bumps), rng.uniform(Y.min(), Y.max(), n_bumps),
                            rng.uniform(0.1, 0.25, n_bumps), rng.normal(0.0, amp, n_bumps), strict=True):
        z += h * np.exp(-((X - cx) ** 2 + (Y - cy) ** 2) / (2 * s * s))
    return HeightMap(z, base.resolution, base.origin)


def test_bumps_cost_more_than_the_mean_inclination():
    slope = np.deg2rad(5.0)
    plane = plane_heightmap(slope, half=3.0)
    rough = bumpy(plane, seed=7)
    heads = np.deg2rad([0.0, 60.0, 120.0, 180.0, 240.0, 300.0])
    poses = np.stack([-0.7 * np.cos(heads), -0.7 * np.sin(heads), heads], axis=1)
    prims = np.full(6, 4)
    with Simulator(plane) as sim:
        smooth = sim.drive(poses, prims)
    with Simulator(rough) as sim:
        bumpy_res = sim.drive(poses, prims)
    assert (smooth.status == "ok").all() and (bumpy_res.status == "ok").all()
    pitch = np.arctan(np.tan(slope) * np.cos(heads))
    predicted = ramp_energy(pitch, SPEC, 1.375).net
    # The smooth plane is what the inclination predicts ...
    np.testing.assert_allclose(smooth.energy_net, predicted, atol=0.03 * np.abs(predicted).max())
    # ... the bumps on it cost clearly more in total (climbing costs 1/0.83, descending recovers only 1/3.33).
    extra = bumpy_res.energy_net.sum() - predicted.sum()
    assert extra > 0.25 * np.abs(predicted).sum()
    assert (bumpy_res.energy_net > predicted).sum() >= 5


def test_met_costs_more_than_its_net_inclination_predicts():
    from joulepath.lattice import Lattice
    from joulepath.sim.terrain import fill_nans, height
    from joulepath.terrain.families import generate

    hm = generate("met", size=12.0, seed=1)
    rng = np.random.default_rng(11)
    n = 8
    poses = np.stack([rng.uniform(3, 9, n), rng.uniform(3, 9, n), rng.uniform(-np.pi, np.pi, n)], axis=1)
    prims = rng.integers(0, 9, n)
    with Simulator(hm) as sim:
        res = sim.drive(poses, prims)
    ok = res.status == "ok"
    assert ok.sum() >= 6
    # Ramp prediction from the net inclination: ground height difference between end and start over the arc.
    lat = Lattice()
    zf = fill_nans(hm.z)
    end = lat.end_poses(poses, prims)
    dz = height(hm, zf, end[:, 0], end[:, 1]) - height(hm, zf, poses[:, 0], poses[:, 1])
    predicted = ramp_energy(np.arctan(dz / lat.length), SPEC, lat.length).net
    assert res.energy_net[ok].sum() > 1.2 * predicted[ok].sum()
