"""Planner facts on analytic terrains and models (constant cost per metre; steady-state slope energy)."""

from __future__ import annotations

import time
from collections import deque

import numpy as np
import pytest
from planning_support import (
    ETA_R,
    LEGACY,
    MASS,
    ConstantModel,
    G,
    SlopeModel,
    StepCheck,
    grid_map,
    make_terrain,
    smooth_random_map,
)

from joulepath.errors import PlanningError
from joulepath.features.edges import EdgeBatch
from joulepath.lattice import StateGrid
from joulepath.planning import NoSafetyCheck, Planner
from joulepath.planning.planner import START_KEY

L = 1.375
CONSTANTS = {"G_up": 6.0, "G_down": 1.2, "beta": 10.0}
"""Paper-heuristic constants for the slope model with crr 0.05 (flat cost m·g·crr/η_f = 14.8 J/m)."""


def flat_planner(model, heuristic="beta", **kw):
    terrain = make_terrain(grid_map(12.0))
    consts = {"G_up": 1.0, "G_down": 1.0, "beta": getattr(model, "per_metre", 1.0)}
    return Planner(model, terrain, heuristic=heuristic, heuristic_constants=consts, safety=NoSafetyCheck(),
                   **{**LEGACY, **kw})


@pytest.mark.parametrize("k", [1, 3, 6])
@pytest.mark.parametrize("heuristic", ["zero", "beta", "paper"])
def test_straight_goal_costs_exactly_k_edges(k, heuristic):
    # k edges of 1.375 m at 10 J/m: optimum 13.75·k J. k−1 edges reach at most (k−1)·1.375 m < k·1.375 − 0.5 m.
    planner = flat_planner(ConstantModel(10.0), heuristic)
    res = planner.plan([1.0, 6.0, 0.0], [1.0 + k * L, 6.0])
    assert res.found and res.reason == "found"
    assert len(res.primitives) == k
    assert res.predicted_energy == pytest.approx(13.75 * k, abs=1e-9)
    assert res.search_cost == pytest.approx(res.predicted_energy, abs=1e-9)
    assert np.hypot(*(res.poses[-1, :2] - [1.0 + k * L, 6.0])) <= 0.5
    assert res.poses.shape == (k + 1, 3) and res.energy_consumed.shape == (k,)


def test_start_inside_goal_disc_is_an_empty_path():
    res = flat_planner(ConstantModel()).plan([5.0, 5.0, 0.0], [5.2, 5.1])
    assert res.found and res.primitives.size == 0 and res.predicted_energy == 0.0 and res.nodes_expanded == 0


def _admissible_beta(hm, crr):
    # Cost of any edge ≥ m·g·(crr − max grade)·L/η_f ≥ β·(decrease of the distance to the goal): admissible and
    # consistent when β uses the map's steepest grade (5 % margin for bilinear interpolation).
    gy, gx = np.gradient(hm.z, hm.resolution)
    grade = 1.05 * float(np.max(np.hypot(gx, gy)))
    assert grade < crr
    return MASS * G * (crr - grade) / 0.83


def test_astar_and_dijkstra_equal_costs_with_admissible_heuristic():
    hm = smooth_random_map(seed=3, size=8.0)
    terrain = make_terrain(hm)
    model = SlopeModel(hm, crr=0.5)
    beta = _admissible_beta(hm, 0.5)
    start, goal = [1.5, 1.5, 0.3], [6.5, 5.0]
    runs = {}
    for h in ("zero", "beta"):
        p = Planner(model, terrain, heuristic=h, heuristic_constants={"G_up": 0, "G_down": 0, "beta": beta},
                    safety=NoSafetyCheck(), max_nodes=200_000, weight=1.0, clamp=False, mode="lattice")
        runs[h] = p.plan(start, goal)
    a, d = runs["beta"], runs["zero"]
    assert a.found and d.found
    assert a.predicted_energy == pytest.approx(d.predicted_energy, rel=1e-9)
    assert a.nodes_expanded < d.nodes_expanded
    # Consistent heuristics and non-negative costs never re-open a closed state (docs/planning.md, claim 1).
    assert a.reopened == 0 and d.reopened == 0


def _reference_optimum(planner: Planner, start, goal, tol):
    """Label-correcting shortest path (SPFA / queue-based Bellman–Ford) over the planner's own lattice graph.

    Independent of the A* core: goal states are terminal (a plan ends at its first goal state), costs may be
    negative, and the graph has no negative cycle (the slope model's loops cost ≥ m·g·crr·ΣL/η_r > 0).
    """
    start = np.asarray(start, float)
    dist = {START_KEY: 0.0}
    pose = {START_KEY: start}
    queue, queued = deque([START_KEY]), {START_KEY}
    best_goal = np.inf
    while queue:
        k = queue.popleft()
        queued.discard(k)
        p = pose[k]
        if np.hypot(p[0] - goal[0], p[1] - goal[1]) <= tol:
            best_goal = min(best_goal, dist[k])
            continue
        succ = planner.expand(p, k)
        for j, kj in enumerate(succ.keys):
            gj = dist[k] + succ.costs[j]
            if gj < dist.get(kj, np.inf) - 1e-12:
                dist[kj] = gj
                pose[kj] = succ.poses[j]
                if kj not in queued:
                    queue.append(kj)
                    queued.add(kj)
    return best_goal


def test_negative_costs_admissible_heuristic_with_reopening_is_optimal():
    # A 15 % planar slope falling towards +x with crr 0.02: downhill edges have negative net energy.
    grade = 0.15
    hm = grid_map(7.0, fn=lambda x, y: -grade * x)
    terrain = make_terrain(hm)
    model = SlopeModel(hm, crr=0.02)
    goal = np.array([5.5, 3.0])
    tol = 0.5
    z_low = float(-grade * (goal[0] + tol))  # lowest height in the goal disc

    def gravity_bound(poses, g, t):
        # Σnet ≥ ΣW/η_r ≥ m·g·(z_end − z_node)/η_r: admissible (not consistent); 0 on goal states.
        h = MASS * G * (z_low - (-grade * poses[:, 0])) / ETA_R
        inside = np.hypot(poses[:, 0] - g[0], poses[:, 1] - g[1]) <= t
        return np.where(inside, 0.0, h)

    gravity_bound.name = "gravity"
    grid = StateGrid(cell=0.25, heading_bins=16)
    planner = Planner(model, terrain, heuristic=gravity_bound, grid=grid, safety=NoSafetyCheck(),
                      max_reopen=None, max_nodes=100_000, weight=1.0, clamp=False, mode="lattice")
    start = [1.0, 3.5, np.pi / 2]
    res = planner.plan(start, goal)
    assert res.found
    assert np.min(res.energy_net) < 0  # the chosen path really uses negative edges
    ref_planner = Planner(model, terrain, heuristic="zero", grid=grid, safety=NoSafetyCheck(), weight=1.0, clamp=False,
                          mode="lattice")
    ref = _reference_optimum(ref_planner, start, goal, tol)
    assert res.predicted_energy == pytest.approx(ref, abs=1e-6)


def test_negative_cycles_terminate_within_reopen_limit():
    # Every edge recovers 5 J/m: every loop is a negative cycle. The re-open limit bounds each state's expansions.
    planner = flat_planner(ConstantModel(-5.0), "zero", max_reopen=2, max_nodes=5_000)
    t0 = time.perf_counter()
    res = planner.plan([2.0, 6.0, 0.0], [10.0, 6.0])
    assert time.perf_counter() - t0 < 20
    assert res.reason in ("found", "budget_exhausted")
    assert res.nodes_expanded <= 5_000
    assert res.stats["max_expansions_per_state"] <= 1 + 2


def _walled_terrain():
    # A 1 m high circular wall (inner radius 1.5 m, 0.4 m thick) around the goal at the map centre.
    def fn(x, y):
        r = np.hypot(x - 4.0, y - 4.0)
        return np.where((r > 1.5) & (r < 1.9), 1.0, 0.0)

    hm = grid_map(8.0, fn=fn)
    return hm, make_terrain(hm)


def test_walled_off_goal_is_no_path_quickly():
    hm, terrain = _walled_terrain()
    grid = StateGrid(cell=0.25, heading_bins=16)
    planner = Planner(ConstantModel(10.0), terrain, heuristic="zero", grid=grid, safety=StepCheck(hm), **LEGACY)
    t0 = time.perf_counter()
    res = planner.plan([0.8, 0.8, 0.0], [4.0, 4.0])
    elapsed = time.perf_counter() - t0
    assert not res.found and res.reason == "no_path"
    assert res.poses.shape == (0, 3) and np.isnan(res.predicted_energy)
    assert res.stats["pruned_unsafe"] > 0
    # Exhausting the reachable graph: each state expanded once (non-negative costs), at most the grid's states.
    assert res.stats["max_expansions_per_state"] == 1
    assert res.nodes_expanded <= 33 * 33 * 16
    # "Quickly": bounded by the graph, ~2 s here alone; generous because the test machine's 2 cores are shared.
    assert elapsed < 60.0


def test_budget_exhaustion_is_a_result():
    planner = flat_planner(ConstantModel(10.0), "zero", max_nodes=10)
    res = planner.plan([1.0, 1.0, 0.0], [10.0, 10.0])
    assert not res.found and res.reason == "budget_exhausted" and res.nodes_expanded == 10


@pytest.mark.parametrize(
    ("start", "goal", "match"),
    [
        ([-1.0, 5.0, 0.0], [6.0, 6.0], "start .* off the map"),
        ([5.0, 5.0, 0.0], [6.0, 12.5], "goal .* off the map"),
        ([0.1, 0.1, np.pi + 0.7], [6.0, 6.0], "start .* untraversable"),
    ],
)
def test_bad_start_or_goal_raises_planning_error(start, goal, match):
    with pytest.raises(PlanningError, match=match):
        flat_planner(ConstantModel()).plan(start, goal)


def test_untraversable_start_and_goal_on_pillars():
    # 0.5 m pillars 0.6 m wide: every edge from/through them crosses a 0.5 m step.
    def fn(x, y):
        a = (np.abs(x - 3.0) < 0.3) & (np.abs(y - 3.0) < 0.3)
        b = (np.abs(x - 9.0) < 0.3) & (np.abs(y - 9.0) < 0.3)
        return np.where(a | b, 0.5, 0.0)

    hm = grid_map(12.0, fn=fn)
    planner = Planner(ConstantModel(), make_terrain(hm), heuristic="zero", safety=StepCheck(hm), **LEGACY)
    with pytest.raises(PlanningError, match="start .* untraversable"):
        planner.plan([3.0, 3.0, 0.0], [6.0, 6.0])
    with pytest.raises(PlanningError, match="goal .* untraversable"):
        planner.plan([6.0, 6.0, 0.0], [9.0, 9.0])


def _chain_errors(res, lattice):
    ends = lattice.end_poses(res.poses[:-1], res.primitives)
    dpos = np.hypot(*(ends[:, :2] - res.poses[1:, :2]).T)
    dyaw = np.abs(np.angle(np.exp(1j * (ends[:, 2] - res.poses[1:, 2]))))
    return dpos, dyaw


def test_lattice_path_edges_end_within_half_a_cell_of_the_next_pose():
    hm = smooth_random_map(seed=5)
    planner = Planner(SlopeModel(hm, 0.05), make_terrain(hm), heuristic="paper", heuristic_constants=CONSTANTS,
                      safety=NoSafetyCheck(), weight=1.0, clamp=False, mode="lattice")
    res = planner.plan([1.0, 1.0, 0.0], [9.0, 10.0])
    assert res.found
    dpos, dyaw = _chain_errors(res, planner.lattice)
    assert np.all(dpos <= planner.grid.cell * np.sqrt(0.5) + 1e-12)
    assert np.all(dyaw <= np.pi / planner.grid.heading_bins + 1e-12)
    # Per-edge energies are the model's prediction from each edge's own start pose.
    pred = planner.model.predict(EdgeBatch(res.poses[:-1], res.primitives, planner.terrain))
    np.testing.assert_allclose(res.energy_net, pred.net, atol=1e-9)
    assert res.search_cost == pytest.approx(res.predicted_energy, abs=1e-9)


def test_hybrid_mode_path_is_an_exact_chain_of_arcs():
    hm = smooth_random_map(seed=5)
    planner = Planner(SlopeModel(hm, 0.05), make_terrain(hm), heuristic="paper", heuristic_constants=CONSTANTS,
                      safety=NoSafetyCheck(), weight=1.0, clamp=False, mode="hybrid")
    res = planner.plan([1.0, 1.0, 0.0], [9.0, 10.0])
    assert res.found
    dpos, dyaw = _chain_errors(res, planner.lattice)
    assert np.all(dpos < 1e-9) and np.all(dyaw < 1e-9)


def test_one_model_call_per_expanded_state_and_batched_equals_unbatched():
    model_b, model_u = ConstantModel(10.0), ConstantModel(10.0)
    rb = flat_planner(model_b, "beta").plan([1.0, 2.0, 0.0], [9.0, 8.0])
    ru = flat_planner(model_u, "beta", batched=False).plan([1.0, 2.0, 0.0], [9.0, 8.0])
    np.testing.assert_array_equal(rb.primitives, ru.primitives)
    assert rb.nodes_expanded == ru.nodes_expanded
    # Batched: one predict per distinct expanded pose (the start's validation call is cached and reused; the
    # path's energies come from that per-pose cache); unbatched: one per evaluated edge.
    assert model_b.calls == rb.stats["model_calls"] <= rb.nodes_expanded
    assert model_u.calls == ru.stats["edges_evaluated"] == rb.stats["edges_evaluated"]


def _golden_planner(mode: str) -> Planner:
    hm = smooth_random_map(seed=7)
    return Planner(SlopeModel(hm, 0.05), make_terrain(hm), heuristic="paper", heuristic_constants=CONSTANTS,
                   safety=StepCheck(hm), mode=mode, weight=1.0, clamp=False)


def test_golden_expansion_count_and_path_lattice_mode():
    # Golden values recorded from this implementation (joulepath.planning, lattice mode, LATTICE_GRID, tie-break
    # on smaller H then insertion order) on 2026-12-15; they change only when the search order or discretisation
    # is changed on purpose. Map: smooth_random_map(seed=7); slope model crr 0.05; paper heuristic with G_up 6,
    # G_down 1.2, beta 10; plain A*, raw costs. Lattice mode's graph is fixed, so these are pinned exactly.
    res = _golden_planner("lattice").plan([1.0, 1.0, np.pi / 4], [10.0, 9.0])
    assert res.found
    assert res.nodes_expanded == GOLDEN_EXPANDED
    assert res.primitives.tolist() == GOLDEN_PRIMITIVES
    assert res.predicted_energy == pytest.approx(GOLDEN_ENERGY, abs=1e-6)


GOLDEN_EXPANDED = 1557
GOLDEN_PRIMITIVES = [4, 6, 1, 5, 4, 4, 4, 3, 4]
GOLDEN_ENERGY = 179.05942005456228


def test_golden_hybrid_mode_within_tolerance():
    # Hybrid mode's graph depends on which pose first reaches a cell, so only tolerances are pinned: recorded
    # 904 expansions / 180.96 J (cell-keyed cost cache, 2026-12-13) and 1005 / 180.03 J (per-pose cache).
    res = _golden_planner("hybrid").plan([1.0, 1.0, np.pi / 4], [10.0, 9.0])
    assert res.found
    assert 700 <= res.nodes_expanded <= 1300
    assert res.predicted_energy == pytest.approx(180.5, abs=3.0)
    assert len(res.primitives) == 9


def test_height_query_matches_heightmap_height():
    hm = smooth_random_map(seed=2)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 12, 200), rng.uniform(0, 12, 200)
    from joulepath.planning.terrain_query import height_at

    np.testing.assert_allclose(height_at(hm, x, y), hm.height(x, y), atol=1e-12)
    assert np.isnan(height_at(hm, np.array([-0.1]), np.array([5.0])))[0]


def test_validate_does_not_reuse_another_starts_edges():
    # Regression: the start's cached edges must belong to the start being validated.
    def fn(x, y):
        return np.where((np.abs(x - 3.0) < 0.3) & (np.abs(y - 3.0) < 0.3), 0.5, 0.0)

    hm = grid_map(12.0, fn=fn)
    planner = Planner(ConstantModel(), make_terrain(hm), heuristic="zero", safety=StepCheck(hm), **LEGACY)
    planner.validate(np.array([6.0, 6.0, 0.0]), np.array([9.0, 9.0]))  # fine
    with pytest.raises(PlanningError, match="start .* untraversable"):
        planner.validate(np.array([3.0, 3.0, 0.0]), np.array([9.0, 9.0]))
