"""Wheel-trace grid: arc coordinates, cell means, interpolation, row/column order, invariance, batching."""

import numpy as np
import pytest
from features_clouds import S_START, arc_to_world, cell_centres, surface_cloud, swath_cell_cloud

from joulepath.features import EdgeBatch
from joulepath.features.grid import CELL, arc_coordinates, edge_features
from joulepath.lattice import Lattice
from joulepath.rover import default_spec
from joulepath.terrain import HeightMap, PointCloud, Terrain

LAT = Lattice()
SPEC = default_spec()
KAPPA = LAT.curvatures  # primitive id → curvature


def features(cloud, poses, prims, **kw):
    return edge_features(cloud, np.atleast_2d(poses), np.atleast_1d(prims), LAT, SPEC, **kw)


@pytest.mark.parametrize("kappa", [-1.14, -0.3, 0.0, 1e-7, 0.57, 1.14])
def test_arc_coordinates_invert_the_arc(kappa):
    rng = np.random.default_rng(1)
    s = rng.uniform(-0.5, 1.9, 500)
    d = rng.uniform(-0.375, 0.375, 500)
    pose = np.array([1.5, -2.0, 0.7])
    xy = arc_to_world(pose, kappa, s, d)
    dx, dy = xy[:, 0] - pose[0], xy[:, 1] - pose[1]
    c, sn = np.cos(pose[2]), np.sin(pose[2])
    u, v = c * dx + sn * dy, c * dy - sn * dx
    s2, d2 = arc_coordinates(u, v, np.full(500, kappa))
    np.testing.assert_allclose(s2, s, atol=1e-9)
    np.testing.assert_allclose(d2, d, atol=1e-9)


def test_cell_equals_mean_of_its_points_on_straight_and_curved_arcs():
    for prim in (4, 0, 8, 6):
        kappa = KAPPA[prim]
        pose = np.array([0.3, -0.2, 0.4])
        # Cells (row 13, lateral 2 → grid col 2) and (row 25, lateral 10 → grid col 6) get several points each.
        extra = []
        for row, lat, zs in ((13, 2, [0.01, 0.04, 0.07]), (25, 10, [-0.02, 0.03])):
            s_c, d_c = cell_centres(np.full(len(zs), row), np.full(len(zs), lat))
            jitter = np.linspace(-0.02, 0.02, len(zs))
            xy = arc_to_world(pose, kappa, s_c + jitter, d_c - jitter)
            extra.append(np.c_[xy, zs])
        # Every other cell holds one point at its centre, at z = 0.
        pts, _, _ = swath_cell_cloud(pose, kappa, lambda s, d: np.zeros_like(s))
        idx = np.arange(384)
        drop = ((idx // 12 == 13) & (idx % 12 == 2)) | ((idx // 12 == 25) & (idx % 12 == 10))
        cloud = PointCloud(np.concatenate([pts[~drop]] + extra))
        f = features(cloud, pose, prim, max_step=np.inf)
        absolute = f.grids[0].astype(np.float64) + f.reference_z[0]
        assert absolute[13, 2] == pytest.approx(np.mean([0.01, 0.04, 0.07]), abs=1e-6)
        assert absolute[25, 6] == pytest.approx(np.mean([-0.02, 0.03]), abs=1e-6)
        others = np.ones((32, 8), bool)
        others[13, 2] = others[25, 6] = False
        np.testing.assert_allclose(absolute[others], 0.0, atol=1e-6)
        assert f.coverage[0] == 1.0 and f.n_points[0] == 382 + 5


def test_holes_are_filled_linearly_along_travel_and_across_when_a_column_is_empty():
    pose = np.array([0.0, 0.0, 0.0])
    # A plane tilted along travel and across: cell means at the centres are exact plane values.
    plane = lambda s, d: 0.08 * s + 0.05 * d + 0.3  # noqa: E731
    pts, s, d = swath_cell_cloud(pose, 0.0, plane)
    row, lat = np.arange(384) // 12, np.arange(384) % 12
    hole = ((lat == 2) & (row >= 10) & (row <= 13)) | ((lat == 9) & (row <= 2))  # interior run and a start run
    empty_column = lat == 1  # a whole column of the left band
    f = features(PointCloud(pts[~(hole | empty_column)]), pose, 4, max_step=np.inf)
    assert f.traversable[0]
    r, c = np.meshgrid(np.arange(32), np.r_[0:4, 8:12], indexing="ij")
    sc, dc = cell_centres(r, c)
    expect = plane(sc, dc) - f.reference_z[0]
    # Interior holes: exactly linear. Start-of-column holes take the first known value (constant extrapolation).
    interior = np.ones((32, 8), bool)
    interior[0:3, 5] = False
    np.testing.assert_allclose(f.grids[0][interior], expect[interior], atol=1e-6)
    np.testing.assert_allclose(f.grids[0][0:3, 5], expect[3, 5], atol=1e-6)
    assert f.coverage[0] == pytest.approx(1 - (4 + 3 + 32) / 256)


def test_reference_is_the_plane_height_at_the_start_pivot():
    pose = np.array([0.5, 0.5, 0.3])
    cloud = surface_cloud(lambda x, y: 0.1 * x - 0.05 * y + 2.0)
    f = features(cloud, pose, 4)
    assert f.reference_z[0] == pytest.approx(0.1 * 0.5 - 0.05 * 0.5 + 2.0, abs=1e-5)


def test_rows_follow_the_direction_of_travel_on_a_ramp():
    cloud = surface_cloud(lambda x, y: 0.15 * x)
    for prim in (3, 4, 5):  # gentle arcs keep moving along +x over the whole swath
        g = features(cloud, [0.0, 0.0, 0.0], prim).grids[0]
        assert np.all(np.diff(g.mean(axis=1)) > 0), prim
        assert g[0].mean() < 0 < g[-1].mean()  # rear of start below the pivot, front at the end above it
        g_back = features(cloud, [0.0, 0.0, np.pi], prim).grids[0]
        assert np.all(np.diff(g_back.mean(axis=1)) < 0), prim


@pytest.mark.parametrize("prim", [0, 2, 4, 6, 8])
@pytest.mark.parametrize("side", [+1, -1])
def test_bump_lands_in_expected_row_and_band(prim, side):
    kappa = KAPPA[prim]
    pose = np.array([-0.4, 0.3, -0.6])
    row, lat = 21, (2 if side > 0 else 10)  # lateral cell 2 = left band col 2; cell 10 = right band col 6
    s_b, d_b = cell_centres(row, lat)
    centre = arc_to_world(pose, kappa, np.array([s_b]), np.array([d_b]))[0]
    bump = lambda x, y: 0.05 * (np.hypot(x - centre[0], y - centre[1]) < 0.02)  # noqa: E731
    f = features(surface_cloud(bump, density=4096.0), pose, prim)
    g = f.grids[0]
    r, c = np.unravel_index(np.argmax(g), g.shape)
    assert (r, c) == (row, 2 if side > 0 else 6)
    assert g[r, c] > 0.005  # the 2 cm bump covers about a third of the 6.25 cm cell
    # The bump is seen only in that band.
    other = slice(4, 8) if side > 0 else slice(0, 4)
    assert np.abs(g[:, other]).max() < 1e-3


def test_translation_and_rotation_invariance():
    wave = lambda x, y: 0.05 * np.sin(1.3 * x) * np.cos(0.9 * y) + 0.02 * x  # noqa: E731
    cloud = surface_cloud(wave, lo=(-5, -5), hi=(5, 5), seed=3)
    rng = np.random.default_rng(4)
    poses = np.c_[rng.uniform(-2, 2, (50, 2)), rng.uniform(-np.pi, np.pi, 50)]
    prims = rng.integers(0, 9, 50)
    ref = features(cloud, poses, prims)
    shift = np.array([1234.5, -678.25, 310.0])
    moved = features(PointCloud(cloud.points + shift), poses + np.r_[shift[:2], 0.0], prims)
    a = 0.8
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    pts = cloud.points.copy()
    pts[:, :2] = pts[:, :2] @ rot.T
    rposes = np.c_[poses[:, :2] @ rot.T, poses[:, 2] + a]
    turned = features(PointCloud(pts), rposes, prims)
    for other in (moved, turned):
        # Float32 rounding may move a point lying on a cell border into the neighbour cell: compare robustly.
        diff = np.abs(other.grids - ref.grids)
        assert np.median(diff) < 1e-6 and diff.max() < 5e-3
        np.testing.assert_allclose(other.pitch, ref.pitch, atol=1e-5)
        np.testing.assert_allclose(other.roll, ref.roll, atol=1e-5)
        np.testing.assert_allclose(other.residual, ref.residual, atol=1e-5)
        assert np.all(np.abs(other.n_points - ref.n_points) <= 2)
    np.testing.assert_allclose(moved.reference_z, ref.reference_z + shift[2], atol=1e-4)


def test_thousands_of_edges_in_one_call_equal_per_edge_calls():
    cloud = surface_cloud(lambda x, y: 0.04 * np.sin(2 * x) + 0.03 * np.cos(3 * y), lo=(-6, -6), hi=(6, 6))
    rng = np.random.default_rng(5)
    n = 3000
    poses = np.c_[rng.uniform(-5, 5, (n, 2)), rng.uniform(-4, 4, n)]
    prims = rng.integers(0, 9, n)
    big = features(cloud, poses, prims)
    small = features(cloud, poses, prims, chunk=7)
    for name in ("grids", "pitch", "roll", "residual", "n_points", "flags", "reference_z"):
        np.testing.assert_array_equal(getattr(big, name), getattr(small, name), err_msg=name)
    for i in rng.choice(n, 25, replace=False):
        one = features(cloud, poses[i], prims[i])
        np.testing.assert_array_equal(one.grids[0], big.grids[i])
        assert one.pitch[0] == big.pitch[i] and one.flags[0] == big.flags[i]
    # Off the map the edge reports no data, with a finite grid.
    assert big.grids.dtype == np.float32 and np.all(np.isfinite(big.grids))
    assert np.any(~big.traversable)


def test_edges_outside_the_cloud_have_no_data_and_finite_grids():
    cloud = surface_cloud(lambda x, y: 0 * x, lo=(0, 0), hi=(3, 3))
    f = features(cloud, [[10.0, 10.0, 0.0], [2.5, 1.5, 0.0], [0.5, 1.5, 0.0]], [4, 4, 4])
    assert list(f.traversable) == [False, False, True]
    assert f.reasons(0) == ["no_data"] and f.reasons(1) == ["no_data"]
    assert f.n_points[0] == 0 and np.all(f.grids[0] == 0)
    nowhere = features(cloud, [[10.0, 10.0, 0.0], [-20.0, 5.0, 1.0]], [0, 8])  # no candidate point at all
    assert not nowhere.traversable.any() and np.all(nowhere.grids == 0) and np.all(nowhere.n_points == 0)
    assert np.all(np.isnan(nowhere.reference_z))


def test_point_on_the_turning_centre_is_harmless():
    pose = np.array([0.0, 0.0, 0.0])
    ground = surface_cloud(lambda x, y: 0 * x).points
    centre = np.array([[0.0, 1.0 / KAPPA[8], 5.0], [0.0, 1.0 / KAPPA[0], 5.0]])  # tall spikes on both centres
    with np.errstate(all="raise"):
        f = features(PointCloud(np.concatenate([ground, centre])), [pose, pose], [8, 0])
    assert np.all(f.traversable) and np.abs(f.grids).max() < 1e-6


def test_edge_batch_features_and_grids():
    cloud = surface_cloud(lambda x, y: 0.1 * x)
    hm = HeightMap(np.zeros((10, 10)), 1.0, (-5.0, -5.0))
    batch = EdgeBatch(np.zeros((9, 3)), np.arange(9), Terrain(cloud, hm))
    assert batch.grids.shape == (9, 32, 8) and batch.grids.dtype == np.float32
    assert batch.features is batch.features  # computed once
    np.testing.assert_allclose(batch.features.pitch[4], np.arctan(0.1), atol=1e-4)
    assert S_START == -SPEC.geometry.wheelbase / 2 and CELL * 32 == LAT.length + SPEC.geometry.wheelbase


def test_cloud_preparation_is_cached_per_object_and_released():
    import gc
    import pickle

    from joulepath.features import grid

    cloud = surface_cloud(lambda x, y: 0 * x, lo=(0, 0), hi=(2, 2))
    assert grid.cloud_data(cloud) is grid.cloud_data(cloud)
    assert len(pickle.dumps(cloud)) < 1.2 * cloud.points.nbytes  # the cache does not travel with the cloud
    key = id(cloud)
    del cloud
    gc.collect()
    assert key not in grid._CACHE
    # A plain array works too (prepared per call) and gives the same features as its PointCloud.
    pts = surface_cloud(lambda x, y: 0.1 * x).points
    a = features(pts, [0.0, 0.0, 0.3], 2)
    b = features(PointCloud(pts), [0.0, 0.0, 0.3], 2)
    np.testing.assert_array_equal(a.grids, b.grids)


def test_take_and_concatenate():
    cloud = surface_cloud(lambda x, y: 0.05 * x * y)
    poses = np.c_[np.linspace(-1, 1, 6), np.zeros(6), np.linspace(0, 3, 6)]
    f = features(cloud, poses, np.arange(6))
    g = type(f).concatenate([f.take(np.arange(3)), f.take(np.arange(3, 6))])
    for name in ("grids", "pitch", "flags", "reference_z", "max_belly"):
        np.testing.assert_array_equal(getattr(g, name), getattr(f, name))
    assert len(f.take(f.traversable)) == int(f.traversable.sum())
