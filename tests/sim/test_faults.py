"""Every fault flag is raised by a constructed case; flagged samples keep their flag."""

import numpy as np
import pytest

from joulepath.rover.mjcf import sensor_slices
from joulepath.sim import Simulator, faults
from joulepath.sim.analytic import plane_heightmap
from joulepath.terrain.heightmap import HeightMap

RES = 0.0625


@pytest.fixture(scope="module")
def obstacle_course():
    """A 16 m × 4 m map with three lanes along +x, each with an obstacle 0.5–0.6 m ahead of its start.

    Lane y = -1: a 1 m wall (the front wheels climb it until the rover rears up past 45°) → tipover.
    Lane y =  0: a 0.25 m step up, higher than the belly clearance (0.12 m) → the belly catches → stall.
    Lane y = +1: flat ground, start 0.6 m before the map's +x edge → off_map.
    """
    nx, ny = int(16 / RES) + 1, int(4 / RES) + 1
    x = -8.0 + RES * np.arange(nx)
    y = -2.0 + RES * np.arange(ny)
    X, Y = np.meshgrid(x, y)
    z = np.zeros_like(X)
    lane = lambda c: np.abs(Y - c) < 0.5  # noqa: E731
    z[lane(-1.0) & (X > -5.5)] = 1.0
    z[lane(0.0) & (X > 0.6)] = 0.25
    hm = HeightMap(z, RES, (-8.0, -2.0))
    poses = np.array([[-6.0, -1.0, 0.0], [0.0, 0.0, 0.0], [7.4, 1.0, 0.0], [4.0, 1.0, 0.0]])
    with Simulator(hm) as sim:
        return sim.drive(poses, np.array([4, 4, 4, 4]))


def test_wall_tips_the_rover_over(obstacle_course):
    assert obstacle_course.status[0] == faults.TIPOVER


def test_step_higher_than_the_belly_stalls(obstacle_course):
    res = obstacle_course
    assert res.status[1] == faults.STALL
    # It stopped at the step (the front wheels are over it, the pivot is short of the arc's end).
    assert res.end_poses[1, 0] < 1.0


def test_leaving_the_map_is_off_map(obstacle_course):
    assert obstacle_course.status[2] == faults.OFF_MAP
    # The same lane away from the edge is fine: the flag comes from the edge alone.
    assert obstacle_course.status[3] == faults.OK


# --- the classifier itself on synthetic traces -------------------------------------------------------------


def _traces(b: int = 1, steps: int = 50):
    sl = sensor_slices()
    nsens = max(s.stop for s in sl.values())
    state = np.zeros((b, steps, 30))
    state[:, :, 0] = 0.001 * (1 + np.arange(steps))
    sens = np.zeros((b, steps, nsens))
    sens[:, :, sl["front_quat"].start] = 1.0
    sens[:, :, sl["rear_quat"].start] = 1.0
    sens[:, :, sl["wheel_pos"]] = 1.0  # all wheels at (1, 1)
    return state, sens, sl


def _classify(state, sens, sl, end=(1.0, 0.0, 0.0), completed=True):
    hm = HeightMap(np.zeros((33, 33)), RES, (0.0, 0.0))
    start = np.array([[0.0, 0.0, 0.0]])
    nominal_end = np.array([[1.0, 0.0, 0.0]])
    return faults.classify(state=state, sens=sens, slices=sl, heightmap=hm, start=start,
                           end=np.array([end]), nominal_start=start, nominal_end=nominal_end,
                           completed=np.array([completed]))[0]


def test_classifier_ok_trace():
    assert _classify(*_traces()) == faults.OK


def test_nan_and_time_reset_are_diverged():
    state, sens, sl = _traces()
    sens[0, 10, 0] = np.nan
    assert _classify(state, sens, sl) == faults.DIVERGED
    state, sens, sl = _traces()
    state[0, 20:, 0] -= 0.015  # MuJoCo reset the simulation: time went back
    assert _classify(state, sens, sl) == faults.DIVERGED
    state, sens, sl = _traces()
    sens[0, 5, sl["omega"]] = 1e3
    assert _classify(state, sens, sl) == faults.DIVERGED


def test_off_path_by_distance_and_by_heading():
    state, sens, sl = _traces()
    assert _classify(state, sens, sl, end=(1.0, 0.3, 0.0)) == faults.OFF_PATH
    assert _classify(state, sens, sl, end=(1.0, 0.0, 0.5)) == faults.OFF_PATH
    assert _classify(state, sens, sl, end=(1.0, 0.2, 0.3)) == faults.OK


def test_tilt_beyond_threshold_is_tipover():
    state, sens, sl = _traces()
    a = np.deg2rad(50.0)  # roll about x by 50°
    sens[0, 30, sl["rear_quat"]] = [np.cos(a / 2), np.sin(a / 2), 0.0, 0.0]
    assert _classify(state, sens, sl) == faults.TIPOVER


def test_not_completing_the_arc_is_stall():
    assert _classify(*_traces(), end=(0.3, 0.0, 0.0)) == faults.STALL
    assert _classify(*_traces(), completed=False) == faults.STALL


def test_precedence_diverged_over_everything():
    state, sens, sl = _traces()
    sens[0, 10, 0] = np.inf
    sens[0, :, sl["wheel_pos"]] = -5.0  # also off the map
    assert _classify(state, sens, sl, end=(0.1, 2.0, 1.0), completed=False) == faults.DIVERGED


def test_rows_after_the_end_line_do_not_count():
    state, sens, sl = _traces()
    sens[0, 40:, sl["wheel_pos"]] = -5.0  # off the map, but only after the drive finished at row 30
    a = np.deg2rad(60.0)
    sens[0, 45, sl["front_quat"]] = [np.cos(a / 2), np.sin(a / 2), 0.0, 0.0]
    hm = HeightMap(np.zeros((33, 33)), RES, (0.0, 0.0))
    start = np.array([[0.0, 0.0, 0.0]])
    kw = dict(state=state, sens=sens, slices=sl, heightmap=hm, start=start, end=np.array([[1.0, 0.0, 0.0]]),
              nominal_start=start, nominal_end=np.array([[1.0, 0.0, 0.0]]), completed=np.array([True]))
    assert faults.classify(**kw, until=np.array([30]))[0] == faults.OK
    assert faults.classify(**kw)[0] == faults.OFF_MAP


def test_path_drive_rows_classifier():
    from joulepath.sim.faults import classify_rows

    sl = sensor_slices()
    rows = np.zeros((20, sum(s.stop - s.start for s in sl.values())))
    rows[:, sl["front_quat"]] = rows[:, sl["rear_quat"]] = [1.0, 0.0, 0.0, 0.0]
    rows[:, sl["wheel_pos"]] = np.tile([1.0, 1.0, 0.1], 4)
    hm = plane_heightmap(0.0)
    kw = dict(qstate=np.zeros(5), slices=sl, heightmap=hm, cross_track=np.zeros(20), heading_error=np.zeros(20))
    assert classify_rows(sens=rows, overdue=False, **kw) == "ok"
    assert classify_rows(sens=rows, overdue=True, **kw) == "stall"
    far = dict(kw, cross_track=np.r_[np.zeros(19), 0.26])
    assert classify_rows(sens=rows, overdue=False, **far) == "off_path"
    turned = dict(kw, heading_error=np.r_[np.zeros(19), np.deg2rad(26.0)])
    assert classify_rows(sens=rows, overdue=False, **turned) == "off_path"
    tilted = rows.copy()
    tilted[5, sl["rear_quat"]] = [np.cos(0.4), np.sin(0.4), 0.0, 0.0]  # 46° roll
    assert classify_rows(sens=tilted, overdue=True, **far) == "tipover"
    off = rows.copy()
    off[-1, sl["wheel_pos"]] = np.tile([9.0, 1.0, 0.1], 4)
    assert classify_rows(sens=off, overdue=True, **kw) == "off_map"
    bad = dict(kw, qstate=np.r_[np.zeros(4), np.nan])
    assert classify_rows(sens=off, overdue=True, **bad) == "diverged"
