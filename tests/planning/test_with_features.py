"""The planner with the real features stage: the default safety check and a RampModel reading features."""

from __future__ import annotations

import time

import numpy as np
import pytest
from planning_support import LEGACY, grid_map

from joulepath.lattice import StateGrid
from joulepath.models.ramp import Heuristic, RampCoefficients, RampModel
from joulepath.planning import Planner
from joulepath.rover import default_spec
from joulepath.terrain import Terrain, sample_cloud

COARSE = StateGrid(cell=0.5, heading_bins=16)


def ramp_model() -> RampModel:
    m = RampModel(spec=default_spec())
    m.coef_ = RampCoefficients(a_g=245.25, a_rr=4.905, a_k=0.5, s=2.0)
    m.heuristic_ = Heuristic(G_up=6.13, G_down=1.18, beta=1.90)
    return m


def ring_terrain(gap: bool) -> Terrain:
    # A 0.5 m high ring wall (radius 1.7–2.1 m) around (4, 4) on flat ground; optionally a 2 m gap facing −x.
    def fn(x, y):
        r = np.hypot(x - 4.0, y - 4.0)
        wall = (r > 1.7) & (r < 2.1)
        if gap:
            wall &= ~((x < 4.0) & (np.abs(y - 4.0) < 1.0))
        return np.where(wall, 0.5, 0.0)

    hm = grid_map(8.0, res=0.0625, fn=fn)
    return Terrain(sample_cloud(hm, density=256.0, seed=0), hm, "ring")


def test_feature_safety_check_walls_off_the_goal():
    planner = Planner(ramp_model(), ring_terrain(gap=False), heuristic="zero", grid=COARSE, **LEGACY)
    t0 = time.perf_counter()
    res = planner.plan([1.2, 1.2, 0.0], [4.0, 4.0])
    assert res.reason == "no_path"
    assert res.stats["pruned_unsafe"] > 0
    assert time.perf_counter() - t0 < 60


def test_path_goes_through_the_gap_and_every_edge_is_traversable():
    terrain = ring_terrain(gap=True)
    planner = Planner(ramp_model(), terrain, heuristic="paper", heuristic_constants=ramp_model(), grid=COARSE,
                      **LEGACY)
    res = planner.plan([1.0, 4.0, 0.0], [4.0, 4.0])
    assert res.found
    from joulepath.features.edges import EdgeBatch

    feats = EdgeBatch(res.poses[:-1], res.primitives, terrain).features
    assert feats.traversable.all()
    # On flat ground the ramp model's cost is rolling resistance + copper loss: a few J/m, all edges positive.
    per_m = res.energy_net / 1.375
    assert np.all(per_m > 0) and np.all(per_m < 20)


@pytest.mark.slow
def test_dynsim_plans_with_the_simulator_model():
    from joulepath.models import SimulatorModel
    from joulepath.planning.verify import verify_plan

    hm = grid_map(8.0, res=0.0625)
    terrain = Terrain(sample_cloud(hm, density=256.0, seed=0), hm, "flat")
    model = SimulatorModel(spec=default_spec())
    planner = Planner(model, terrain, heuristic="beta", heuristic_constants={"G_up": 0, "G_down": 0, "beta": 3.0},
                      **LEGACY)
    res = planner.plan([2.0, 4.0, 0.0], [2.0 + 2 * 1.375, 4.0])
    assert res.found and len(res.primitives) == 2
    ver = verify_plan(res, terrain, model.simulator(hm))
    # DynSim's prediction is the per-edge simulation itself: zero error.
    np.testing.assert_allclose(ver.energy_net, res.energy_net, rtol=1e-9, atol=1e-9)
