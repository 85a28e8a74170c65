import numpy as np
import pytest

from joulepath.terrain import PointCloud
from joulepath.terrain.arcs import arc_coordinates, arc_poses

CURVATURES = np.linspace(-1.14, 1.14, 9)  # the lattice's 9 arcs [1/m] (DESIGN.md), without importing the lattice


def test_bounds_density_recentre():
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(0, 10, (25600, 2)), rng.normal(size=25600)] + [500000.0, 4e6, 100.0]
    pc = PointCloud(pts, crs="EPSG:32611")
    assert pc.bounds[0] >= 500000.0 and pc.bounds[2] <= 500010.0
    assert pc.density() == pytest.approx(256.0, rel=0.01)  # 10 × 10 m² fully covered
    local = pc.recentred()
    assert abs(local.points[:, 0].mean()) < 0.1 and abs(local.points[:, 1].mean()) < 0.1
    np.testing.assert_array_equal(local.points[:, 2], pts[:, 2])
    np.testing.assert_allclose(local.restored().points, pts, rtol=0, atol=1e-9)
    assert local.crs == "EPSG:32611"


def test_arc_coordinates_of_points_built_from_arc_coordinates():
    rng = np.random.default_rng(1)
    m = 500
    poses = np.c_[rng.uniform(-5, 5, (m, 2)), rng.uniform(-np.pi, np.pi, m)]
    k = rng.uniform(-1.14, 1.14, m)
    k[:5] = 0.0
    k[5:10] = 1e-14
    s = rng.uniform(-0.5, 2.0, m)
    lat = rng.uniform(-0.4, 0.4, m)
    foot = np.stack([arc_poses(poses[i : i + 1], k[i : i + 1], s[i : i + 1])[0, 0] for i in range(m)])
    xy = foot[:, :2] + lat[:, None] * np.c_[-np.sin(foot[:, 2]), np.cos(foot[:, 2])]
    s2, lat2 = arc_coordinates(xy, poses, k, 0.75)
    np.testing.assert_allclose(s2, s, atol=1e-9)
    np.testing.assert_allclose(lat2, lat, atol=1e-9)


@pytest.mark.parametrize("case", ["random", "sharpest-turns-near-edges"])
def test_band_query_matches_brute_force(case):
    rng = np.random.default_rng(2)
    pts = np.c_[rng.uniform(0, 12, (60000, 2)), rng.normal(size=60000)]
    pc = PointCloud(pts)
    m = 70  # > 64: exercises the chunked path
    if case == "random":
        poses = np.c_[rng.uniform(2, 10, (m, 2)), rng.uniform(-np.pi, np.pi, m)]
        prim = rng.integers(0, 9, m)
    else:  # bands that leave the cloud, on the tightest arcs (outer edge stretched by 1 + |k|·w)
        poses = np.c_[rng.uniform(-0.5, 12.5, (m, 2)), rng.uniform(-np.pi, np.pi, m)]
        prim = rng.choice([0, 8], m)
    k = CURVATURES[prim]
    hits = pc.query_band(poses, k, 2.0, 0.375, start=-0.3125)
    assert np.all(np.diff(hits.band_idx) >= 0)
    for b in range(m):
        s, d = arc_coordinates(pts[:, :2], np.repeat(poses[b : b + 1], len(pts), 0), np.full(len(pts), k[b]), 0.6875)
        truth = np.flatnonzero((np.abs(d) <= 0.375) & (s >= -0.3125) & (s <= 1.6875))
        got = hits.point_idx[hits.band_idx == b]
        np.testing.assert_array_equal(np.sort(got), truth)
    if case == "random":  # 2 m × 0.75 m at ~416 pts/m²: about 625 points per band
        assert len(hits.point_idx) / m == pytest.approx(60000 / 144 * 1.5, rel=0.1)
