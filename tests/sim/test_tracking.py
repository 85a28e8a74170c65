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
