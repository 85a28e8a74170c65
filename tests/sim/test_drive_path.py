"""Closed-loop drives of whole paths (`Simulator.drive_path`): tracking, metering, steering motor, faults."""

import json

import numpy as np
import pytest

from joulepath.lattice import Lattice
from joulepath.rover import default_spec
from joulepath.sim import Simulator
from joulepath.sim.analytic import plane_heightmap

LAT = Lattice()
SPEC = default_spec()
DRIVEN_KEYS = {"status", "energy", "energy_consumed", "energy_recovered", "per_edge", "goal_miss_m",
               "cross_track_rms_m", "cross_track_max_m", "duration_s", "approach_energy"}


def chain(start, prims) -> np.ndarray:
    """(k+1, 3) lattice path poses of primitives ``prims`` from ``start`` (as a `PlanResult` holds them)."""
    poses = [np.asarray(start, dtype=np.float64)]
    for p in prims:
        poses.append(LAT.end_poses(poses[-1][None], np.array([p]))[0])
    return np.array(poses)


@pytest.fixture(scope="module")
def flat6():
    with Simulator(plane_heightmap(0.0, half=6.0)) as sim:
        yield sim


@pytest.mark.parametrize("prim", [4, 6, 0])
def test_straight_and_constant_curvature_tracked_within_1cm(flat6, prim):
    prims = np.array([prim, prim])
    poses = chain([-1.5, -1.0, 0.0] if prim != 4 else [-4.5, 0.0, 0.3], prims)
    r = flat6.drive_path(poses, prims)
    assert r.complete and r.status == "ok"
    assert r.cross_track_max_m < 0.01 and r.cross_track_rms_m < 0.01
    assert r.goal_miss_m < 0.01
    # Metered over exactly the planned length at the nominal speed.
    assert r.duration_s == pytest.approx(2 * LAT.length / SPEC.control.speed, rel=0.01)
    # A constant-curvature chain costs what fresh per-edge drives cost (within 3 %), the steering motor ~nothing.
    single = flat6.drive(poses[:-1], prims)
    np.testing.assert_allclose(r.per_edge, single.energy_net, rtol=0.03)
    assert abs(r.steering_energy) < 0.05
    assert r.energy == pytest.approx(float(np.sum(r.per_edge)), rel=1e-12)


def test_curvature_steps_are_tracked_and_paid_for(flat6):
    prims = np.array([4, 6, 2, 4])
    poses = chain([-4.5, 0.0, 0.0], prims)
    r = flat6.drive_path(poses, prims)
    single = flat6.drive(poses[:-1], prims)
    assert r.complete
    # The curvature feed-forward (two-sided kernel of length a) keeps the pivot on the chain through the steps.
    assert r.cross_track_max_m < 0.01 and r.goal_miss_m < 0.01
    np.testing.assert_allclose(r.edge_end_poses[:, :2], poses[1:, :2], atol=0.01)
    # The steps cost more than fresh drives (the steering starts swinging ≈ a = 0.31 m before a step, so part of
    # the cost falls on the edge before it); the steering motor does work on them.
    assert (r.per_edge > 0.97 * single.energy_net).all()
    assert r.per_edge.sum() > single.energy_net.sum() + 3.0
    assert float(np.sum(r.steering_consumed)) > 0.1


def test_steering_motor_on_ramps_is_metered_and_bounded_by_physics():
    prims = np.array([4, 7])
    poses = chain([-1.5, 0.0, 0.0], prims)
    out = {}
    for name, pitch, roll in (("uphill", np.deg2rad(10.0), 0.0), ("cross", 0.0, np.deg2rad(10.0))):
        with Simulator(plane_heightmap(pitch, roll, half=4.0)) as sim:
            out[name] = sim.drive_path(poses[:2], prims[:1]), sim.drive_path(poses, prims)
    m = SPEC.steering_motor
    i_max = SPEC.motor.max_steer_torque / (m.torque_constant * m.gear_ratio * m.efficiency_forward)
    for name, (straight, turning) in out.items():
        assert straight.complete and turning.complete, name
        for r in (straight, turning):
            # Never more than the copper loss at the torque clamp for the whole drive plus a full swing's work
            # at the clamp; recovery never exceeds consumption (the swing's work is dissipated in the joints).
            bound = i_max**2 * m.armature_resistance * r.duration_s + SPEC.motor.max_steer_torque * 1.0 / 0.83
            assert 0.0 <= r.steering_consumed.sum() < bound
            assert r.steering_recovered.sum() <= r.steering_consumed.sum()
    # Straight up a slope the load is symmetric: no holding torque. Across it the articulation holds the slope's
    # yaw moment: a holding current, metered (copper loss), while the path is still tracked within 1 cm.
    assert out["uphill"][0].steering_consumed.sum() < 0.01
    assert out["cross"][0].steering_consumed.sum() > 0.1
    assert out["cross"][0].cross_track_max_m < 0.01
    # Turning on the slope swings the articulation: more steering energy than going straight.
    assert out["uphill"][1].steering_consumed.sum() > out["uphill"][0].steering_consumed.sum() + 0.5


def test_faulted_drive_reports_status_and_energy_up_to_the_fault():
    prims = np.array([4, 4, 4, 4])
    poses = chain([0.5, 0.0, 0.0], prims)  # the map ends at x = 3: off the map during edge 2
    with Simulator(plane_heightmap(0.0, half=3.0)) as sim:
        r = sim.drive_path(poses, prims)
    assert r.status == "off_map" and r.complete is False
    assert r.edges_completed == 1
    assert r.per_edge[0] == pytest.approx(8.24, rel=0.03)  # edge 0 as on flat ground
    assert 0.0 < r.per_edge[1] < r.per_edge[0]  # part of edge 1, up to the fault
    assert (r.per_edge[2:] == 0.0).all()
    record = r.to_json()
    assert set(record) == DRIVEN_KEYS
    assert record["status"] == "off_map" and len(record["per_edge"]) == 4
    assert record["energy"] == pytest.approx(sum(record["per_edge"]), rel=1e-12)
    assert record["energy"] == pytest.approx(record["energy_consumed"] - record["energy_recovered"], rel=1e-12)
    assert all(isinstance(v, float) and np.isfinite(v) for k, v in record.items() if k not in ("status", "per_edge"))
    json.dumps(record, allow_nan=False)
    # goal_miss_m: horizontal distance from where the drive stopped to the goal.
    assert record["goal_miss_m"] == pytest.approx(np.hypot(*(r.end_pose[:2] - poses[-1, :2])), rel=1e-9)


def test_plan_poses_with_or_without_the_goal_pose(flat6):
    prims = np.array([5])
    poses = chain([-4.5, 0.0, 0.0], prims)
    a = flat6.drive_path(poses, prims, goal=np.array([-3.0, 0.3]))
    b = flat6.drive_path(poses[:-1], prims, goal=np.array([-3.0, 0.3]))
    assert a.to_json() == b.to_json()
    assert a.goal_miss_m == pytest.approx(np.hypot(*(a.end_pose[:2] - [-3.0, 0.3])))
    with pytest.raises(ValueError):
        flat6.drive_path(poses[:0], prims[:0])


@pytest.mark.slow
@pytest.mark.parametrize("prims", [[4, 4, 4, 3, 7, 1, 7, 4], [4, 4, 7, 0, 8, 1, 4, 2]])
def test_planned_met_paths_meet_the_tracking_target(prims):
    """Two paths planned by conv1d and ramp on met (20 m, seed 11) from (4, 4, 0.5) towards (12, 10) (docs/sim.md)."""
    from joulepath.terrain.families import generate

    prims = np.array(prims)
    poses = chain([4.0, 4.0, 0.5], prims)
    with Simulator(generate("met", size=20.0, seed=11)) as sim:
        r = sim.drive_path(poses, prims, goal=np.array([12.0, 10.0]))
        single = sim.drive(poses[:-1], prims)
    assert r.complete and (single.status == "ok").all()
    assert r.cross_track_rms_m <= 0.05 and r.cross_track_max_m <= 0.15
    assert np.hypot(*(r.edge_end_poses[-1, :2] - poses[-1, :2])) < 0.05
    # The plan stops inside the 0.5 m goal radius; the terminal approach ends within 0.3 m of the goal point.
    assert r.goal_miss_m <= 0.3 and r.goal_miss_m == pytest.approx(np.hypot(*(r.end_pose[:2] - [12.0, 10.0])))
    # Curvature changes and the steering motor are paid for in the drive, never in per-edge drives.
    assert r.energy > single.energy_net.sum()
    assert r.steering_energy > 0.0


@pytest.mark.parametrize("ahead, left", [(0.0, 0.45), (-0.4, -0.2), (0.35, 0.1)])
def test_terminal_approach_ends_near_the_goal_on_flat_ground(flat6, ahead, left):
    """A plan stops anywhere inside the planner's 0.5 m goal radius; the drive then backs up if it must and drives
    to the goal point, metered apart from the planned edges."""
    prims = np.array([4, 6])
    poses = chain([-3.0, 0.0, 0.0], prims)
    end = poses[-1]
    c, s = np.cos(end[2]), np.sin(end[2])
    goal = end[:2] + ahead * np.array([c, s]) + left * np.array([-s, c])
    plain = flat6.drive_path(poses, prims, goal=goal, approach=False)
    r = flat6.drive_path(poses, prims, goal=goal)
    assert plain.goal_miss_m == pytest.approx(np.hypot(ahead, left), abs=0.01) and plain.approach_energy == 0.0
    assert r.complete and r.goal_miss_m < 0.15
    assert r.goal_miss_m == pytest.approx(np.hypot(*(r.end_pose[:2] - goal)), rel=1e-12)
    assert r.approach_segments == (1 if ahead > 0 else 2)
    # The planned edges are driven and metered exactly as without the approach; the approach is apart.
    np.testing.assert_allclose(r.per_edge, plain.per_edge, rtol=1e-12)
    assert r.cross_track_max_m == plain.cross_track_max_m and r.duration_s == plain.duration_s
    assert r.energy == pytest.approx(float(np.sum(r.per_edge)), rel=1e-12)
    # At most 1.5 m of slow driving and two slow swings of the articulation at rest; never free.
    assert 1.0 < r.approach_energy < 60.0 and r.approach_duration_s > 0.0
    record = r.to_json()
    assert record["approach_energy"] == pytest.approx(r.approach_energy)


def test_no_approach_far_from_the_goal(flat6):
    """A receding-horizon stretch ends far from the mission's goal: the drive ends where the plan does."""
    prims = np.array([4])
    poses = chain([-3.0, 0.0, 0.0], prims)
    r = flat6.drive_path(poses, prims, goal=np.array([3.0, 0.0]))
    assert r.complete and r.approach_segments == 0 and r.approach_energy == 0.0
    assert r.goal_miss_m == pytest.approx(3.0 - (-3.0 + LAT.length), abs=0.01)


def test_a_fault_in_the_approach_is_the_drives_status():
    """The planned edge is driven, then the approach runs off the map: the drive faulted, so it is not complete
    (never totalled), its planned edge keeps its energy and the approach its energy up to the fault."""
    poses = chain([-0.6, 0.0, 0.0], [4])
    goal = np.array([1.275, 0.0])  # the map ends at x = 1.2: the front wheels leave it on the way to the goal
    with Simulator(plane_heightmap(0.0, half=1.2)) as sim:
        plain = sim.drive_path(poses, np.array([4]), goal=goal, approach=False)
        r = sim.drive_path(poses, np.array([4]), goal=goal)
    assert plain.complete and r.status == "off_map" and not r.complete
    assert r.edges_completed == 1 and r.approach_segments == 1
    np.testing.assert_allclose(r.per_edge, plain.per_edge, rtol=1e-12)
    assert 0.0 < r.approach_energy < 5.0
    assert r.goal_miss_m == pytest.approx(np.hypot(*(r.end_pose[:2] - goal)), rel=1e-12)
    assert r.goal_miss_m < plain.goal_miss_m  # stopped at the fault, on the way to the goal
    record = r.to_json()
    assert record["status"] == "off_map" and all(np.isfinite(v) for k, v in record.items()
                                                  if k not in ("status", "per_edge"))
