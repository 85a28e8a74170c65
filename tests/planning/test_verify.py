"""`verify_plan`: per-edge and driven energies of a plan, and their plan.json record (fake simulator: fast)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from planning_support import ConstantModel, grid_map, make_terrain

from joulepath.lattice import Lattice
from joulepath.planning import NoSafetyCheck, Planner
from joulepath.planning.result import DRIVEN_KEYS, PlanResult
from joulepath.planning.verify import verify_plan
from joulepath.sim.simulator import DriveResult, PathDriveResult

LAT = Lattice()


class FakeSimulator:
    """Per-edge drives cost ``edge`` J each; the closed-loop drive ``driven`` J per edge, faulting at edge
    ``fault_at`` (its energy stops half-way through that edge, later edges 0 J, as `Simulator.drive_path`)."""

    def __init__(self, edge: float = 12.0, driven: float = 14.0, fault_at: int | None = None) -> None:
        self.edge, self.driven, self.fault_at = edge, driven, fault_at
        self.calls: list[tuple[np.ndarray, np.ndarray, np.ndarray | None]] = []

    def drive(self, poses: np.ndarray, prims: np.ndarray) -> DriveResult:
        n = len(prims)
        ends = LAT.end_poses(poses, prims)
        return DriveResult(np.full(n, self.edge + 1.0), np.full(n, 1.0), np.array(["ok"] * n, dtype=object), ends,
                           poses.copy(), np.zeros((n, 4)), np.full(n, 6.875))

    def drive_path(self, poses: np.ndarray, prims: np.ndarray, goal: np.ndarray | None = None) -> PathDriveResult:
        self.calls.append((np.asarray(poses), np.asarray(prims), goal))
        k = len(prims)
        per = np.full(k, self.driven)
        done = k
        status = "ok"
        if self.fault_at is not None and self.fault_at < k:
            done, status = self.fault_at, "off_path"
            per[self.fault_at] *= 0.5
            per[self.fault_at + 1:] = 0.0
        ends = LAT.end_poses(poses[:k], prims)
        edge_end = np.where(np.arange(k)[:, None] < done, ends, np.nan)
        end = ends[-1] if status == "ok" else poses[done]
        goal_xy = ends[-1, :2] if goal is None else goal
        used = np.where(per > 0, 0.5, 0.0)
        return PathDriveResult(status, per + used, used, np.zeros(k), np.zeros(k),
                               float(np.hypot(*(end[:2] - goal_xy))), 0.01, 0.03, 6.875 * done, done, edge_end,
                               end)


def _plan() -> tuple[PlanResult, object]:
    terrain = make_terrain(grid_map(12.0))
    planner = Planner(ConstantModel(10.0), terrain, heuristic="zero", safety=NoSafetyCheck())
    res = planner.plan([1.0, 6.0, 0.0], [6.5, 7.0])
    assert res.found and len(res.primitives) >= 4
    return res, terrain


def _reread(res: PlanResult) -> PlanResult:
    return PlanResult.from_json(json.loads(json.dumps(res.to_json(), allow_nan=False)))


def test_verify_adds_the_driven_record_and_it_round_trips():
    res, terrain = _plan()
    k = len(res.primitives)
    sim = FakeSimulator(edge=12.0, driven=14.0)
    res.verification = verify_plan(res, terrain, sim)
    v = res.verification
    # the whole path driven once, from the plan's poses, its goal-miss measured to the requested goal
    assert len(sim.calls) == 1 and sim.calls[0][0].shape == (k + 1, 3)
    np.testing.assert_array_equal(sim.calls[0][2], res.goal)
    assert set(v.driven) == set(DRIVEN_KEYS) and v.driven_status == "ok" and v.driven_complete
    assert v.real_energy == pytest.approx(12.0 * k) and v.driven_energy == pytest.approx(14.0 * k)
    doc = res.to_json()
    assert "continuous" not in doc and doc["driven"]["energy"] == pytest.approx(14.0 * k)
    assert doc["driven"]["per_edge"] == pytest.approx([14.0] * k)
    back = _reread(res)
    assert back.verification.driven == v.driven and back.verification.driven_energy == v.driven_energy
    assert back.to_json() == json.loads(json.dumps(doc))


def test_a_faulted_drive_keeps_status_and_energy_but_has_no_total():
    res, terrain = _plan()
    k = len(res.primitives)
    res.verification = verify_plan(res, terrain, FakeSimulator(driven=14.0, fault_at=2))
    v = res.verification
    rec = res.to_json()["driven"]
    assert rec["status"] == "off_path" and not v.driven_complete
    # the energy up to the fault: two full edges and half of the third, numbers (never null)
    assert rec["energy"] == pytest.approx(2 * 14.0 + 7.0) and len(rec["per_edge"]) == k
    assert all(isinstance(rec[key], float) and np.isfinite(rec[key]) for key in DRIVEN_KEYS
               if key not in ("status", "per_edge"))
    assert np.isnan(v.driven_energy)  # never a path's total
    back = _reread(res).verification
    assert back.driven_status == "off_path" and np.isnan(back.driven_energy)
    assert back.driven["energy"] == pytest.approx(35.0)


def test_verify_without_driving_and_empty_plans():
    res, terrain = _plan()
    res.verification = verify_plan(res, terrain, FakeSimulator(), driven=False)
    assert res.verification.driven is None and "driven" not in res.to_json()
    assert res.verification.driven_status is None and np.isnan(res.verification.driven_energy)
    assert _reread(res).verification.driven is None


def test_old_continuous_records_are_read_as_driven():
    res, terrain = _plan()
    res.verification = verify_plan(res, terrain, FakeSimulator(), driven=False)
    doc = res.to_json()
    k = len(res.primitives)
    doc["continuous"] = {"energy_consumed": 60.0, "energy_recovered": 4.0, "real_energy": 56.0, "status": "ok",
                         "edge_energy": [56.0 / k] * k, "end_pose": [6.4, 7.0, 0.0], "goal_error_m": 0.1}
    v = PlanResult.from_json(doc).verification
    assert v.driven_complete and v.driven_energy == 56.0 and v.driven["goal_miss_m"] == 0.1
    assert np.isnan(v.driven["cross_track_rms_m"])  # not measured by the old drive
    doc["continuous"].update(status="stall", goal_error_m=None, end_pose=None)
    back = PlanResult.from_json(doc)
    assert back.verification.driven_status == "stall" and np.isnan(back.verification.driven_energy)
    rec = back.to_json()["driven"]  # written back as a driven record: strict JSON, unmeasured values null
    assert "continuous" not in back.to_json() and rec["goal_miss_m"] is None and rec["energy"] == 56.0
    json.dumps(back.to_json(), allow_nan=False)
