"""`PlanResult.to_json` / `from_json`: the plan.json entry reads back into the same record."""

from __future__ import annotations

import json

import numpy as np
import pytest
from planning_support import ConstantModel, grid_map, make_terrain

from joulepath.planning import NoSafetyCheck, Planner
from joulepath.planning.result import PlanResult, PlanVerification


def _plan(**meta) -> PlanResult:
    planner = Planner(ConstantModel(10.0), make_terrain(grid_map(12.0)), heuristic="zero", safety=NoSafetyCheck())
    res = planner.plan([1.0, 6.0, 0.0], [6.5, 7.0])
    res.problem = meta.pop("problem", "")
    res.meta = meta
    return res


def _reread(res: PlanResult) -> PlanResult:
    return PlanResult.from_json(json.loads(json.dumps(res.to_json())))


def test_round_trip_of_a_plan_and_its_verification():
    res = _plan(problem="p007", terrain="t.npz", distance=5.59, settings={"cell": 0.5})
    k = len(res.primitives)
    assert res.found and k >= 4
    # a made-up verification: the last edge faulted
    status = np.array(["ok"] * (k - 1) + ["tipped"], dtype=object)
    res.verification = PlanVerification(res.energy_consumed + 1.5, res.energy_recovered + 0.25, status,
                                         res.poses[1:].copy(), {"real_energy": 1.0, "edge_energy": [0.5, 0.5]})
    back = _reread(res)
    doc = res.to_json()
    assert back.to_json() == json.loads(json.dumps(doc))  # the entry survives a second round trip unchanged
    assert list(doc)[-4:] == ["problem", "terrain", "distance", "settings"]
    # what the record holds, read back: exact energies and statistics, poses to 1 µm
    np.testing.assert_allclose(back.poses, res.poses, atol=5e-7, rtol=0)
    np.testing.assert_array_equal(back.primitives, res.primitives)
    np.testing.assert_array_equal(back.energy_consumed, res.energy_consumed)
    assert back.predicted_energy == res.predicted_energy == pytest.approx(10.0 * 1.375 * k)
    assert back.node_time_s == res.node_time_s and back.nodes_expanded == res.nodes_expanded
    assert back.search_cost == res.search_cost and back.stats == res.stats and back.heuristic == res.heuristic
    assert back.problem == "p007" and back.meta == {"terrain": "t.npz", "distance": 5.59, "settings": {"cell": 0.5}}
    v = back.verification
    np.testing.assert_array_equal(v.energy_net, res.verification.energy_net)
    assert v.faults == 1 and doc["real_faults"] == 1 and list(v.status) == list(status)
    assert back.real_energy == pytest.approx(res.predicted_energy + 1.25 * k)
    assert v.driven == {"real_energy": 1.0, "edge_energy": [0.5, 0.5]}
    assert np.isnan(v.end_poses).all() and v.end_poses.shape == (k, 3)  # plan.json does not store them


def test_unverified_and_failed_records():
    res = _plan()
    doc = res.to_json()
    assert "real_energy" not in doc and "problem" not in doc
    back = _reread(res)
    assert back.verification is None and np.isnan(back.real_energy)
    # a hand-written failed entry: defaults for what it leaves out
    failed = PlanResult.from_json({"model": "ramp", "found": False, "reason": "budget_exhausted", "poses": [],
                                   "primitives": [], "edges": [], "predicted_energy": None, "nodes_expanded": 7,
                                   "node_time_s": 0.001, "total_time_s": 0.02})
    assert not failed.found and failed.reason == "budget_exhausted" and failed.poses.shape == (0, 3)
    assert np.isnan(failed.predicted_energy) and failed.node_time_s == 0.001 and failed.length == 0.0
