"""Path-tracking helpers (`joulepath.sim.tracking`): reference, projection, feed-forward kernel, steering laws."""

import numpy as np
import pytest

from joulepath.lattice import Lattice
from joulepath.rover import default_spec
from joulepath.rover.kinematics import articulating_wheel_speeds, wheel_speeds
from joulepath.sim import tracking

LAT = Lattice()
A = 0.5 * default_spec().geometry.wheelbase


def test_reference_joins_the_edges_and_extends_past_both_ends():
    start = np.array([[1.0, 2.0, 0.4]])
    prims = np.array([6, 2])
    poses = np.vstack([start, LAT.end_poses(start, prims[:1])])
    ref = tracking.reference(poses, prims, LAT, before=0.15, after=0.5)
    assert ref.s[0] == pytest.approx(-0.15) and ref.s[-1] >= 2 * LAT.length + 0.5 - 1e-9
    assert (np.diff(ref.s) > 0).all() and np.diff(ref.s).max() <= tracking.REFERENCE_STEP + 1e-12
    # Consecutive samples are one step apart in the plane: no jump where the edges join.
    gaps = np.hypot(*np.diff(ref.poses[:, :2], axis=0).T)
    np.testing.assert_allclose(gaps, np.diff(ref.s), rtol=1e-3)
    np.testing.assert_allclose(ref.curvature[ref.s < 0], LAT.curvature(prims[:1])[0])


def test_smoothed_curvature_keeps_constants_and_spreads_a_step_over_a():
    step = 0.005
    k = np.r_[np.zeros(800), np.ones(800)]
    ff = tracking.smooth_curvature(k, step, A)
    np.testing.assert_allclose(ff[:100], 0.0, atol=1e-6)
    np.testing.assert_allclose(ff[-100:], 1.0, atol=1e-6)
    # Two-sided exponential: half the step at the step, 1 − e^(−1)/2 of it one length a later.
    assert ff[800] == pytest.approx(0.5, abs=0.01)
    assert ff[800 + int(round(A / step))] == pytest.approx(1.0 - 0.5 * np.exp(-1.0), abs=0.01)


def test_projection_gives_arc_length_and_signed_cross_track():
    start = np.array([[0.0, 0.0, 0.0]])
    ref = tracking.reference(start, np.array([4]), LAT, after=0.5)
    idx, s, cross = tracking.project(ref, np.array([[0.5012, 0.03], [0.9, -0.02]]), hint=0)
    np.testing.assert_allclose(s, [0.5012, 0.9], atol=1e-9)
    np.testing.assert_allclose(cross, [0.03, -0.02], atol=1e-9)


def test_trackers_command_the_arc_on_the_arc_and_correct_towards_it():
    start = np.array([[0.0, 0.0, 0.0]])
    prim = np.array([7])
    ref = tracking.reference(start, prim, LAT, before=0.2, after=0.5)
    on = LAT.sample(start, prim, np.array([0.6]))[0, 0]
    phi_arc = 2.0 * np.arcsin(A * LAT.curvature(prim)[0])
    for tracker in (tracking.PreviewTracker(), tracking.PurePursuit()):
        phi = tracker.steer(ref, on, 0.6, 0.0, phi_arc, A)
        assert phi == pytest.approx(phi_arc, abs=0.02)
        # Left of the path: steer right (less left turn), and the other way round.
        left = on + np.array([-0.05 * np.sin(on[2]), 0.05 * np.cos(on[2]), 0.0])
        assert tracker.steer(ref, left, 0.6, 0.05, phi_arc, A) < phi_arc - 0.01


def test_articulating_wheel_speeds():
    spec = default_spec()
    phi = np.array([0.0, 0.4, -0.7])
    # Steady articulation: the no-skid speeds of the curvature sin(φ/2)/a.
    np.testing.assert_allclose(articulating_wheel_speeds(phi, 0.0, 0.2, spec),
                               wheel_speeds(np.sin(phi / 2) / A, 0.2, spec), atol=1e-12)
    # Swinging left at rest: the front axle yaws left (+φ̇/2) and the rear right: wheels counter-rotate.
    w = articulating_wheel_speeds(np.zeros(1), 1.0, 0.0, spec)[0]
    half_track, r = 0.5 * spec.geometry.track, spec.geometry.wheel_radius
    np.testing.assert_allclose(w, np.array([-0.5, 0.5, 0.5, -0.5]) * half_track / r, atol=1e-12)


@pytest.mark.parametrize("goal", [(0.3, 0.05), (0.0, 0.45), (-0.3, 0.2), (0.2, -0.35), (-0.45, 0.0)])
def test_terminal_approach_reaches_points_beside_and_behind(goal):
    pose = np.array([1.0, -2.0, 0.7])
    c, s = np.cos(pose[2]), np.sin(pose[2])
    g = pose[:2] + goal[0] * np.array([c, s]) + goal[1] * np.array([-s, c])
    segs = tracking.terminal_approach(pose, g, max_curvature=1.0, max_length=1.5, tolerance=0.05)
    assert segs and sum(x.length for x in segs) <= 1.5 + 1e-9
    assert all(abs(x.curvature) <= 1.0 + 1e-12 for x in segs)
    assert np.hypot(*(segs[-1].end[:2] - g)) <= 0.05
    # A point ahead within reach of one arc is driven to forwards; one beside or behind needs a cusp.
    assert [x.direction for x in segs] == ([1] if goal[0] > 0.1 and abs(goal[1]) < 0.1 else [-1, 1])
    # Segments join: the forward arc starts where the backward one ends, heading turned by π (same body heading).
    if len(segs) == 2:
        np.testing.assert_allclose(segs[1].start[:2], segs[0].end[:2], atol=1e-12)
        assert abs(float(tracking.wrap_angle(segs[1].start[2] - segs[0].end[2] - np.pi))) < 1e-9
        back = segs[0]
        np.testing.assert_allclose(back.start[:2], pose[:2])


def test_terminal_approach_is_empty_when_already_at_the_goal():
    pose = np.array([0.0, 0.0, 0.0])
    assert tracking.terminal_approach(pose, np.array([0.03, 0.01]), tolerance=0.05) == []


def test_arc_reference_is_the_arc():
    start = np.array([0.5, 0.5, -0.3])
    ref = tracking.arc_reference(start, 0.8, 0.6, before=0.1, after=0.2)
    assert ref.s[0] == pytest.approx(-0.1) and ref.s[-1] >= 0.8 - 1e-9 and ref.total == pytest.approx(0.6)
    end = ref.poses[np.argmin(np.abs(ref.s - 0.6))]
    np.testing.assert_allclose(end, arc_end(start, 0.8, 0.6), atol=1e-9)


def arc_end(start, k, s):
    """End pose (3,) of the arc of curvature k [1/m] and length s [m] from ``start``, written out."""
    th = start[2] + k * s
    return np.array([start[0] + (np.sin(th) - np.sin(start[2])) / k, start[1] - (np.cos(th) - np.cos(start[2])) / k,
                     th])


def test_swing_at_rest_shifts_the_pivot_the_way_mujoco_does():
    # Measured in MuJoCo on flat ground (0 → 0.6 rad at 0.25 rad/s, no-skid wheel speeds at rest): −95.19 mm.
    assert tracking.swing_shift(0.0, 0.6, A) == pytest.approx(-0.09519, abs=2e-4)
    assert tracking.swing_shift(0.6, 0.0, A) == pytest.approx(0.09519, abs=2e-4)
    # The planned manoeuvre accounts for it: every arc starts where its swing leaves the pivot.
    pose, goal = np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.45])
    segs = tracking.terminal_approach(pose, goal, articulation=0.3, half_wheelbase=A)
    phi_back = 2 * np.arcsin(A * -segs[0].curvature)  # body articulation of the backward arc
    shift = tracking.swing_shift(0.3, phi_back, A)
    np.testing.assert_allclose(segs[0].start[:2], [0.0, shift], atol=1e-12)
    assert np.hypot(*(segs[-1].end[:2] - goal)) <= 0.05
