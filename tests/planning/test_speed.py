"""Search speed-ups that must not change what a plan means: the raster features path with exact re-prediction,
the cross-query edge-cost cache (never served for another pose) and the "costgrid" heuristic's certificate."""

from __future__ import annotations

import numpy as np
import pytest
from planning_support import ConstantModel, grid_map, make_terrain, smooth_random_map
from test_bound_search import NoisyModel, _bellman_ford

from joulepath.features.edges import EdgeBatch
from joulepath.lattice import StateGrid
from joulepath.models.base import EnergyPrediction
from joulepath.planning import NoSafetyCheck, Planner
from joulepath.planning.planner import RASTER_MIN_DENSITY, START_KEY, cloud_density
from joulepath.terrain import Terrain


class RoughnessModel:
    """Net energy from the features: 6 J/m plus 40 J per metre of mean |grid| height (reads the 32×8 grids)."""

    name = "roughness"

    def predict(self, edges: EdgeBatch) -> EnergyPrediction:
        g = np.asarray(edges.grids, dtype=np.float64)
        net = edges.lattice.length * (6.0 + 40.0 * np.abs(g).mean(axis=(1, 2)))
        return EnergyPrediction(net, np.zeros_like(net))


def test_feature_path_follows_cloud_density():
    hm = smooth_random_map(seed=4, size=8.0)
    sparse = make_terrain(hm)  # one point per 0.125 m cell: 64 pts/m²
    dense = Terrain.from_heightmap(hm, density=256.0, seed=0)
    assert cloud_density(sparse) == pytest.approx(64.0, rel=0.05) and cloud_density(sparse) < RASTER_MIN_DENSITY
    assert cloud_density(dense) == pytest.approx(256.0, rel=0.05) and cloud_density(dense) >= RASTER_MIN_DENSITY
    assert Planner(ConstantModel(), sparse).feature_path == "exact"
    assert Planner(ConstantModel(), dense).feature_path == "raster"
    assert Planner(ConstantModel(), dense, feature_path="exact").feature_path == "exact"


def test_raster_search_reports_the_exact_paths_predicted_energy():
    # The search ranks edges on raster features; the plan's per-edge energies are the model's on the exact path.
    hm = smooth_random_map(seed=5, size=8.0, amp=0.3)
    terrain = Terrain.from_heightmap(hm, density=256.0, seed=0)
    planner = Planner(RoughnessModel(), terrain)
    res = planner.plan([1.5, 1.5, 0.7], [6.5, 6.0])
    assert res.found and res.stats["feature_path"] == "raster" and res.primitives.size >= 3
    exact = RoughnessModel().predict(EdgeBatch(res.poses[:-1], res.primitives, terrain, feature_path="exact"))
    np.testing.assert_allclose(res.energy_consumed, exact.energy_consumed, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.energy_recovered, exact.energy_recovered, rtol=0, atol=1e-9)
    raster = RoughnessModel().predict(EdgeBatch(res.poses[:-1], res.primitives, terrain, feature_path="raster"))
    assert res.stats["search_energy_j"] == pytest.approx(float(np.sum(raster.energy_consumed)), abs=1e-6)
    # the two paths' features agree to a few joules per edge on a cloud of training density
    assert abs(res.predicted_energy - res.stats["search_energy_j"]) <= 3.0 * res.primitives.size
    assert res.stats["path_edges_unsafe_exact"] >= 0


@pytest.mark.parametrize("mode", ["lattice", "hybrid"])
def test_cross_query_cache_never_serves_a_cost_for_another_pose(mode):
    # A pose-dependent model; a planner reused for a second query (other start, other goal) must give exactly the
    # plan of a fresh planner, and every cached cost must equal a fresh prediction from the pose it is stored for.
    hm = smooth_random_map(seed=3, size=10.0)
    terrain = make_terrain(hm)
    grid = StateGrid(cell=0.5, heading_bins=16) if mode == "lattice" else None
    kw = dict(safety=NoSafetyCheck(), mode=mode, grid=grid, weight=2.0, max_nodes=400)
    reused = Planner(NoisyModel(hm), terrain, **kw)
    reused.plan([2.0, 2.0, 0.4], [8.0, 7.5])
    # the same start with another goal (hybrid mode's exact poses recur), then another start
    for i, (start, goal) in enumerate((([2.0, 2.0, 0.4], [7.8, 2.5]), ([2.3, 7.6, -0.5], [7.8, 2.5]))):
        second = reused.plan(start, goal)
        fresh = Planner(NoisyModel(hm), terrain, **kw).plan(start, goal)
        if i == 0:
            assert second.stats["cache_hits"] > fresh.stats["cache_hits"]
        assert second.nodes_expanded == fresh.nodes_expanded and second.reason == fresh.reason
        np.testing.assert_array_equal(second.primitives, fresh.primitives)
        np.testing.assert_allclose(second.poses, fresh.poses, atol=0)
        np.testing.assert_allclose(second.energy_net, fresh.energy_net, atol=1e-12)
    probe = NoisyModel(hm)
    for ckey, (ec, er, valid) in reused._cache.items():
        if ckey == START_KEY:
            continue
        pose = reused.grid.center(np.array([ckey]))[0] if mode == "lattice" else np.array(ckey[1])
        idx = np.flatnonzero(valid)
        if idx.size:
            p = probe.predict(EdgeBatch(np.repeat(pose[None], idx.size, 0), idx, terrain))
            np.testing.assert_allclose((ec - er)[idx], p.energy_consumed - p.energy_recovered, atol=1e-9)


def test_cache_is_dropped_when_the_model_changes():
    hm = grid_map(10.0)
    planner = Planner(ConstantModel(10.0), make_terrain(hm), safety=NoSafetyCheck())
    a = planner.plan([2.0, 2.0, 0.0], [8.0, 6.0])
    planner.model = ConstantModel(20.0)
    b = planner.plan([2.0, 2.0, 0.0], [8.0, 6.0])
    assert b.predicted_energy == pytest.approx(2.0 * a.predicted_energy)


def test_costgrid_on_flat_ground_is_the_cost_per_metre_times_the_grid_distance():
    # Constant 10 J/m on flat ground: every inner cell costs 10 J/m of reduced cost; H grows by ≈ 10 J per metre towards
    # the start, between 1 and 1.09 × (8-connected paths) the straight-line value, and is 0 on goal states.
    planner = Planner(ConstantModel(10.0), make_terrain(grid_map(12.0)), safety=NoSafetyCheck(), heuristic="costgrid")
    start, goal = np.array([1.5, 2.0, 0.0]), np.array([9.0, 8.0])
    heur = planner.cost_grid(start, goal)
    np.testing.assert_allclose(heur.cost[1:-1, 1:-1], 10.0)  # the map's border cells: every edge leaves the map,
    np.testing.assert_allclose(heur.cost[0], 20.0)  # so they cost twice the dearest cell
    h = heur.prepare(goal, 0.5)
    d = np.hypot(9.0 - 2.0, 8.0 - 3.0) - 0.5
    val = float(h(np.array([[2.0, 3.0, 0.0]]))[0])
    assert 10.0 * (d - 0.6) <= val <= 1.09 * 10.0 * (d + 0.6)
    assert float(h(np.array([[9.2, 8.1, 1.0]]))[0]) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("seed", [0, 1])
def test_costgrid_search_keeps_a_valid_certificate(seed):
    # "costgrid" is not admissible; the reported gap and ε come from the admissible bound and must still hold
    # against Bellman–Ford's optimum over the same graph (the instance of test_bound_search).
    hm = smooth_random_map(seed=seed + 10, size=7.0, amp=0.8)
    terrain = make_terrain(hm)
    grid = StateGrid(cell=0.5, heading_bins=8)
    start, goal = np.array([1.2, 1.2, 0.6]), np.array([5.6, 5.4])
    ref = Planner(NoisyModel(hm), terrain, safety=NoSafetyCheck(), grid=grid)
    ref.validate(start, goal)
    opt = _bellman_ford(ref, start, goal, ref.tolerance)
    res = Planner(NoisyModel(hm), terrain, safety=NoSafetyCheck(), grid=grid, heuristic="costgrid", weight=1.0,
                  max_nodes=200_000).plan(start, goal)
    assert res.found and res.heuristic == "costgrid" and res.stats["heuristic_edges"] > 0
    assert res.search_cost - res.gap_j <= opt + 1e-6 <= res.search_cost + 1e-6
    lb = ref.lower_bound
    delta = float(lb.potential(start.reshape(1, 3))[0]) - lb.potential_factor * lb.bound.weight * lb.goal_height(
        goal, ref.tolerance)
    assert res.search_cost + delta <= res.suboptimality_bound * (opt + delta) + 1e-6


def test_golden_raster_search_lattice_mode():
    # Golden values of the default search on the raster path (recorded 2026-12-15, lattice mode, default bound
    # heuristic — re-recorded for its descent-aware form: 24 expansions instead of 244, search cost 126.2 J
    # instead of 132.0 J — ε = 12, FeatureSafetyCheck): smooth_random_map(seed=7) sampled at 256 pts/m² (seed 0),
    # RoughnessModel. Pinned exactly (the lattice graph is fixed); they change only when the raster features, the
    # search order or the discretisation change on purpose. The exact path finds the same path here.
    hm = smooth_random_map(seed=7)
    terrain = Terrain.from_heightmap(hm, density=256.0, seed=0)
    # one node per search step (batch_nodes=1): the expansion count is that of the unbatched search order
    res = Planner(RoughnessModel(), terrain, batch_nodes=1).plan([1.0, 1.0, np.pi / 4], [10.0, 9.0])
    assert res.found and res.stats["feature_path"] == "raster"
    assert res.nodes_expanded == 24
    assert res.primitives.tolist() == [4, 4, 4, 4, 3, 6, 1, 7, 1]
    assert res.search_cost == pytest.approx(126.15934574871156, abs=1e-6)  # raster costs, clamped to the bound
    assert res.predicted_energy == pytest.approx(90.25511906825062, abs=1e-6)  # the model's, exact features
