import time

import numpy as np
import pytest

from joulepath.errors import JoulepathError
from joulepath.terrain import families
from joulepath.terrain.families import (
    FAMILIES,
    RANGES,
    RampsParams,
    family_stats,
    generate,
    ramp_plane,
    ramp_tiles,
)


def _plane_residual(z, res):
    ny, nx = z.shape
    xx, yy = np.meshgrid(res * np.arange(nx), res * np.arange(ny))
    a = np.c_[np.ones(z.size), xx.ravel(), yy.ravel()]
    coef, *_ = np.linalg.lstsq(a, z.ravel(), rcond=None)
    return np.max(np.abs(a @ coef - z.ravel()))


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("seed", [0, 1])
def test_stats_lie_in_documented_ranges(family, seed):
    hm = generate(family, size=20.0, seed=seed)
    assert hm.shape == (321, 321) and hm.resolution == 0.0625 and hm.bounds == (0.0, 0.0, 20.0, 20.0)
    assert np.isfinite(hm.z).all()
    stats = family_stats(hm)
    for key, (lo, hi) in RANGES[family].items():
        assert lo <= stats[key] <= hi, (family, seed, key, stats[key])


@pytest.mark.parametrize("family", FAMILIES)
def test_same_seed_same_bytes_and_fast_at_full_size(family):
    maps, times = [], []
    for _ in range(2):
        t = time.perf_counter()
        maps.append(generate(family, size=40.0, resolution=0.0625, seed=7))
        times.append(time.perf_counter() - t)
    a, b = maps
    assert a.shape == (641, 641)
    assert min(times) < 2.0  # issue 2: a 40 m map at 6.25 cm in under 2 s (the less disturbed of two runs)
    assert a.z.tobytes() == b.z.tobytes()
    assert generate(family, size=40.0, seed=8).z.tobytes() != a.z.tobytes()


@pytest.mark.parametrize("family, top", [("met", 0.20), ("utias", 0.20), ("gravelpit", 0.08)])
def test_rocks_are_2_to_20_cm_bumps(family, top):
    from scipy import ndimage

    # Each ingredient has its own child generator, so the map minus the same map without rocks is the rocks.
    rocks = generate(family, size=20.0, seed=3).z - generate(family, size=20.0, seed=3, rock_density=0.0).z
    assert rocks.min() >= -1e-12 and rocks.max() <= top + 1e-9
    labels, n = ndimage.label(rocks > 1e-9)
    peaks = np.asarray(ndimage.maximum(rocks, labels, np.arange(1, n + 1)))
    area = 20.0 * 20.0
    density = {"met": 0.6, "utias": 0.3, "gravelpit": 4.0}[family]
    assert n > 0.6 * density * area  # most rocks show up (merged or sub-cell ones do not)
    assert np.median(peaks) >= 0.02  # power law from 2 cm: half the visible rocks stand 2 cm or more
    if top == 0.20:
        assert np.sum(peaks >= 0.10) >= 3  # and some are 10–20 cm, large for a 0.1 m wheel


def test_quarry_ledges_are_5_to_20_cm_steps():
    z = generate("quarry", size=20.0, seed=2).z
    flat = generate("quarry", size=20.0, seed=2, step_density=0.0).z
    levels = np.unique(np.round(z - flat, 9))  # piecewise constant: the sum of the ledges crossed so far
    steps = np.diff(levels)
    assert steps.size >= 2 and np.all((steps >= 0.05 - 1e-9) & (steps <= 0.20 + 1e-9))


def test_ramps_single_plane_is_planar_and_has_requested_pitch_roll():
    pitch, roll = np.radians(12.0), np.radians(-7.0)
    hm = generate("ramps", size=10.0, seed=0, pitch=pitch, roll=roll)
    assert _plane_residual(hm.z, hm.resolution) < 1e-9
    # Rover at yaw 0: forward f = (1, 0, a), plane normal n ∝ (−a, −b, 1), lateral l = n × f.
    gx, gy = hm.gradient(5.0, 5.0)
    assert np.arctan(gx) == pytest.approx(pitch, abs=1e-12)
    lat = np.cross([-gx, -gy, 1.0], [1.0, 0.0, gx])
    assert np.arcsin(lat[2] / np.linalg.norm(lat)) == pytest.approx(roll, abs=1e-12)
    assert hm.height(5.0, 5.0) == pytest.approx(0.0, abs=1e-12)


def test_ramps_mosaic_tiles_are_planar_and_match_ramp_tiles():
    hm = generate("ramps", size=12.0, seed=4, tile=4.0)
    tiles = ramp_tiles(12.0, RampsParams(tile=4.0), 4)
    n = int(4.0 / hm.resolution)
    for ti in range(3):
        for tj in range(3):
            z = hm.z[ti * n : (ti + 1) * n, tj * n : (tj + 1) * n]
            assert _plane_residual(z, hm.resolution) < 1e-9
            a, b = ramp_plane(tiles["pitch"][ti, tj], tiles["roll"][ti, tj])
            gx, gy = np.gradient(z, hm.resolution)[::-1]
            assert np.allclose(gx, a, atol=1e-9) and np.allclose(gy, b, atol=1e-9)
    with pytest.raises(JoulepathError, match="≥ 3 m"):
        generate("ramps", size=12.0, tile=2.0)


def test_unknown_family_and_parameter():
    with pytest.raises(JoulepathError, match="unknown terrain family 'moon'"):
        generate("moon")
    with pytest.raises(JoulepathError, match="has no parameter 'rocks'"):
        generate("met", rocks=3)


def test_parameters_change_what_they_say():
    flat = generate("met", size=20.0, seed=0, rock_density=0.0)
    rocky = generate("met", size=20.0, seed=0, rock_density=2.0)
    assert family_stats(rocky)["roughness_mean"] > 1.3 * family_stats(flat)["roughness_mean"]
    # Child generators per ingredient: the ground is the same whatever the rock density.
    none = generate("met", size=20.0, seed=0, rock_density=0.0, texture=0.0)
    steep = generate("met", size=20.0, seed=0, rock_density=0.0, texture=0.0, slope_rms=np.radians(20.0))
    np.testing.assert_allclose(steep.z, none.z * np.tan(np.radians(20.0)) / np.tan(np.radians(10.0)), atol=1e-9)


@pytest.mark.parametrize("family", sorted(families.PARAMS))
def test_bad_family_parameters_are_one_line_errors_never_other_exceptions(family):
    """Every parameter of every family, set to NaN, ±inf, −1, 1e300, 0 or an inverted pair: the map is generated
    (finite heights) or a JoulepathError names the parameter; never a bare numpy error (issue 15)."""
    tried = 0
    for name, default in families.describe(family).items():
        pair = isinstance(default, tuple | list)
        for v in (float("nan"), float("inf"), -float("inf"), -1.0, 1e300, 0.0):
            value = (v, v) if pair else v
            if pair and v == 0.0:
                value = (1.0, 0.5)  # inverted
            tried += 1
            try:
                hm = families.generate(family, size=4.0, resolution=0.125, seed=0, **{name: value})
            except JoulepathError as exc:
                assert name in str(exc) and "\n" not in str(exc)
            else:
                assert np.isfinite(hm.z).all(), (name, value)
    assert tried >= 30


# ---------------------------------------------------------------- the broad mixture's families (issue 12)
def test_smooth_with_everything_off_is_flat_and_default_is_gentle():
    flat = generate("smooth", size=10.0, seed=0, tilt=(0.0, 0.0), slope_rms=0.0, texture=0.0)
    assert np.all(flat.z == 0.0)
    st = family_stats(generate("smooth", size=20.0, seed=3))
    assert st["slope_p99_deg"] < 12.0 and st["roughness_mean"] < 0.002  # gentle: nowhere near the 20° roll limit


@pytest.mark.parametrize("seed", range(4))
def test_slopes_tilt_is_the_requested_regional_slope(seed):
    tilt = np.radians(18.0)
    hm = generate("slopes", size=20.0, seed=seed, tilt=(tilt, tilt), slope_rms=0.0, texture=0.0, rock_density=0.0)
    assert _plane_residual(hm.z, hm.resolution) < 1e-9
    gy, gx = np.gradient(hm.z, hm.resolution)
    assert np.degrees(np.arctan(np.hypot(gx, gy))).mean() == pytest.approx(18.0, abs=1e-6)
    # the default reaches the 25° pitch limit of the rover on some seeds and never exceeds it by much
    means = [family_stats(generate("slopes", size=20.0, seed=s))["slope_mean_deg"] for s in range(6)]
    assert max(means) > 20.0 and max(means) < 27.0


def test_gravel_stones_lie_at_and_below_the_cell_size():
    from scipy import ndimage

    res = 0.03125
    z = generate("gravel", size=6.0, resolution=res, seed=1).z
    stones = z - generate("gravel", size=6.0, resolution=res, seed=1, rock_density=0.0).z
    labels, n = ndimage.label(stones > 1e-9)
    assert n > 0.4 * 12.0 * 36.0
    extent = np.sqrt(np.bincount(labels.ravel())[1:]) * res  # side of a square of the stone's area [m]
    assert np.median(extent) <= 0.0625 and stones.max() <= 0.04 + 1e-12


def test_steps_are_the_requested_heights():
    kw = {"slope_rms": 0.0, "texture": 0.0, "bank_width": (0.0, 0.0), "step_height": (0.03, 0.08)}
    z = generate("steps", size=20.0, seed=5, **kw).z
    levels = np.unique(np.round(z, 9))
    jumps = np.abs(np.diff(levels))  # piecewise constant; adjacent levels differ by sums of step heights
    assert levels.size >= 4 and jumps.min() > 0.0 and np.abs(np.diff(z, axis=1)).max() <= 0.08 + 1e-9
    with pytest.raises(JoulepathError, match="spacing"):
        generate("steps", size=4.0, seed=0, spacing=(0.01, 0.02))


def test_survey_window_is_the_real_survey_scaled():
    from joulepath.terrain import io

    src = io.read(families.real_data_dir() / families.SURVEYS[0]).z
    hm = generate("survey", size=16.0, resolution=0.25, seed=2, relief_scale=0.5, texture=0.0, rock_density=0.0)
    nodes = hm.z[::4, ::4]  # every 4th cell is a survey cell centre (1 m): the cubic spline passes through them
    k = nodes.shape[0]
    found = [
        (i, j) for i in range(src.shape[0] - k + 1) for j in range(src.shape[1] - k + 1)
        if np.allclose(np.diff(0.5 * src[i : i + k, j : j + k], axis=0), np.diff(nodes, axis=0), atol=1e-6)
    ]
    assert len(found) == 1
    pozo = generate("survey", size=20.0, seed=0, source=1)  # the lidar model: a window inside the catchment
    assert np.isfinite(pozo.z).all() and 3.0 < family_stats(pozo)["slope_mean_deg"] < 24.0
    with pytest.raises(JoulepathError, match="source"):
        generate("survey", size=4.0, source=7)
    with pytest.raises(JoulepathError, match="too small"):
        generate("survey", size=200.0, resolution=0.5, source=0)


def test_shipped_surveys_are_the_unmodified_real_samples(monkeypatch):
    """The package's survey copies are byte-identical to the project's real samples (the sha256 of
    shared/data/real/README.md), and the family reads them without any environment set."""
    import hashlib

    expected = {"hirise_mars_crater_wall_1m.npy": "68b6b598a61e06532d5d1ee3ce444c60cd37779ad5a8534fdf67f92ddddff544",
                "Pozo_USGS_UTM11_NAD83_cat17_clg_cl2_1m.tif":
                    "5ac1ea42352f1dde2a25f68d9151d7f2888fca14502ef37a83239654b6f79e8c"}
    assert set(families.SURVEYS) == set(expected)
    for name, digest in expected.items():
        assert hashlib.sha256((families.SURVEY_DIR / name).read_bytes()).hexdigest() == digest
    monkeypatch.delenv("JOULEPATH_REAL_DATA", raising=False)
    assert families.real_data_dir() == families.SURVEY_DIR
