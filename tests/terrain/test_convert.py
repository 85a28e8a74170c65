import numpy as np
import pytest

from joulepath.errors import TerrainFileError
from joulepath.terrain import HeightMap, PointCloud, auto_resolution, rasterise, sample_cloud


def smooth_map(res=0.0625, n=160):
    x = res * np.arange(n)
    xx, yy = np.meshgrid(x, x)
    return HeightMap(0.15 * np.sin(xx / 1.5) + 0.1 * np.cos(yy / 2.0) + 0.05 * xx, res)


def test_sample_density_bounds_and_determinism():
    hm = smooth_map()
    c = sample_cloud(hm, density=256.0, noise=0.0, seed=3)
    area = (159 * 0.0625) ** 2
    assert len(c) == round(256 * area)
    xmin, ymin, xmax, ymax = c.bounds
    assert xmin >= 0 and ymin >= 0 and xmax <= 159 * 0.0625 and ymax <= 159 * 0.0625
    np.testing.assert_allclose(c.points[:, 2], hm.height(c.points[:, 0], c.points[:, 1]), atol=1e-12)
    again = sample_cloud(hm, density=256.0, noise=0.0, seed=3)
    assert c.points.tobytes() == again.points.tobytes()
    assert sample_cloud(hm, density=256.0, seed=4).points.tobytes() != c.points.tobytes()


def test_noise_has_requested_sigma():
    hm = smooth_map()
    c = sample_cloud(hm, density=256.0, noise=0.02, seed=0)
    resid = c.points[:, 2] - hm.height(c.points[:, 0], c.points[:, 1])
    assert np.std(resid) == pytest.approx(0.02, rel=0.02)
    assert abs(np.mean(resid)) < 0.0005


def test_rasterise_sample_rasterise_within_noise():
    hm = smooth_map()
    sigma = 0.02
    r1 = rasterise(sample_cloud(hm, 1024.0, noise=sigma, seed=0), 0.0625)
    assert r1.shape == hm.shape and r1.origin == hm.origin
    r2 = rasterise(sample_cloud(r1, 1024.0, noise=sigma, seed=1), 0.0625)
    # 1024 pts/m² = 4 points per cell on average: each cell mean carries noise ≈ σ/2 plus a sub-cell
    # sampling term (|∇z| ≤ 0.2 over ±3 cm) and the first pass's error; bounded by σ per pass.
    for r in (r1, r2):
        rmse = np.sqrt(np.mean((r.z - hm.z) ** 2))
        assert rmse < sigma
    assert np.sqrt(np.mean((r2.z - hm.z) ** 2)) > 0.2 * sigma  # the noise is really there


def test_rasterise_is_exact_cell_mean_and_fills_holes_linearly():
    # Points exactly at cell centres of a plane, every third cell removed: holes interpolated exactly.
    res = 0.5
    x, y = np.meshgrid(res * np.arange(30), res * np.arange(20))
    z = 0.4 * x - 0.1 * y
    keep = (np.arange(x.size) % 3) != 1
    pts = np.c_[x.ravel(), y.ravel(), z.ravel()][keep]
    dup = pts + [0.1, -0.1, 0.02]  # a second point per cell 2 cm higher: the cell mean is +1 cm
    hm = rasterise(PointCloud(np.r_[pts, dup]), res)
    np.testing.assert_allclose(hm.z, z + 0.01 * np.ones_like(z), atol=1e-9)


def test_sparse_cloud_raises_clear_error():
    rng = np.random.default_rng(0)
    pc = PointCloud(np.c_[rng.uniform(0, 10, (200, 2)), np.zeros(200)])
    with pytest.raises(TerrainFileError, match="too sparse to rasterise at 0.0625 m"):
        rasterise(pc, 0.0625)
    assert rasterise(pc, 1.0, min_coverage=0.5).shape == (11, 11)


def test_auto_resolution():
    assert auto_resolution(256.0) == 0.0625
    assert auto_resolution(11.0) == 0.5


def test_terrain_bundle_constructors():
    from joulepath.terrain import Terrain

    hm = smooth_map()
    t = Terrain.from_heightmap(hm, density=64.0, noise=0.01, seed=2, name="s")
    assert t.heightmap is hm and t.name == "s"
    assert len(t.cloud) == round(64.0 * (159 * 0.0625) ** 2)
    back = Terrain.from_cloud(sample_cloud(hm, 1024.0, seed=0))
    assert back.heightmap.resolution == 0.0625 and back.heightmap.shape == hm.shape
    assert np.sqrt(np.mean((back.heightmap.z - hm.z) ** 2)) < 0.01
