"""The transition-aware state: (cell, heading bin, incoming primitive), edges paying for the curvature change.

Facts: a `TransitionModel` leaves the per-edge prediction exactly as the wrapped model's; its term is ≥ 0 and
0 without a curvature change; the planner's plan energy is the per-edge sum plus the path's transitions; with
ε = 1 on the fixed lattice graph the transition-aware plan costs (priced with transitions) no more than the
per-edge plan, and it changes curvature less; the model is called once per spatial state, not once per
(state, incoming primitive).
"""

from __future__ import annotations

import numpy as np
import pytest
from planning_support import ConstantModel, SlopeModel, grid_map, make_terrain, smooth_random_map

from joulepath.features.edges import EdgeBatch
from joulepath.lattice import Lattice, StateGrid
from joulepath.models.transition import TransitionModel, TransitionParams, is_transition_aware
from joulepath.planning import NoSafetyCheck, Planner
from joulepath.planning.planner import START_KEY, incoming_primitive, spatial_key

PARAMS = TransitionParams(coef=(2.7, 2.7))
LAT = Lattice()


def _planner(model, terrain, **kw):
    return Planner(model, terrain, safety=NoSafetyCheck(), feature_path="exact", **kw)


def test_transition_model_keeps_the_per_edge_prediction_and_prices_changes():
    terrain = make_terrain(grid_map(6.0))
    base = ConstantModel(8.0)
    tm = TransitionModel(base, PARAMS)
    poses = np.tile([[2.0, 2.0, 0.3]], (9, 1))
    batch = EdgeBatch(poses, np.arange(9), terrain)
    a, b = base.predict(batch), tm.predict(batch)
    assert np.array_equal(a.energy_consumed, b.energy_consumed) and np.array_equal(a.energy_recovered,
                                                                                   b.energy_recovered)
    k = LAT.curvatures
    t = tm.transition_energy(np.full(9, k[0]), k)
    assert t[0] == 0.0 and np.all(np.diff(t) > 0) and np.all(t >= 0)  # grows with |Δκ|, none without a change
    assert t[-1] == pytest.approx(2.7 * 2.28 + 2.7 * 2.28**2)
    settled = tm.predict_from(batch, np.full(9, np.nan))  # NaN: settled start, the per-edge protocol
    assert np.array_equal(settled.energy_consumed, a.energy_consumed)
    moving = tm.predict_from(batch, np.full(9, k[4]))
    assert np.allclose(moving.energy_consumed - a.energy_consumed, tm.transition_energy(np.full(9, k[4]), k))
    assert is_transition_aware(tm) and not is_transition_aware(base)
    # a negative fit is clamped: the term never pays the rover back
    neg = TransitionParams(coef=(-1.0, 0.0))
    assert np.all(neg.energy(np.zeros(3), np.array([0.0, 0.5, 1.0])) == 0.0)


def test_state_carries_the_incoming_primitive_and_shares_edge_energies():
    terrain = make_terrain(smooth_random_map(3, size=10.0))
    base = SlopeModel(terrain.heightmap)
    calls = {"n": 0}

    class Counting:
        name = "slope"

        def predict(self, edges):
            calls["n"] += 1
            return base.predict(edges)

    p = _planner(TransitionModel(Counting(), PARAMS), terrain)
    res = p.plan((2.0, 2.0, 0.0), (8.0, 7.0))
    assert res.found and p.transition_aware
    succ = p.expand(res.poses[1], (*tuple(p.grid.key(res.poses[1:2])[0]), int(res.primitives[0])))
    assert all(len(k) == 4 and incoming_primitive(k) == pr for k, pr in zip(succ.keys, succ.primitives,
                                                                            strict=True))
    assert spatial_key(succ.keys[0]) == succ.keys[0][:3] and incoming_primitive(START_KEY) is None
    # one model call per spatial state evaluated, however many incoming primitives reached it
    assert calls["n"] == p.counters["model_calls"] <= len(p._cache)  # (states with every edge off the map: none)
    # the same cell reached by two other primitives: no new model call, costs differ by the transition terms
    cell = tuple(int(v) for v in p.grid.key(res.poses[2:3])[0])
    pose = p.grid.center(np.array([cell]))[0]
    before = calls["n"]
    a, b = p.expand(pose, (*cell, 0)), p.expand(pose, (*cell, 8))
    assert calls["n"] <= before + 1 and np.array_equal(a.primitives, b.primitives)
    k = LAT.curvature(a.primitives)
    assert np.allclose(a.costs - b.costs, PARAMS.energy(np.full(k.size, LAT.curvatures[0]), k)
                       - PARAMS.energy(np.full(k.size, LAT.curvatures[8]), k))
    # the plan's energy is the per-edge predictions plus the path's transitions (first edge: settled start)
    per_edge = base.predict(EdgeBatch(res.poses[:-1], res.primitives, terrain))
    trans = p.path_transitions(res.primitives)
    assert trans[0] == 0.0
    assert np.allclose(res.energy_consumed, per_edge.energy_consumed + trans)
    assert res.predicted_energy == pytest.approx(float(np.sum(per_edge.net + trans)))
    assert res.stats["transition_energy_j"] == pytest.approx(float(trans.sum()))


def test_transition_aware_plan_is_no_dearer_and_zig_zags_less():
    terrain = make_terrain(smooth_random_map(5, size=6.0, amp=0.3))
    base = SlopeModel(terrain.heightmap)
    tm = TransitionModel(base, PARAMS)
    start, goal = (1.5, 1.5, 0.0), (4.5, 3.5)
    grid = StateGrid(0.25, 16)  # coarse, so that exact A* over (cell, heading, incoming) stays fast
    aware = _planner(tm, terrain, weight=1.0, grid=grid, max_nodes=200_000).plan(start, goal)
    blind = _planner(base, terrain, weight=1.0, grid=grid, max_nodes=200_000).plan(start, goal)
    assert aware.found and blind.found and aware.reason == blind.reason == "found"
    priced = _planner(tm, terrain, grid=grid)  # prices any path with transitions

    def with_transitions(r):
        return float(np.sum(r.energy_consumed - r.energy_recovered)) + (
            0.0 if r is aware else float(priced.path_transitions(r.primitives).sum()))

    # exact A* on the same fixed lattice: the per-edge plan is a path of the transition graph too
    assert with_transitions(aware) <= with_transitions(blind) + 1e-6
    dk = [np.abs(np.diff(LAT.curvature(r.primitives))).sum() for r in (aware, blind)]
    assert dk[0] <= dk[1]


def test_per_edge_planner_keeps_its_three_part_keys():
    terrain = make_terrain(grid_map(6.0))
    p = _planner(ConstantModel(8.0), terrain)
    res = p.plan((1.0, 1.0, 0.0), (4.5, 3.0))
    assert res.found and not p.transition_aware and res.stats["transition_energy_j"] == 0.0
    assert all(len(k) == 3 for k in p._succ_cache if k != START_KEY)
