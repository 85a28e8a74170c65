"""The raster path (`raster_features`) against the exact path and against analytic surfaces."""

import numpy as np
import pytest
from features_clouds import surface_cloud

from joulepath.features import EdgeBatch
from joulepath.features.grid import FLAG_BELLY, FLAG_NO_DATA, FLAG_PITCH, FLAG_ROLL, FLAG_STEP, edge_features
from joulepath.features.raster import cloud_raster, raster_features
from joulepath.lattice import Lattice
from joulepath.rover import default_spec
from joulepath.terrain import HeightMap, PointCloud, Terrain

LAT = Lattice()
SPEC = default_spec()
START = np.array([[0.0, 0.0, 0.0]])


def fast(cloud, poses, prims, **kw):
    return raster_features(cloud, np.atleast_2d(poses), np.atleast_1d(prims), LAT, SPEC, **kw)


def smooth_terrain(seed: int):
    """z(x, y): four random sinusoids, wavelengths 1.5–8 m, amplitudes ≤ 0.15 m (slopes ≤ ~20°)."""
    rng = np.random.default_rng(seed)
    k = rng.uniform(2 * np.pi / 8, 2 * np.pi / 1.5, 4)
    th = rng.uniform(0, np.pi, 4)
    ph = rng.uniform(0, 2 * np.pi, 4)
    amp = rng.uniform(0.02, 0.15, 4) / np.maximum(k, 1.0)
    return lambda x, y: sum(
        a * np.sin(kk * (np.cos(t) * x + np.sin(t) * y) + p) for a, kk, t, p in zip(amp, k, th, ph, strict=True)
    )


@pytest.mark.parametrize(("seed", "sub"), [(0, 1), (1, 1), (2, 1), (0, 2)])
def test_raster_grids_match_the_exact_path_on_random_smooth_terrains(seed, sub):
    cloud = surface_cloud(smooth_terrain(seed), lo=(-6, -6), hi=(6, 6), seed=seed)
    rng = np.random.default_rng(seed)
    poses = np.c_[rng.uniform(-3, 3, (300, 2)), rng.uniform(-np.pi, np.pi, 300)]
    prims = rng.integers(0, 9, 300)
    ex = edge_features(cloud, poses, prims, LAT, SPEC)
    ra = fast(cloud, poses, prims, sub=sub)
    d = ra.grids.astype(np.float64) - ex.grids
    # docs/features.md: on smooth ground at 256 pts/m² grid RMS < 5 mm, every cell within 6 cm (measured 2.3–4.1 mm,
    # ≤ 4.4 cm); plane angles within 1° (measured ≤ 0.35° pitch, ≤ 0.77° roll); same verdicts.
    assert np.sqrt(np.mean(d**2)) < 0.005 and np.abs(d).max() < 0.06
    assert np.degrees(np.abs(ra.pitch - ex.pitch)).max() < 1.0
    assert np.degrees(np.abs(ra.roll - ex.roll)).max() < 1.0
    assert np.abs(ra.reference_z - ex.reference_z).max() < 0.015
    np.testing.assert_allclose(ra.n_points, ex.n_points, rtol=0.1)
    assert np.array_equal(ra.traversable, ex.traversable)


@pytest.mark.parametrize(("prim", "sub"), [(0, 1), (4, 1), (7, 1), (7, 2)])
def test_raster_plane_gives_the_ramps_analytic_pitch_and_roll(prim, sub):
    alpha, beta = np.radians(12.0), 0.4  # 12° steepest slope rising towards azimuth beta
    g = np.tan(alpha)
    cloud = surface_cloud(lambda x, y: g * (np.cos(beta) * x + np.sin(beta) * y), seed=2)
    yaws = np.linspace(-np.pi, np.pi, 12, endpoint=False)
    f = fast(cloud, np.c_[np.zeros((12, 2)), yaws], np.full(12, prim), sub=sub)
    chord = yaws + LAT.curvatures[prim] * LAT.length / 2
    fwd, left = g * np.cos(beta - chord), g * np.sin(beta - chord)
    # The plane is fitted to the moments of the sampled cells' own points: exact on a plane (float32 cloud storage).
    np.testing.assert_allclose(f.pitch, np.arctan(fwd), atol=1e-6)
    np.testing.assert_allclose(f.roll, np.arctan2(left, np.sqrt(1 + fwd**2)), atol=1e-6)
    assert np.all(f.residual < 1e-6) and np.all(f.traversable)


def test_raster_flags_steep_ramps_side_slopes_steps_rocks_and_missing_data():
    assert fast(surface_cloud(lambda x, y: np.tan(np.radians(30)) * x), START, 4).flags[0] & FLAG_PITCH
    assert fast(surface_cloud(lambda x, y: np.tan(np.radians(24)) * y), START, 4).flags[0] == FLAG_ROLL
    step = fast(surface_cloud(lambda x, y: 0.15 * (x > 0.7)), START, 4)
    assert step.flags[0] & FLAG_STEP and step.max_step[0] == pytest.approx(0.15, abs=0.01)
    assert fast(surface_cloud(lambda x, y: 0.03 * (x > 0.7)), START, 4).traversable[0]
    rock = fast(surface_cloud(lambda x, y: 0.16 * (np.hypot(x - 0.6, y) < 0.04), density=1024.0), START, 4)
    assert rock.flags[0] == FLAG_BELLY and rock.max_belly[0] == pytest.approx(0.16, abs=0.01)
    pts = surface_cloud(lambda x, y: 0 * x).points
    assert fast(PointCloud(pts[pts[:, 0] < 0.8]), START, 4).flags[0] == FLAG_NO_DATA
    off_map = fast(PointCloud(pts), [[100.0, 100.0, 0.0]], 4)  # far off the raster: no point at all
    assert off_map.flags[0] & FLAG_NO_DATA and off_map.n_points[0] == 0 and np.all(off_map.grids == 0)


def test_raster_residual_and_cell_means_are_point_statistics():
    rng = np.random.default_rng(8)
    cloud = surface_cloud(lambda x, y: rng.normal(0, 0.01, x.shape), lo=(-6, -6), hi=(6, 6))
    poses = np.c_[rng.uniform(-3, 3, (200, 2)), rng.uniform(-np.pi, np.pi, 200)]
    f = fast(cloud, poses, rng.integers(0, 9, 200))
    assert np.all(f.traversable) and np.all(np.abs(f.residual - 0.01) < 0.002)


def test_edge_batch_feature_path_selects_the_raster_and_it_is_built_once_per_cloud():
    hm = HeightMap(np.zeros((64, 64)), origin=(-2.0, -2.0), resolution=0.0625)
    terrain = Terrain.from_heightmap(hm, seed=0)
    poses, prims = np.array([[0.0, 0.0, 0.3], [0.1, -0.2, 1.0]]), np.array([2, 6])
    batch = EdgeBatch(poses, prims, terrain, LAT, SPEC, feature_path="raster")
    ref = raster_features(terrain.cloud, poses, prims, LAT, SPEC)
    np.testing.assert_array_equal(batch.grids, ref.grids)
    np.testing.assert_array_equal(batch.features.residual, ref.residual)
    assert cloud_raster(terrain.cloud) is cloud_raster(terrain.cloud)
    with pytest.raises(ValueError, match="feature_path"):
        EdgeBatch(poses, prims, terrain, LAT, SPEC, feature_path="fast")
