"""Safety check: plane fit (pitch, roll, residual), steps, cliffs, belly clearance, missing data."""

import numpy as np
import pytest
from features_clouds import arc_to_world, surface_cloud

from joulepath.features.grid import (
    FLAG_BELLY,
    FLAG_NO_DATA,
    FLAG_PITCH,
    FLAG_RESIDUAL,
    FLAG_ROLL,
    FLAG_STEP,
    edge_features,
)
from joulepath.lattice import Lattice
from joulepath.rover import default_spec
from joulepath.terrain import PointCloud

LAT = Lattice()
SPEC = default_spec()
START = np.array([[0.0, 0.0, 0.0]])


def features(cloud, poses, prims, **kw):
    return edge_features(cloud, np.atleast_2d(poses), np.atleast_1d(prims), LAT, SPEC, **kw)


def _rx(a):
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def _ry(a):
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def _rz(a):
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


@pytest.mark.parametrize("prim", [0, 4, 7])
def test_plane_pitch_and_roll_match_the_ramp_for_several_headings(prim):
    alpha, beta = np.radians(12.0), 0.4  # ramp: 12° steepest slope, rising towards azimuth beta
    cloud = surface_cloud(lambda x, y: np.tan(alpha) * (np.cos(beta) * x + np.sin(beta) * y), seed=2)
    yaws = np.linspace(-np.pi, np.pi, 12, endpoint=False)
    f = features(cloud, np.c_[np.zeros((12, 2)), yaws], np.full(12, prim))
    chord = yaws + LAT.curvatures[prim] * LAT.length / 2
    normal = np.array([-np.tan(alpha) * np.cos(beta), -np.tan(alpha) * np.sin(beta), 1.0])
    normal /= np.linalg.norm(normal)
    for i in range(12):
        # A body with yaw = chord heading, pitch up = f.pitch, roll left-up = f.roll has its z axis on the normal.
        body = _rz(chord[i]) @ _ry(-f.pitch[i]) @ _rx(f.roll[i])
        np.testing.assert_allclose(body[:, 2], normal, atol=1e-6)
        # Sign conventions: uphill along the chord → pitch > 0; the ramp rising to the left → roll > 0.
        along = np.cos(chord[i] - beta)
        assert np.sign(f.pitch[i]) == np.sign(along) or abs(along) < 1e-9
        left = np.sin(beta - chord[i])
        assert np.sign(f.roll[i]) == np.sign(left) or abs(left) < 1e-9
    assert np.all(f.residual < 1e-6) and np.all(f.traversable)  # float32 storage of the cloud: ~1e-8 m


def test_gentle_ramp_passes_steep_ramp_and_side_slope_fail():
    gentle = features(surface_cloud(lambda x, y: np.tan(np.radians(10)) * x), START, 4)
    assert gentle.traversable[0] and gentle.pitch[0] == pytest.approx(np.radians(10), abs=1e-6)
    steep = features(surface_cloud(lambda x, y: np.tan(np.radians(30)) * x), START, 4)
    assert steep.flags[0] & FLAG_PITCH and not steep.traversable[0]
    down = features(surface_cloud(lambda x, y: np.tan(np.radians(30)) * x), [[0.0, 0.0, np.pi]], 4)
    assert down.pitch[0] == pytest.approx(-np.radians(30), abs=1e-6) and down.flags[0] & FLAG_PITCH
    side = features(surface_cloud(lambda x, y: np.tan(np.radians(24)) * y), START, 4)
    assert side.roll[0] == pytest.approx(np.radians(24), abs=1e-6)
    assert side.flags[0] == FLAG_ROLL


@pytest.mark.parametrize("height", [0.15, 0.3])
def test_step_across_the_path_is_flagged(height):
    f = features(surface_cloud(lambda x, y: height * (x > 0.7)), START, 4)
    assert not f.traversable[0] and f.flags[0] & FLAG_STEP
    assert f.max_step[0] == pytest.approx(height, abs=0.01)
    small = features(surface_cloud(lambda x, y: 0.03 * (x > 0.7)), START, 4)  # a 3 cm ledge is fine
    assert small.traversable[0]


def test_cliff_is_flagged_with_and_without_points_below():
    cliff = features(surface_cloud(lambda x, y: -1.0 * (x > 0.8)), START, 4)
    assert not cliff.traversable[0]
    assert cliff.flags[0] & FLAG_RESIDUAL and cliff.flags[0] & FLAG_STEP
    pts = surface_cloud(lambda x, y: 0 * x).points
    edge_of_world = features(PointCloud(pts[pts[:, 0] < 0.8]), START, 4)  # nothing seen beyond the edge
    assert edge_of_world.flags[0] == FLAG_NO_DATA


def test_rock_under_the_belly_is_flagged_but_not_beside_the_wheels():
    rock = lambda cx, cy: lambda x, y: 0.16 * (np.hypot(x - cx, y - cy) < 0.04)  # noqa: E731
    under = features(surface_cloud(rock(0.6, 0.0), density=1024.0), START, 4)
    assert under.flags[0] == FLAG_BELLY and under.max_belly[0] == pytest.approx(0.16, abs=0.01)
    # Outside the swath (lateral 0.5 m) the rock is not seen at all.
    beside = features(surface_cloud(rock(0.6, 0.5), density=1024.0), START, 4)
    assert beside.traversable[0] and beside.max_belly[0] < 1e-9


def test_rough_ground_fails_on_residual():
    rng = np.random.default_rng(7)
    cloud = surface_cloud(lambda x, y: rng.normal(0, 0.12, x.shape))
    f = features(cloud, START, 4, max_step=np.inf)
    assert f.flags[0] & FLAG_RESIDUAL and f.residual[0] == pytest.approx(0.12, rel=0.15)


def test_noisy_flat_ground_passes():
    rng = np.random.default_rng(8)
    cloud = surface_cloud(lambda x, y: rng.normal(0, 0.01, x.shape), lo=(-6, -6), hi=(6, 6))
    poses = np.c_[rng.uniform(-3, 3, (200, 2)), rng.uniform(-np.pi, np.pi, 200)]
    f = features(cloud, poses, rng.integers(0, 9, 200))
    assert np.all(f.traversable)
    assert np.all(np.abs(f.residual - 0.01) < 0.002)


def test_curved_edge_sees_only_its_swath():
    # A wall just outside the swath of the sharpest left arc (lateral −0.40 m) is never seen; at −0.30 m it is.
    pose = np.array([0.0, 0.0, 0.0])
    kappa = LAT.curvatures[8]
    s = np.linspace(-0.3, 1.68, 200)
    for offset, seen in ((-0.40, False), (-0.30, True)):
        wall = np.c_[arc_to_world(pose, kappa, s, np.full(200, offset)), np.full(200, 0.5)]
        ground = surface_cloud(lambda x, y: 0 * x).points
        near_wall = np.min(np.hypot(*(ground[:, None, :2] - wall[None, ::10, :2]).transpose(2, 0, 1)), axis=1) < 0.03
        f = features(PointCloud(np.concatenate([ground[~near_wall], wall])), pose, 8)
        assert (f.grids[0].max() > 0.1) == seen


def test_paper_thresholds_alone_pass_a_two_wheel_radius_step_which_the_step_check_catches():
    # docs/features.md: a centred 0.2 m step tilts the fitted plane by atan(1.5 h / 2 m) and leaves an RMS
    # residual of h/4, both inside the limits, and stays below the belly clearance.
    step = surface_cloud(lambda x, y: 0.2 * (x > 0.6875))
    relaxed = features(step, START, 4, max_step=np.inf)
    assert relaxed.traversable[0]
    assert relaxed.pitch[0] == pytest.approx(np.arctan(1.5 * 0.2 / 2.0), abs=0.01)
    assert relaxed.residual[0] == pytest.approx(0.2 / 4, abs=0.003)
    assert features(step, START, 4).reasons(0) == ["step"]
