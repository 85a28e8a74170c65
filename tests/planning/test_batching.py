"""Cross-node batching (`Planner.batch_nodes`, `astar(batch=…)`): same graph, same certificate, fewer calls."""

from __future__ import annotations

import numpy as np
import pytest
from planning_support import make_terrain, smooth_random_map
from test_bound_search import NoisyModel, _bellman_ford

from joulepath.lattice import StateGrid
from joulepath.planning import NoSafetyCheck, Planner
from joulepath.planning.planner import DEFAULT_BATCH_NODES

GRID = StateGrid(cell=0.5, heading_bins=8)
START, GOAL = np.array([1.2, 1.2, 0.6]), np.array([5.6, 5.4])


def _planner(hm, max_nodes: int = 200_000, **kw) -> Planner:
    return Planner(NoisyModel(hm), make_terrain(hm), safety=NoSafetyCheck(), grid=GRID, max_nodes=max_nodes, **kw)


@pytest.mark.parametrize(
    ("kw", "expanded", "generated", "reopened", "cost"),
    [
        ({}, 5, 41, 0, 22.718640391412293),
        ({"weight": 1.0, "max_reopen": None}, 81, 400, 0, 9.695704512632595),
        ({"weight": 2.0}, 42, 235, 1, 9.695704512632595),
    ],
)
def test_one_node_per_step_reproduces_the_unbatched_search_exactly(kw, expanded, generated, reopened, cost):
    # Golden values of the search before batching (recorded 2026-12-15 on the commit before it, 31b3be9) on the
    # 7 m Bellman–Ford instance of test_bound_search (seed 11): K = 1 must expand the same nodes to the same cost.
    hm = smooth_random_map(seed=11, size=7.0, amp=0.8)
    res = _planner(hm, batch_nodes=1, **kw).plan(START, GOAL)
    assert res.found
    assert (res.nodes_expanded, res.nodes_generated, res.reopened) == (expanded, generated, reopened)
    assert res.search_cost == pytest.approx(cost, abs=1e-9)


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("k", [2, DEFAULT_BATCH_NODES, 7])
def test_batched_search_is_within_its_reported_epsilon_and_gap_of_the_bellman_ford_optimum(seed, k):
    # Bellman–Ford over the very same (clamped, negative-cost) lattice graph; K nodes per step must keep the
    # certificate: found cost − gap ≤ optimum ≤ found cost, and ε·(C* + Δ) ≥ C + Δ on the reduced cost.
    hm = smooth_random_map(seed=seed + 10, size=7.0, amp=0.8)
    ref = _planner(hm)
    ref.validate(START, GOAL)
    opt = _bellman_ford(ref, START, GOAL, ref.tolerance)
    exact = _planner(hm, batch_nodes=k, weight=1.0, max_reopen=None).plan(START, GOAL)
    assert exact.found and exact.search_cost == pytest.approx(opt, abs=1e-6)
    assert exact.gap_j == pytest.approx(0.0, abs=1e-6)
    for kw in ({}, {"weight": 2.0}):
        res = _planner(hm, batch_nodes=k, **kw).plan(START, GOAL)
        assert res.found and res.suboptimality_bound >= 1.0 and res.gap_j >= 0.0
        assert res.search_cost - res.gap_j <= opt + 1e-6 <= res.search_cost + 1e-6
        lb = ref.lower_bound
        delta = float(lb.potential(START.reshape(1, 3))[0]) - lb.potential_factor * lb.bound.weight * lb.goal_height(
            GOAL, ref.tolerance)
        assert res.search_cost + delta <= res.suboptimality_bound * (opt + delta) + 1e-6
        # the path is a path of the graph: each pose is the snapped end of the previous pose's primitive
        ends = ref.lattice.end_poses(res.poses[:-1], res.primitives)
        np.testing.assert_allclose(GRID.center(GRID.key(ends)), res.poses[1:], atol=1e-9)
        assert np.sum(res.energy_net) <= res.search_cost + 1e-6  # clamping only raises the search's costs


def test_batched_expansion_gives_each_state_the_costs_of_its_own_expansion():
    # expand_batch over several states = expand state by state on a fresh planner (costs, keys, primitives),
    # with one model call for the batch instead of one per state.
    hm = smooth_random_map(seed=12, size=7.0, amp=0.8)
    poses = [np.array([1.2, 1.2, 0.6]), np.array([3.25, 2.75, 0.0]), np.array([4.75, 4.25, -1.5]),
             np.array([2.25, 5.25, 2.4])]
    keys = [("start",)] + [tuple(k) for k in GRID.key(np.array(poses[1:])).tolist()]
    one, many = _planner(hm), _planner(hm)
    single = [one.expand(p, k) for p, k in zip(poses, keys, strict=True)]
    batch = many.expand_batch(poses, keys)
    assert len(many.model.calls) == 1 and len(one.model.calls) == len(poses)
    for a, b in zip(single, batch, strict=True):
        assert a.keys == b.keys and a.primitives.tolist() == b.primitives.tolist()
        np.testing.assert_allclose(a.costs, b.costs, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(a.poses, b.poses)
    for name in ("edges_evaluated", "pruned_off_map", "pruned_unsafe", "cache_hits", "edges_clamped"):
        assert one.counters[name] == many.counters[name], name


def test_batched_search_counts_nodes_and_respects_the_budget():
    # Each popped node is counted once: nodes_expanded = Σ per-state expansions, re-openings included, and a budget
    # of N nodes expands exactly N (a step never overshoots it); the model is called about once per K nodes.
    hm = smooth_random_map(seed=10, size=7.0, amp=0.8)
    k = 4
    planner = _planner(hm, batch_nodes=k, weight=1.0, max_reopen=None)
    res = planner.plan(START, GOAL)
    unbatched = _planner(hm, batch_nodes=1, weight=1.0, max_reopen=None).plan(START, GOAL)
    assert res.nodes_expanded == unbatched.nodes_expanded  # ε = 1, consistent H: the same closed set
    assert res.stats["model_calls"] <= unbatched.stats["model_calls"] / 2
    assert res.stats["model_calls"] >= (res.nodes_expanded - 1) / k - 1
    for budget in (1, 7, 30):
        cut = _planner(hm, batch_nodes=k, weight=1.0, max_nodes=budget).plan(START, GOAL)
        assert cut.reason == "budget_exhausted" and cut.nodes_expanded == budget


def test_batch_nodes_must_be_positive():
    hm = smooth_random_map(seed=10, size=7.0, amp=0.8)
    with pytest.raises(ValueError, match="batch_nodes"):
        _planner(hm, batch_nodes=0)


def test_batched_search_with_dropped_improvements_reports_the_a_posteriori_epsilon():
    # With the re-open cap at 0, the batched search drops an improvement (reopen_skipped > 0) on this instance;
    # its reported ε must then be the a posteriori (C + Δ)/(L + Δ), L = C − gap, and still bound the optimum's.
    hm = smooth_random_map(seed=11, size=7.0, amp=0.8)
    ref = _planner(hm)
    ref.validate(START, GOAL)
    opt = _bellman_ford(ref, START, GOAL, ref.tolerance)
    res = _planner(hm, batch_nodes=4, weight=2.0, max_reopen=0).plan(START, GOAL)
    assert res.found and res.reopen_skipped > 0
    lb = ref.lower_bound
    delta = float(lb.potential(START.reshape(1, 3))[0]) - lb.potential_factor * lb.bound.weight * lb.goal_height(
        GOAL, ref.tolerance)
    post = (res.search_cost + delta) / (res.search_cost - res.gap_j + delta)
    assert res.suboptimality_bound == pytest.approx(max(post, 1.0), rel=1e-12)
    assert res.search_cost - res.gap_j <= opt + 1e-6
    assert res.search_cost + delta <= res.suboptimality_bound * (opt + delta) + 1e-6
