"""`run_mission`: the receding-horizon loop (plan, drive N edges, re-plan from the pose reached) with a fake
simulator, so the bookkeeping is checked exactly and fast; `tests/cli/test_drive.py` drives the real one."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from planning_support import ConstantModel, grid_map, make_terrain

from joulepath.errors import PlanningError
from joulepath.lattice import Lattice
from joulepath.planning import NoSafetyCheck
from joulepath.planning.mission import REASONS, run_mission
from joulepath.sim.simulator import PathDriveResult

LAT = Lattice()
OPTS = {"safety": NoSafetyCheck()}


class DriftingSimulator:
    """Each edge costs ``per_edge`` J (wheels ``per_edge − 1``, steering 1 J) and ends ``drift`` m to the left of
    its nominal end (so every re-plan starts off the previous plan); the ``fault_at``-th edge driven overall
    faults half-way with ``fault`` (as `Simulator.drive_path`: energy up to the fault, 0 J after)."""

    def __init__(self, per_edge: float = 15.0, drift: float = 0.05, fault_at: int | None = None,
                 fault: str = "stall") -> None:
        self.per_edge, self.drift, self.fault_at, self.fault = per_edge, drift, fault_at, fault
        self.driven = 0
        self.calls: list[tuple[np.ndarray, np.ndarray]] = []

    def drive_path(self, poses: np.ndarray, prims: np.ndarray, goal: np.ndarray | None = None) -> PathDriveResult:
        poses, prims = np.asarray(poses), np.asarray(prims)
        self.calls.append((poses.copy(), prims.copy()))
        k = len(prims)
        ends = LAT.end_poses(poses[:k], prims)
        ends[:, 0] -= self.drift * np.sin(ends[:, 2])
        ends[:, 1] += self.drift * np.cos(ends[:, 2])
        wheel = np.full(k, self.per_edge - 1.0)
        steer = np.ones(k)
        done, status = k, "ok"
        if self.fault_at is not None and self.driven <= self.fault_at < self.driven + k:
            j = self.fault_at - self.driven
            done, status = j, self.fault
            wheel[j], steer[j] = 0.5 * wheel[j], 0.5
            wheel[j + 1:], steer[j + 1:] = 0.0, 0.0
        self.driven += done
        edge_end = np.where(np.arange(k)[:, None] < done, ends, np.nan)
        end = ends[-1] if status == "ok" else 0.5 * (poses[done] + ends[done])
        miss = float(np.hypot(*(end[:2] - (ends[-1, :2] if goal is None else goal))))
        return PathDriveResult(status, wheel, np.zeros(k), steer, np.zeros(k), miss, 0.01, 0.02,
                               6.875 * done, done, edge_end, end)


@pytest.fixture(scope="module")
def flat():
    return make_terrain(grid_map(14.0))


def test_mission_replans_from_the_pose_reached_until_the_goal(flat):
    sim = DriftingSimulator(per_edge=15.0, drift=0.05)
    events = []
    m = run_mission(ConstantModel(10.0), flat, [2.0, 7.0, 0.0], [10.0, 7.0], sim, replan_every=2,
                    planner_options=OPTS, progress=lambda ev, mission: events.append((ev, len(mission.edges))))
    assert m.reached and m.reason == "reached" and m.fault is None
    n = len(m.edges)
    assert n >= 6 and np.hypot(*(m.driven_path[-1, :2] - [10.0, 7.0])) <= 0.5
    # every drive is 2 edges (the last one may be shorter); one re-plan per drive after the first
    assert [len(c[1]) for c in sim.calls[:-1]] == [2] * (len(sim.calls) - 1) and m.replans == len(sim.calls) - 1
    # each re-plan starts exactly where the previous drive ended (drift included), not on the old plan
    for plan, (prev_poses, prev_prims) in zip(m.plans[1:], sim.calls[:-1], strict=True):
        nominal = LAT.end_poses(prev_poses[-2:-1], prev_prims[-1:])[0]  # where the old plan's edge should end
        assert np.hypot(*(plan.start[:2] - nominal[:2])) == pytest.approx(0.05)
    for i, plan in enumerate(m.plans[1:], start=1):
        first = next(e for e in m.edges if e.plan == i)
        last_before = [e for e in m.edges if e.plan == i - 1][-1]
        np.testing.assert_array_equal(plan.start, last_before.end_pose)
        np.testing.assert_array_equal(first.pose, plan.poses[0])
    # predicted: the model's 10 J/m × 1.375 m, recorded from the plan; measured: the drive's 15 J per edge
    assert all(e.predicted_energy == pytest.approx(13.75) and e.measured_energy == 15.0 for e in m.edges)
    assert m.total_predicted_energy == pytest.approx(13.75 * n) and m.total_measured_energy == 15.0 * n
    # one "plan" event per query, one "edge" event per edge, in order
    assert [ev for ev, _ in events].count("plan") == len(m.plans)
    assert [k for ev, k in events if ev == "edge"] == list(range(1, n + 1))
    doc = json.loads(json.dumps(m.to_json(), allow_nan=False))
    assert {"reached", "reason", "edges", "total_predicted_energy", "total_measured_energy", "replans",
            "driven_path"} <= set(doc)
    assert set(doc["edges"][0]) >= {"pose", "primitive", "predicted_energy", "measured_energy", "status"}
    assert len(doc["driven_path"]) == n + 1 and doc["driven_path"][0] == [2.0, 7.0, 0.0]
    assert [p["at_edge"] for p in doc["plans"]] == list(range(0, n, 2))


def test_a_fault_ends_the_mission_and_is_left_out_of_the_totals(flat):
    sim = DriftingSimulator(per_edge=15.0, fault_at=3, fault="off_path")
    m = run_mission(ConstantModel(10.0), flat, [2.0, 7.0, 0.0], [10.0, 7.0], sim, replan_every=2,
                    planner_options=OPTS)
    assert not m.reached and m.reason == "fault" and m.fault == "off_path"
    assert [e.status for e in m.edges] == ["ok", "ok", "ok", "off_path"]
    assert m.edges[-1].measured_energy == pytest.approx(7.5)  # up to the fault, in its own record
    assert m.total_measured_energy == 45.0 and m.total_predicted_energy == pytest.approx(3 * 13.75)
    doc = m.to_json()
    assert doc["edges"][-1]["status"] == "off_path" and doc["reason"] == "fault" and doc["fault"] == "off_path"


def test_max_edges_and_a_plan_longer_than_the_horizon(flat):
    sim = DriftingSimulator()
    m = run_mission(ConstantModel(10.0), flat, [2.0, 7.0, 0.0], [10.0, 7.0], sim, replan_every=4, max_edges=3,
                    planner_options=OPTS)
    assert m.reason == "max_edges" and not m.reached and len(m.edges) == 3 and len(sim.calls) == 1
    assert len(sim.calls[0][1]) == 3 and m.replans == 0
    assert m.goal_miss_m > 3.0 and m.reason in REASONS


def test_start_at_the_goal_refused_start_and_bad_counts(flat):
    m = run_mission(ConstantModel(10.0), flat, [5.0, 7.0, 0.0], [5.2, 7.1], DriftingSimulator(),
                    planner_options=OPTS)
    assert m.reached and m.edges == [] and m.plans == [] and m.total_measured_energy == 0.0
    assert math.isclose(m.goal_miss_m, np.hypot(0.2, 0.1))
    with pytest.raises(PlanningError, match="off the map"):
        run_mission(ConstantModel(10.0), flat, [-3.0, 7.0, 0.0], [10.0, 7.0], DriftingSimulator(),
                    planner_options=OPTS)
    with pytest.raises(PlanningError, match="at least 1"):
        run_mission(ConstantModel(10.0), flat, [2.0, 7.0, 0.0], [10.0, 7.0], DriftingSimulator(), replan_every=0)


def test_report_of_a_faulted_mission(flat, tmp_path):
    from joulepath.evaluation.mission_report import mission_summary, write_mission_report

    m = run_mission(ConstantModel(10.0), flat, [2.0, 7.0, 0.0], [10.0, 7.0], DriftingSimulator(fault_at=3),
                    replan_every=2, planner_options=OPTS)
    files = write_mission_report(m, flat.heightmap, tmp_path / "mission.json")
    assert files == {"png": tmp_path / "mission.png", "energy_png": tmp_path / "mission.energy.png",
                     "html": tmp_path / "mission.html"}
    assert files["png"].stat().st_size > 20_000
    page = files["html"].read_text()
    assert page.count("<tr><td>") == 4 and "stall" in page and "data:image/png;base64," in page
    summary = dict(mission_summary(m))
    assert summary["reason"] == "fault (stall)" and summary["measured [J]"] == "45.0"
    assert summary["energy up to the fault [J]"].startswith("7.5")


def test_adapt_learns_the_measured_energy_and_records_predictions_before_driving(flat):
    """The fake rover pays 15 J per edge; the model predicts 6 J/m × 1.375 m = 8.25 J (above the physics bound the
    planner clamps to). Without --adapt every prediction stays 8.25 J; with it, each re-plan's predictions move
    towards 15 J, while every edge keeps the prediction made before it was driven (the first plan's: the prior's)."""
    prior = 6.0 * LAT.length
    plain = run_mission(ConstantModel(6.0), flat, (2.0, 7.0, 0.0), (12.0, 7.0), DriftingSimulator(15.0),
                        replan_every=2, planner_options=OPTS)
    adapted = run_mission(ConstantModel(6.0), flat, (2.0, 7.0, 0.0), (12.0, 7.0), DriftingSimulator(15.0),
                          replan_every=2, planner_options=OPTS, adapt=True)
    assert plain.reached and adapted.reached
    assert {round(e.predicted_energy, 6) for e in plain.edges} == {round(prior, 6)}
    pred = [e.predicted_energy for e in adapted.edges]
    assert pred[0] == pytest.approx(prior) and pred[1] == pytest.approx(prior)  # before any measurement
    later = pred[2:]
    assert later and all(p > 9.0 for p in later)  # the posterior moved towards the measured 15 J
    err = lambda m: np.mean([abs(e.measured_energy - e.predicted_energy) for e in m.edges[2:]])  # noqa: E731
    assert err(adapted) < 0.5 * err(plain)


def _constant_spread(sigma: float, rho: float):
    from joulepath.models.uncertainty import FEATURE_NAMES, ResidualSpread

    coef = np.zeros(len(FEATURE_NAMES))
    coef[0] = math.log(sigma)
    return ResidualSpread(coef_=coef, mean_coef_=np.zeros(len(FEATURE_NAMES)), edge_correlation=rho)


def test_predicted_band_and_battery_state_are_the_stated_sums(flat):
    """Each edge records its predictive σ (the spread's: 2 J) before it is driven; the band after k edges is
    Σ(mean + overhead mean + hotel) with variance s·R·s + k·τ² (AR(1) ρ^|i−j|), the overhead's turning term
    restarting at every plan's first edge; the battery is the start charge less the measured energy and hotel load."""
    from joulepath.planning.budget import DRIVE_OVERHEAD, WH

    spread = _constant_spread(2.0, 0.5)
    m = run_mission(ConstantModel(6.0), flat, (2.0, 7.0, 0.0), (12.0, 7.0), DriftingSimulator(15.0),
                    replan_every=2, planner_options=OPTS, spread=spread, battery_j=0.5 * WH, hotel_w=3.0)
    assert m.reached and m.edge_correlation == 0.5 and m.edge_time_s == pytest.approx(LAT.length / 0.2)
    k = len(m.edges)
    assert [e.predicted_std for e in m.edges] == pytest.approx([2.0] * k)
    assert [e.predicted_mean for e in m.edges] == pytest.approx([6.0 * LAT.length] * k)
    mean, std = m.energy_band()
    o = []
    for i, e in enumerate(m.edges):
        prev = m.edges[i - 1].curvature if i and m.edges[i - 1].plan == e.plan else 0.0
        o.append(DRIVE_OVERHEAD.offset_j + DRIVE_OVERHEAD.per_turn_j * abs(e.curvature - prev))
    hotel = 3.0 * m.edge_time_s
    assert mean == pytest.approx(np.cumsum(6.0 * LAT.length + np.array(o) + hotel))
    lag = np.abs(np.subtract.outer(np.arange(k), np.arange(k)))
    assert std[-1] ** 2 == pytest.approx(4.0 * np.sum(0.5**lag) + k * DRIVE_OVERHEAD.std_j**2)
    left = m.battery_wh()
    assert left[0] == pytest.approx(0.5) and left[-1] == pytest.approx(0.5 - k * (15.0 + hotel) / WH)
    doc = json.loads(json.dumps(m.to_json(), allow_nan=False))
    assert doc["battery"]["end_wh"] == pytest.approx(left[-1]) and len(doc["battery"]["remaining_wh"]) == k + 1
    assert doc["predicted_band"]["std_j"][-1] == pytest.approx(std[-1])
    assert doc["edges"][0]["predicted_std"] == pytest.approx(2.0)


def test_no_spread_records_no_distribution_and_json_stays_strict(flat):
    m = run_mission(ConstantModel(10.0), flat, [2.0, 7.0, 0.0], [10.0, 7.0], DriftingSimulator(), replan_every=2,
                    planner_options=OPTS)
    assert not m.has_distribution and all(math.isnan(e.predicted_std) for e in m.edges)
    doc = json.loads(json.dumps(m.to_json(), allow_nan=False))
    assert doc["edges"][0]["predicted_std"] is None and "battery" not in doc and "predicted_band" not in doc


def test_adapted_edges_carry_the_posterior_spread_and_a_campaign_continues(flat):
    """With --adapt the predictive σ of the edges shrinks as measurements come in; an `AdaptiveEnergyModel` passed
    as ``adapt`` continues from its posterior (a second mission starts where the first left off)."""
    from joulepath.models.adaptive import AdaptiveEnergyModel
    from joulepath.planning.budget import DRIVE_OVERHEAD

    spread = _constant_spread(2.0, 0.0)
    m = run_mission(ConstantModel(6.0), flat, (2.0, 7.0, 0.0), (12.0, 7.0), DriftingSimulator(15.0),
                    replan_every=2, planner_options=OPTS, adapt=True, spread=spread)
    sd = [e.predicted_std for e in m.edges]
    floor = math.hypot(2.0, DRIVE_OVERHEAD.std_j)  # the measurement noise: spread σ and drive overhead τ
    assert sd[0] == pytest.approx(sd[1]) and floor < sd[-1] < 0.6 * sd[0]
    assert m.adaptation["posterior"]["n_updates"] == len(m.edges)
    ad = AdaptiveEnergyModel(ConstantModel(6.0), spread=spread).load_state(m.adaptation["posterior"])
    second = run_mission(ConstantModel(6.0), flat, (2.0, 7.0, 0.0), (12.0, 7.0), DriftingSimulator(15.0),
                         replan_every=2, planner_options=OPTS, adapt=ad)
    assert second.edges[0].predicted_energy > 14.0  # already learned 15 J per edge
    assert ad.n_updates_ == len(m.edges) + len(second.edges)


def test_report_shows_intervals_and_battery(flat, tmp_path):
    from joulepath.evaluation.mission_report import edge_intervals, mission_summary, write_mission_report
    from joulepath.planning.budget import WH

    m = run_mission(ConstantModel(6.0), flat, (2.0, 7.0, 0.0), (12.0, 7.0), DriftingSimulator(15.0),
                    replan_every=2, planner_options=OPTS, spread=_constant_spread(2.0, 0.3), battery_j=0.1 * WH)
    mid, lo, hi = edge_intervals(m)
    assert np.all(lo < mid) and np.all(mid < hi)
    files = write_mission_report(m, flat.heightmap, tmp_path / "m.json")
    assert files["energy_png"].stat().st_size > 20_000
    page = files["html"].read_text()
    assert page.count("data:image/png;base64,") == 2 and "battery left [Wh]" in page
    rows = dict(mission_summary(m))
    assert rows["battery [Wh]"].startswith("0.1 → ")


class ApproachingSimulator(DriftingSimulator):
    """`DriftingSimulator` whose drive, when given the goal, ends with a terminal approach that puts the pivot on
    the goal point for 12 J (4 J recovered), as `Simulator.drive_path` does."""

    def drive_path(self, poses, prims, goal=None):
        d = super().drive_path(poses, prims, goal)
        self.goals = [*getattr(self, "goals", []), goal]
        if goal is None or d.status != "ok":
            return d
        end = np.array([goal[0], goal[1], d.end_pose[2]])
        return PathDriveResult(d.status, d.wheel_consumed, d.wheel_recovered, d.steering_consumed,
                               d.steering_recovered, 0.0, d.cross_track_rms_m, d.cross_track_max_m, d.duration_s,
                               d.edges_completed, d.edge_end_poses, end, approach_consumed=12.0,
                               approach_recovered=4.0, approach_segments=2)


def test_only_the_last_stretch_ends_with_the_terminal_approach_and_its_energy_is_reported_apart(flat):
    sim = ApproachingSimulator(per_edge=15.0, drift=0.05)
    m = run_mission(ConstantModel(10.0), flat, [2.0, 7.0, 0.0], [10.0, 7.0], sim, replan_every=2,
                    planner_options=OPTS, battery_j=3600.0)
    assert m.reached and len(sim.goals) >= 3
    assert all(g is None for g in sim.goals[:-1]) and sim.goals[-1] is not None
    assert m.approach_energy == pytest.approx(8.0) and m.goal_miss_m == pytest.approx(0.0, abs=1e-12)
    assert m.total_measured_energy == pytest.approx(15.0 * len(m.edges))  # the edges alone, like the prediction
    doc = m.to_json()
    assert doc["approach_energy"] == pytest.approx(8.0) and doc["goal_miss_m"] == pytest.approx(0.0, abs=1e-12)
    assert doc["battery"]["end_wh"] == pytest.approx(1.0 - (15.0 * len(m.edges) + 8.0) / 3600.0)


def test_transition_aware_missions_price_curvature_changes_and_adapt_on_the_rest(flat):
    """``transitions=True``: each edge's predicted energy is the model's plus its transition term (0 for the first
    edge of each plan: every drive starts from rest), and an adaptive model learns from the measured energy less
    that term, so it is not counted twice."""
    from joulepath.models.adaptive import AdaptiveEnergyModel
    from joulepath.models.transition import TransitionParams

    params = TransitionParams.load()
    base = ConstantModel(10.0)
    m = run_mission(base, flat, [2.0, 7.0, 0.3], [10.0, 5.0], DriftingSimulator(per_edge=15.0, drift=0.0),
                    replan_every=3, planner_options=OPTS, transitions=True)
    assert m.reached and all(p.stats["transition_aware"] for p in m.plans)
    per_edge = base.per_metre * LAT.length
    priced = []
    for i in range(len(m.plans)):
        mine = [e for e in m.edges if e.plan == i]
        k = LAT.curvature(np.array([e.primitive for e in mine]))
        t = np.concatenate([[0.0], params.energy(k[:-1], k[1:])])
        np.testing.assert_allclose([e.predicted_energy for e in mine], per_edge + t, rtol=1e-9)
        priced.extend(t)
    assert max(priced) > 0.0  # the route turns: some curvature change was priced

    seen = []

    class Spy(AdaptiveEnergyModel):
        def update(self, edges, measured_net):
            seen.append((np.asarray(edges.primitives).copy(), np.asarray(measured_net).copy()))
            return super().update(edges, measured_net)

    a = run_mission(base, flat, [2.0, 7.0, 0.3], [10.0, 5.0], DriftingSimulator(per_edge=15.0, drift=0.0),
                    replan_every=3, planner_options=OPTS, transitions=True, adapt=Spy(base))
    assert seen and a.adaptation is not None
    for prims, measured in seen:
        k = LAT.curvature(prims)
        np.testing.assert_allclose(measured, 15.0 - np.concatenate([[0.0], params.energy(k[:-1], k[1:])]))
