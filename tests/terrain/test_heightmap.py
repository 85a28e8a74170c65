import numpy as np
import pytest

from joulepath.errors import TerrainFileError
from joulepath.terrain import HeightMap
from joulepath.terrain.heightmap import bilinear_height


def plane_map(a=0.3, b=-0.2, c=1.0, shape=(40, 50), res=0.25, origin=(2.0, -3.0)):
    y = origin[1] + res * np.arange(shape[0])
    x = origin[0] + res * np.arange(shape[1])
    xx, yy = np.meshgrid(x, y)
    return HeightMap(a * xx + b * yy + c, res, origin)


def test_bilinear_is_exact_on_a_plane_and_any_shape():
    hm = plane_map()
    rng = np.random.default_rng(0)
    x = rng.uniform(2.0, 2.0 + 49 * 0.25, size=(3, 4, 5))
    y = rng.uniform(-3.0, -3.0 + 39 * 0.25, size=(3, 4, 5))
    np.testing.assert_allclose(hm.height(x, y), 0.3 * x - 0.2 * y + 1.0, atol=1e-12)
    gx, gy = hm.gradient(x, y)
    assert gx.shape == (3, 4, 5)
    np.testing.assert_allclose(gx, 0.3, atol=1e-12)
    np.testing.assert_allclose(gy, -0.2, atol=1e-12)


def test_bilinear_interpolates_cell_corners_and_nan_outside():
    z = np.array([[0.0, 1.0], [2.0, 7.0]])
    hm = HeightMap(z, 2.0, (10.0, 20.0))
    # Centre of the cell: mean of the four corners; the bounds themselves are inside.
    assert hm.height(11.0, 21.0) == pytest.approx(2.5)
    assert hm.height(12.0, 22.0) == pytest.approx(7.0)
    # dz/dx at y = 21 m: mean of the two row slopes (1/2 and 5/2 per metre).
    assert hm.gradient(11.0, 21.0)[0] == pytest.approx(1.5)
    assert np.isnan(hm.height(9.99, 21.0)) and np.isnan(hm.height(11.0, 22.01))
    assert np.isnan(hm.gradient(13.0, 21.0)[1])



def test_bilinear_height_clamps_to_the_nearest_point_of_the_extent():
    # Plane z = 0.3 x − 0.2 y + 1 on x ∈ [2, 14.25], y ∈ [−3, 6.75]: outside, clamp reads the plane at the
    # query's coordinates clipped into that rectangle; the NaN mode gives NaN there and agrees inside.
    hm = plane_map()
    x = np.array([0.0, 20.0, 5.0, -1.0, 7.3])
    y = np.array([0.0, 1.0, 9.0, -8.0, 2.2])
    xc, yc = np.clip(x, 2.0, 14.25), np.clip(y, -3.0, 6.75)
    got = bilinear_height(hm.z, hm.origin, hm.resolution, x, y, clamp=True, nodata=False)
    np.testing.assert_allclose(got, 0.3 * xc - 0.2 * yc + 1.0, atol=1e-12)
    free = bilinear_height(hm.z, hm.origin, hm.resolution, x, y)
    assert np.isnan(free[:4]).all() and free[4] == pytest.approx(got[4], abs=1e-15)


def test_bilinear_height_nodata_weights_and_broadcasting():
    z = np.array([[0.0, 1.0, np.nan], [2.0, 7.0, 4.0]])
    # On the segment between two valid centres next to the NaN corner: defined when NaN-aware, NaN otherwise.
    on_line = bilinear_height(z, (0.0, 0.0), 1.0, 1.5, 1.0)
    assert on_line == pytest.approx(5.5)
    assert np.isnan(bilinear_height(z, (0.0, 0.0), 1.0, 1.5, 1.0, nodata=False))
    assert np.isnan(bilinear_height(z, (0.0, 0.0), 1.0, 1.5, 0.5))  # the NaN corner has weight 1/4
    # A scalar x against a (2, 3) y broadcasts; heights along x = 0.5 vary linearly in y from 0.5 to 4.5.
    y = np.array([[0.0, 0.25, 0.5], [0.75, 1.0, 1.0]])
    np.testing.assert_allclose(bilinear_height(z, (0.0, 0.0), 1.0, 0.5, y), 0.5 + 4.0 * y, atol=1e-15)


@pytest.mark.parametrize("policy", ["linear", "nearest"])
def test_fill_policies(policy):
    hm = plane_map()
    z = hm.z.copy()
    rng = np.random.default_rng(1)
    z[rng.random(z.shape) < 0.3] = np.nan
    z[10:20, 15:30] = np.nan
    holes = np.isnan(z)
    filled = HeightMap(z, hm.resolution, hm.origin).filled(policy)
    assert np.isfinite(filled.z).all()
    np.testing.assert_array_equal(filled.z[~holes], hm.z[~holes])
    err = np.abs(filled.z - hm.z)
    if policy == "linear":  # exact on a plane wherever a row or column brackets the hole
        assert np.percentile(err[holes], 95) < 1e-12
        assert err.max() <= 0.36 * 0.25 * 2  # the rest: nearest of an unbracketed border cell
    else:  # nearest valid cell: within the hole's radius times the slope
        assert err.max() <= 0.36 * 0.25 * 8


def test_fill_raise_and_all_nan():
    z = np.ones((3, 3))
    z[1, 1] = np.nan
    with pytest.raises(TerrainFileError, match="1 no-data"):
        HeightMap(z, 1.0).filled("raise")
    with pytest.raises(TerrainFileError, match="no cell with data"):
        HeightMap(np.full((3, 3), np.nan), 1.0).filled("nearest")


def test_crop_resample_recentre():
    hm = plane_map()
    c = hm.crop(3.0, -2.0, 5.0, 0.0)
    assert c.bounds == pytest.approx((3.0, -2.0, 5.0, 0.0))
    np.testing.assert_allclose(c.height(4.1, -1.3), hm.height(4.1, -1.3), atol=1e-12)
    r = hm.resample(0.1)
    assert r.resolution == 0.1 and r.origin == hm.origin
    np.testing.assert_allclose(r.z, 0.3 * (r.x[None, :]) - 0.2 * r.y[:, None] + 1.0, atol=1e-12)
    local = hm.recentred()
    xmin, ymin, xmax, ymax = local.bounds
    assert (xmin + xmax) / 2 == pytest.approx(0.0) and (ymin + ymax) / 2 == pytest.approx(0.0)
    assert local.offset[:2] == pytest.approx((2.0 + 49 * 0.125, -3.0 + 39 * 0.125))
    back = local.restored()
    assert back.origin == pytest.approx(hm.origin) and np.array_equal(back.z, hm.z)


def test_slope_and_roughness_of_plane_and_of_known_bumps():
    hm = plane_map(a=np.tan(np.radians(20.0)), b=0.0)
    st = hm.stats()
    assert np.degrees(st.slope_mean) == pytest.approx(20.0, abs=1e-9)
    assert st.roughness_mean < 1e-9
    # White noise of σ on a flat map: the residual of a 9×9-cell plane fit has RMS σ·sqrt(1 - 3/81).
    rng = np.random.default_rng(2)
    noisy = HeightMap(rng.normal(0, 0.01, (200, 200)), 0.0625)
    rough = noisy.roughness(0.5)[10:-10, 10:-10]
    assert np.mean(rough**2) ** 0.5 == pytest.approx(0.01 * np.sqrt(1 - 3 / 81), rel=0.03)


def test_roughness_next_to_nodata_is_local():
    rng = np.random.default_rng(3)
    z = rng.normal(0, 0.01, (60, 60))
    z[30, 30] = np.nan
    rough = HeightMap(z, 0.0625).roughness(0.5)  # 9 × 9 windows
    assert np.isnan(rough[26:35, 26:35]).all()
    assert np.isfinite(rough[:25]).all() and np.isfinite(rough[:, 36:]).all()
    clean = HeightMap(np.where(np.isnan(z), 0.0, z), 0.0625).roughness(0.5)
    np.testing.assert_allclose(rough[:20], clean[:20], atol=1e-6)  # same plane fits away from the hole


def test_gradient_is_the_derivative_of_height():
    rng = np.random.default_rng(4)
    hm = HeightMap(rng.normal(0, 0.1, (30, 40)), 0.125, (-1.0, 2.0))
    x = rng.uniform(-0.9, -1.0 + 38.9 * 0.125, 500)
    y = rng.uniform(2.1, 2.0 + 28.9 * 0.125, 500)
    h = 1e-6  # inside one cell almost surely: the bilinear patch is smooth there
    gx, gy = hm.gradient(x, y)
    fx = (hm.height(x + h, y) - hm.height(x - h, y)) / (2 * h)
    fy = (hm.height(x, y + h) - hm.height(x, y - h)) / (2 * h)
    np.testing.assert_allclose(gx, fx, atol=1e-6)
    np.testing.assert_allclose(gy, fy, atol=1e-6)
