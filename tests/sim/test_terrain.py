"""The heightfield MuJoCo collides with is the HeightMap: heights checked with mj_ray."""

import mujoco
import numpy as np
import pytest

from joulepath.sim import Simulator
from joulepath.sim.terrain import fill_nans, height, hfield_for, on_map
from joulepath.terrain.heightmap import HeightMap


@pytest.fixture(scope="module")
def rough():
    rng = np.random.default_rng(3)
    z = rng.normal(0.0, 0.05, (41, 57)) + 0.3  # 57 columns (x) × 41 rows (y), not square, offset origin
    z[5, 7] = np.nan
    return HeightMap(z, 0.1, (10.0, -3.0))


def _ray_height(sim: Simulator, x: float, y: float) -> float:
    m = sim.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "terrain")
    geomid = np.array([-1], dtype=np.int32)
    top = 10.0
    dist = mujoco.mj_ray(m, d, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]), None, 1, -1, geomid)
    assert geomid[0] == gid
    return top - dist


def test_ray_heights_match_grid_samples(rough):
    sim = Simulator(rough, nthread=0)
    zf = fill_nans(rough.z)
    for i, j in [(0, 0), (40, 56), (13, 29), (40, 0), (0, 56), (22, 3)]:
        x, y = rough.origin[0] + j * rough.resolution, rough.origin[1] + i * rough.resolution
        # Nudge samples on the map's border 1 µm inwards (a ray exactly on the boundary may miss).
        x += 1e-6 * (j == 0) - 1e-6 * (j == 56)
        y += 1e-6 * (i == 0) - 1e-6 * (i == 40)
        assert _ray_height(sim, x, y) == pytest.approx(zf[i, j], abs=1e-4)
    sim.close()


def test_ray_heights_match_bilinear_on_a_plane():
    # On a plane MuJoCo's triangles and the bilinear look-up agree everywhere, not only at the samples.
    ny, nx = 30, 40
    X, Y = np.meshgrid(np.arange(nx) * 0.0625, np.arange(ny) * 0.0625)
    hm = HeightMap(0.2 * X - 0.1 * Y + 1.0, 0.0625, (-1.0, 2.0))
    sim = Simulator(hm, nthread=0)
    rng = np.random.default_rng(0)
    xs = rng.uniform(-0.9, -1.0 + 0.0625 * (nx - 1) - 0.1, 10)
    ys = rng.uniform(2.1, 2.0 + 0.0625 * (ny - 1) - 0.1, 10)
    zf = fill_nans(hm.z)
    for x, y in zip(xs, ys, strict=True):
        assert _ray_height(sim, x, y) == pytest.approx(height(hm, zf, x, y), abs=1e-5)
    sim.close()


def test_nan_fill_and_map_mask(rough):
    zf = fill_nans(rough.z)
    assert np.isfinite(zf).all()
    neighbours = rough.z[4:7, 6:9][np.isfinite(rough.z[4:7, 6:9])]
    assert zf[5, 7] in neighbours
    x0, y0 = rough.origin
    assert not on_map(rough, x0 + 7 * 0.1, y0 + 5 * 0.1)  # the NaN cell is off the map
    assert on_map(rough, x0 + 8 * 0.1, y0 + 5 * 0.1)
    assert not on_map(rough, x0 - 0.01, y0 + 1.0)
    assert not on_map(rough, x0 + 5.61, y0 + 1.0)


def test_hfield_scaling(rough):
    hf, data = hfield_for(rough)
    assert (hf.nrow, hf.ncol) == rough.shape
    assert data.min() == 0.0 and data.max() == pytest.approx(1.0)
    assert hf.size[0] == pytest.approx(0.5 * 56 * 0.1) and hf.size[1] == pytest.approx(0.5 * 40 * 0.1)
    assert hf.pos[2] == pytest.approx(np.nanmin(rough.z))
