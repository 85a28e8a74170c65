"""The default search's guarantee: consistent bound heuristic, certified ε and gap, per-pose cost cache."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from planning_support import ConstantModel, SlopeModel, grid_map, make_terrain, smooth_random_map

from joulepath.lattice import Lattice, StateGrid
from joulepath.models.base import EnergyPrediction
from joulepath.planning import BoundHeuristic, NoSafetyCheck, Planner
from joulepath.planning.planner import START_KEY
from joulepath.rover import default_spec

SPEC = default_spec()
LAT = Lattice()
MAPS = {s: smooth_random_map(seed=s, size=10.0, amp=0.6) for s in range(4)}


class NoisyModel:
    """Net energy that depends on the exact start pose (smooth noise, negative downhill and sometimes anywhere)."""

    name = "noisy"

    def __init__(self, hm, seed: int = 0):
        self.inner = SlopeModel(hm, crr=0.02)
        self.k = np.random.default_rng(seed).normal(size=3)
        self.calls: list[np.ndarray] = []

    def predict(self, edges):
        self.calls.append(edges.poses.copy())
        base = self.inner.predict(edges)
        p = edges.poses
        wobble = 8.0 * np.sin(self.k[0] * 3 * p[:, 0] + self.k[1] * 3 * p[:, 1] + self.k[2] * p[:, 2])
        net = base.energy_consumed - base.energy_recovered + wobble - 4.0
        return EnergyPrediction(np.maximum(net, 0.0), np.maximum(-net, 0.0))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 3), st.floats(2.0, 8.0), st.floats(2.0, 8.0), st.floats(-np.pi, np.pi), st.integers(0, 8),
       st.floats(1.0, 9.0), st.floats(1.0, 9.0), st.floats(-60.0, 60.0), st.sampled_from(["lattice", "hybrid"]))
def test_bound_heuristic_is_consistent_for_clamped_costs(seed, x, y, yaw, prim, gx, gy, raw_cost, mode):
    # h(u) ≤ c(u, v) + h(v) for any edge whose cost is clamped to the bound, on random terrains and goals.
    hm = MAPS[seed]
    planner = Planner(ConstantModel(), make_terrain(hm), safety=NoSafetyCheck(), mode=mode, weight=1.0)
    h = planner.lower_bound.prepare(np.array([gx, gy]), planner.tolerance)
    u = np.array([[x, y, yaw]])
    end = LAT.end_poses(u, np.array([prim]))
    v = planner.grid.center(planner.grid.key(end)) if mode == "lattice" else end
    from joulepath.rover.bounds import wheel_height

    z = wheel_height(hm, np.vstack([u, v]), SPEC)
    cost = max(raw_cost, float(planner.energy_bound.net(z[1] - z[0], LAT.length)))
    assert h(u)[0] <= cost + h(v)[0] + 1e-9


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 3), st.floats(1.0, 9.0), st.floats(1.0, 9.0), st.floats(0.0, 1.0), st.floats(0, 2 * np.pi),
       st.floats(-np.pi, np.pi))
def test_bound_heuristic_is_non_positive_on_every_goal_state(seed, gx, gy, r, phi, yaw):
    hm = MAPS[seed]
    heur = BoundHeuristic.for_rover(hm, SPEC)
    tol = 0.5
    pose = np.array([[gx + tol * r * np.cos(phi), gy + tol * r * np.sin(phi), yaw]])
    assert heur(pose, np.array([gx, gy]), tol)[0] <= 1e-9


def _bellman_ford(planner: Planner, start, goal, tol):
    """Least cost to any goal state over the planner's own (clamped) lattice graph, by queue-based Bellman–Ford.

    Independent of the A* core; goal states are not terminal here (a path may pass a goal state on its way to a
    cheaper one), costs may be negative; the clamped graph has no negative cycle (reduced costs ≥ a·D − slack > 0).
    """
    dist = {START_KEY: 0.0}
    pose = {START_KEY: np.asarray(start, float)}
    queue, queued = deque([START_KEY]), {START_KEY}
    while queue:
        k = queue.popleft()
        queued.discard(k)
        succ = planner.expand(pose[k], k)
        for j, kj in enumerate(succ.keys):
            gj = dist[k] + succ.costs[j]
            if gj < dist.get(kj, np.inf) - 1e-12:
                dist[kj], pose[kj] = gj, succ.poses[j]
                if kj not in queued:
                    queue.append(kj)
                    queued.add(kj)
    goals = [d for k, d in dist.items() if np.hypot(pose[k][0] - goal[0], pose[k][1] - goal[1]) <= tol]
    return min(goals)


@pytest.mark.parametrize("seed", [0, 1])
def test_default_search_is_within_its_reported_epsilon_and_gap_of_the_bellman_ford_optimum(seed):
    # A small finite lattice (7 m map, coarse grid) with negative (downhill) costs; the optimum comes from
    # Bellman–Ford over the very same graph. weight 1 must be exact; the default weighted search within ε and gap.
    hm = smooth_random_map(seed=seed + 10, size=7.0, amp=0.8)
    terrain = make_terrain(hm)
    grid = StateGrid(cell=0.5, heading_bins=8)
    start, goal = np.array([1.2, 1.2, 0.6]), np.array([5.6, 5.4])
    ref_planner = Planner(NoisyModel(hm), terrain, safety=NoSafetyCheck(), grid=grid, max_nodes=200_000)
    ref_planner.validate(start, goal)
    opt = _bellman_ford(ref_planner, start, goal, ref_planner.tolerance)
    exact = Planner(NoisyModel(hm), terrain, safety=NoSafetyCheck(), grid=grid, weight=1.0, max_reopen=None,
                    max_nodes=200_000).plan(start, goal)
    assert exact.found and exact.search_cost == pytest.approx(opt, abs=1e-6)
    assert exact.gap_j == pytest.approx(0.0, abs=1e-6)
    res = Planner(NoisyModel(hm), terrain, safety=NoSafetyCheck(), grid=grid, max_nodes=200_000).plan(start, goal)
    assert res.found and res.suboptimality_bound >= 1.0 and res.gap_j >= 0.0
    assert res.search_cost - res.gap_j <= opt + 1e-6 <= res.search_cost + 2e-6
    # ε on the reduced cost: C + Δ ≤ ε·(C* + Δ), Δ = φ(start) − least φ over goal states
    lb = ref_planner.lower_bound
    delta = float(lb.potential(start.reshape(1, 3))[0]) - lb.potential_factor * lb.bound.weight * lb.goal_height(
        goal, ref_planner.tolerance)
    assert opt + delta > 0
    assert res.search_cost + delta <= res.suboptimality_bound * (opt + delta) + 1e-6
    assert any(e < 0 for e in exact.energy_net)  # the instance really has negative edges
    # anytime: passes at ε = 12, 9.8, …, 1 on the shared edge cache end on the optimum, proven (gap 0)
    anytime = Planner(NoisyModel(hm), terrain, safety=NoSafetyCheck(), grid=grid, max_nodes=200_000, max_reopen=None,
                      anytime_s=600.0).plan(start, goal)
    assert anytime.search_cost == pytest.approx(opt, abs=1e-6) and anytime.gap_j == pytest.approx(0.0, abs=1e-6)
    passes = anytime.stats["anytime_passes"]
    weights = [p["weight"] for p in passes]
    assert weights[0] == 12.0 and weights == sorted(weights, reverse=True) and len(set(weights)) == len(weights)


def test_hybrid_cache_never_serves_a_cost_for_another_pose():
    # Two poses in one closed-set cell get their own predictions; every cache entry equals a fresh prediction
    # from the pose it is stored under.
    hm = smooth_random_map(seed=3, size=10.0)
    model = NoisyModel(hm)
    planner = Planner(model, make_terrain(hm), safety=NoSafetyCheck(), mode="hybrid", weight=1.0, max_nodes=300)
    res = planner.plan([2.0, 2.0, 0.4], [8.0, 7.5])
    assert res.nodes_expanded > 10
    a, b = np.array([5.0, 5.0, 0.1]), np.array([5.08, 4.95, 0.12])  # same 0.25 m cell and heading bin
    key = tuple(planner.grid.key(a.reshape(1, 3))[0])
    assert key == tuple(planner.grid.key(b.reshape(1, 3))[0])
    ea, eb = planner.edge_energies(a, key), planner.edge_energies(b, key)
    assert not np.allclose(ea[0] - ea[1], eb[0] - eb[1])
    fresh = Planner(NoisyModel(hm), make_terrain(hm), safety=NoSafetyCheck(), mode="hybrid")
    for ckey, (ec, er, valid) in list(planner._cache.items())[:60]:
        if ckey == START_KEY:
            continue
        pose = np.array(ckey[1])
        fec, fer, fvalid = fresh.edge_energies(pose, ("probe", *ckey[1]))
        np.testing.assert_array_equal(valid, fvalid)
        np.testing.assert_allclose(ec - er, fec - fer, atol=1e-9)
    # the plan's per-edge energies are the model's from each edge's own start pose
    from joulepath.features.edges import EdgeBatch

    pred = NoisyModel(hm).predict(EdgeBatch(res.poses[:-1], res.primitives, planner.terrain))
    np.testing.assert_allclose(res.energy_consumed - res.energy_recovered, pred.energy_consumed - pred.energy_recovered,
                               atol=1e-9)


def test_lattice_cache_key_fixes_the_pose():
    # In lattice mode a state's pose is its cell centre, so the state key determines the pose the cost is for.
    hm = grid_map(10.0)
    planner = Planner(ConstantModel(), make_terrain(hm), safety=NoSafetyCheck())
    res = planner.plan([2.0, 2.0, 0.0], [8.0, 6.0])
    assert res.found
    for k in planner._cache:
        if k != START_KEY:
            c = planner.grid.center(np.array([k]))[0]
            assert tuple(planner.grid.key(c.reshape(1, 3))[0]) == k


def test_flat_ground_default_plan_reports_its_guarantee():
    # Constant 10 J/m on flat ground: bound per edge 5.1 J < cost, nothing clamped; ε and gap are reported.
    planner = Planner(ConstantModel(10.0), make_terrain(grid_map(12.0)), safety=NoSafetyCheck())
    res = planner.plan([1.0, 2.0, 0.0], [9.0, 8.0])
    assert res.found and res.stats["edges_clamped"] == 0
    assert 1.0 <= res.suboptimality_bound <= planner.weight
    d = res.to_dict()
    assert d["suboptimality_bound"] == pytest.approx(res.suboptimality_bound)
    assert d["gap_j"] == pytest.approx(res.gap_j) and res.gap_j >= 0
    # certified: cost − gap ≤ the true optimum, which on flat ground is ≥ 10 J/m × (distance − tolerance)
    assert res.search_cost - res.gap_j <= 10.0 * (np.hypot(8.0, 6.0) - 0.5) + 1e-6


def test_goal_region_of_varying_height_ends_on_the_cheapest_goal_state():
    # A 15 % slope falling towards +x, a 1 m goal disc on it: driving on downhill inside the disc recovers energy,
    # so the first goal state popped is not the optimum. The search pushes a terminal entry instead of stopping
    # (H < 0 there) and must match Bellman–Ford over the same graph, whose goal states are not terminal.
    grade = 0.15
    hm = grid_map(9.0, fn=lambda x, y: -grade * x)
    terrain = make_terrain(hm)
    grid = StateGrid(cell=0.5, heading_bins=8)
    start, goal = np.array([1.5, 4.5, 0.0]), np.array([5.0, 4.5])
    kw = dict(safety=NoSafetyCheck(), grid=grid, tolerance=1.0, max_nodes=100_000)
    ref = Planner(SlopeModel(hm, crr=0.02), terrain, **kw)
    ref.validate(start, goal)
    opt = _bellman_ford(ref, start, goal, 1.0)
    res = Planner(SlopeModel(hm, crr=0.02), terrain, weight=1.0, max_reopen=None, **kw).plan(start, goal)
    assert res.found and res.search_cost == pytest.approx(opt, abs=1e-6) and res.gap_j == pytest.approx(0, abs=1e-6)
    first_in_disc = next(i for i, p in enumerate(res.poses) if np.hypot(*(p[:2] - goal)) <= 1.0)
    assert first_in_disc < len(res.poses) - 1  # it drove on inside the goal disc, downhill
    assert res.energy_net[-1] < 0


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 3), st.floats(1.5, 8.5), st.floats(1.5, 8.5), st.floats(0.2, 1.0))
def test_bound_heuristic_is_non_positive_on_every_lattice_goal_state(seed, gx, gy, tol):
    # With the lattice's grid, z_goal is the least z̄ over exactly the goal states the search can pop
    # (cell centres in the disc × every heading-bin centre): h ≤ 0 on each of them.
    hm = MAPS[seed]
    planner = Planner(ConstantModel(), make_terrain(hm), safety=NoSafetyCheck(), tolerance=tol)
    goal = np.array([gx, gy])
    h = planner.lower_bound.prepare(goal, tol)
    c = planner.grid.cell
    ix = np.arange(np.floor((gx - tol) / c), np.ceil((gx + tol) / c) + 1)
    iy = np.arange(np.floor((gy - tol) / c), np.ceil((gy + tol) / c) + 1)
    keys = np.array([(i, j, b) for i in ix for j in iy for b in range(planner.grid.heading_bins)], dtype=np.int64)
    poses = planner.grid.center(keys)
    poses = poses[np.hypot(poses[:, 0] - gx, poses[:, 1] - gy) <= tol]
    assert len(poses) > 0 and np.all(h(poses) <= 1e-9)


def test_bound_heuristic_on_a_descent_counts_regeneration_not_the_full_potential():
    # A planar 10 % slope falling towards the goal: descending 0.95 m, a path can recover at most η_regen of the
    # drop (less the rolling floor), not a = r/η_motor of it as the potential alone would say. The heuristic is
    # ≥ 100 J above the potential bound a·m·g·Δz + b·d, and still ≤ the bounded cost of a real chain of
    # straight lattice edges down the slope (admissible).
    grade = 0.10
    hm = grid_map(14.0, fn=lambda x, y: -grade * x)
    planner = Planner(ConstantModel(), make_terrain(hm), safety=NoSafetyCheck(), weight=1.0)
    lb = planner.lower_bound
    start, goal = np.array([2.0, 7.0, 0.0]), np.array([12.0, 7.0])
    h = lb.prepare(goal, planner.tolerance)
    aw = lb.potential_factor * lb.bound.weight
    z_goal = lb.goal_height(goal, planner.tolerance)
    from joulepath.rover.bounds import wheel_height

    z0 = float(wheel_height(hm, start.reshape(1, 3), SPEC)[0])
    old = aw * (z_goal - z0) + lb.per_metre * (10.0 - planner.tolerance)
    assert h(start.reshape(1, 3))[0] > old + 100.0
    chain, pose = 0.0, start
    while np.hypot(pose[0] - goal[0], pose[1] - goal[1]) > planner.tolerance:
        succ = planner.expand(pose, tuple(planner.grid.key(pose.reshape(1, 3))[0]))
        j = int(np.flatnonzero(succ.primitives == LAT.n // 2)[0])
        chain += float(planner.energy_bound.net(
            np.diff(wheel_height(hm, np.vstack([pose, succ.poses[j]]), SPEC))[0], LAT.length))
        pose = succ.poses[j]
    assert h(start.reshape(1, 3))[0] <= chain + 1e-9


class _RoughSlopeModel:
    """The analytic slope energy (`SlopeModel`) + 30 J per edge: costs well above the bound, as on rough ground."""

    name = "rough-slope"

    def __init__(self, hm):
        self.inner = SlopeModel(hm, crr=0.02)

    def predict(self, edges):
        base = self.inner.predict(edges)
        net = base.energy_consumed - base.energy_recovered + 30.0
        return EnergyPrediction(np.maximum(net, 0.0), np.maximum(-net, 0.0))


def test_weighted_search_does_not_dive_into_a_basin_below_the_goal():
    # A 5 % descent towards the goal with a 2.5 m deep basin beside the route. ε inflates only the distance part of
    # the heuristic: inflating its descent term too (ε × "a drop still to be paid for") makes the search dive into
    # the basin first (measured: 218 expansions, a path 19 % dearer than the optimum; Table II's p037 flooded
    # 20,000). The default finds a path within 6 % of exact A* (ε = 1, gap 0) in few expansions.
    def fn(x, y):
        return -0.05 * y - 2.5 * np.exp(-((x - 5.5) ** 2 + (y - 5.0) ** 2) / (2 * 1.5**2))

    hm = grid_map(14.0, fn=fn)
    terrain = make_terrain(hm)
    start, goal = [3.0, 3.0, 1.57], [3.0, 11.0]
    res = Planner(_RoughSlopeModel(hm), terrain, safety=NoSafetyCheck(), max_nodes=20_000).plan(start, goal)
    exact = Planner(_RoughSlopeModel(hm), terrain, safety=NoSafetyCheck(), weight=1.0,
                    max_nodes=200_000).plan(start, goal)
    assert res.found and exact.found and exact.gap_j == pytest.approx(0.0, abs=1e-6)
    assert res.nodes_expanded <= 100 < exact.nodes_expanded
    assert exact.search_cost <= res.search_cost <= 1.06 * exact.search_cost
