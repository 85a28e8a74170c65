"""Procedural terrain families: seeded height maps of the kinds the paper trains and tests on.

``generate(family, size=40.0, resolution=0.0625, seed=0, **params) -> HeightMap`` makes a square map of ``size`` m
(``round(size / resolution) + 1`` cell centres per side, origin (0, 0), so it covers [0, size]² exactly). Each
family is a frozen dataclass of parameters with defaults (SI units: metres, radians; ``density`` fields are
counts per m²); keyword ``params`` override them. Everything random comes from ``numpy.random.default_rng(seed)``
(one child generator per ingredient, so e.g. changing the rock density leaves the ground untouched): the same
arguments give the same bytes.

Ingredients, all vectorised:

* **ground**: a Gaussian random field with power spectrum ∝ f^-β between two wavelengths, scaled to a target
  RMS slope (so the slope statistics are set directly rather than through an amplitude);
* **rocks**: half-ellipsoids (height h, horizontal semi-axes a ≥ b, random orientation) whose heights follow a
  truncated power law N(> h) ∝ h^-α between ``rock_min`` and ``rock_max`` (2–20 cm: large enough to matter to a
  0.1 m wheel); overlapping rocks merge by their maximum, then sit on the ground;
* **mounds / craters / piles / ridges / terraces**: closed-form shapes stamped over their footprint only.

Families: the paper's ``ramps`` and ``met``, the test kinds ``utias``, ``seeker``, ``quarry``, ``gravelpit``, and the
broad training mixture's ``smooth`` (gentle ground), ``slopes`` (long slopes up to the safety limits), ``gravel``
(textures at and below the 6.25 cm cell), ``steps`` (steps and low terraces) and ``survey`` (windows of the real
surveys in ``shared/data/real`` with seeded micro-roughness). Held-out terrains, built without any of this module's
code, are in `joulepath.terrain.heldout`.

Documented statistic ranges (`RANGES`) hold for ``size`` ≥ 20 m at the default 6.25 cm resolution over seeds;
tests check them. Slope is arctan |∇z| per cell [rad], roughness the RMS residual of a local plane over 0.5 m
(`HeightMap.stats`).
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, fields
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.errors import JoulepathError
from joulepath.terrain.heightmap import HeightMap

_DEG = np.pi / 180.0


# ====================================================================== parameter sets
@dataclass(frozen=True)
class RampsParams:
    """``ramps``: perfectly planar ground (the paper's synthetic Ramps set).

    ``tile = 0`` (default): the whole map is one plane. A rover at yaw 0 (heading +x) on it has pitch ``pitch``
    (> 0 uphill) and roll ``roll`` (> 0 left side, +y, higher); either left as None is drawn uniformly from
    ±``max_pitch`` / ±``max_roll``. The plane passes through z = 0 at the map centre.
    ``tile > 0``: a mosaic of square tiles of side ``tile`` m (≥ 3 m, room for a whole 2 m primitive footprint),
    each its own plane through z = 0 at its centre with pitch/roll drawn from those ranges; tile edges are steps.
    `ramp_tiles` lists the tiles. Every tile is planar to rounding (≤ 1e-9 m).
    """

    pitch: float | None = None
    roll: float | None = None
    max_pitch: float = 25.0 * _DEG
    max_roll: float = 25.0 * _DEG
    tile: float = 0.0


@dataclass(frozen=True)
class MetParams:
    """``met``: Mars-emulation yard (training): undulating ground with scattered rocks.

    Ground: RMS slope ``slope_rms`` over wavelengths ``wavelength`` (min, max) m, spectral exponent ``beta``,
    plus fine texture of RMS height ``texture`` m at 0.1–1 m wavelengths. Rocks: ``rock_density`` per m²,
    heights ``rock_min``–``rock_max`` m with power-law exponent ``rock_alpha``.
    """

    slope_rms: float = 10.0 * _DEG
    wavelength: tuple[float, float] = (1.5, 15.0)
    beta: float = 3.0
    texture: float = 0.004
    rock_density: float = 0.6
    rock_min: float = 0.02
    rock_max: float = 0.20
    rock_alpha: float = 1.5


@dataclass(frozen=True)
class UtiasParams:
    """``utias``: indoor rover yard: mostly flat floor with mounds, craters and rocks.

    Floor: RMS slope ``floor_slope_rms`` (2–10 m wavelengths) + ``texture`` m fine texture. Mounds (Gaussian
    bumps): ``mound_density`` per m², σ in ``mound_sigma`` m, steepest flank in ``mound_slope`` rad. Craters
    (parabolic bowl + Gaussian rim of 0.3 × depth): ``crater_density`` per m², radius ``crater_radius`` m,
    depth ``crater_depth`` m. Rocks as in `MetParams`.
    """

    floor_slope_rms: float = 1.5 * _DEG
    texture: float = 0.003
    mound_density: float = 0.012
    mound_sigma: tuple[float, float] = (0.8, 2.0)
    mound_slope: tuple[float, float] = (10.0 * _DEG, 25.0 * _DEG)
    crater_density: float = 0.008
    crater_radius: tuple[float, float] = (0.75, 2.0)
    crater_depth: tuple[float, float] = (0.1, 0.4)
    rock_density: float = 0.3
    rock_min: float = 0.02
    rock_max: float = 0.20
    rock_alpha: float = 1.5


@dataclass(frozen=True)
class SeekerParams:
    """``seeker``: Atacama-like desert: long smooth slopes, sparse small rocks.

    Ground: a regional tilt of ``tilt`` (min, max) rad in a random direction plus a smooth field of RMS slope
    ``slope_rms`` over ``wavelength`` m (long: 8–60 m), ``texture`` m fine texture. Rocks: sparse and small.
    """

    tilt: tuple[float, float] = (3.0 * _DEG, 10.0 * _DEG)
    slope_rms: float = 10.0 * _DEG
    wavelength: tuple[float, float] = (8.0, 60.0)
    beta: float = 3.5
    texture: float = 0.002
    rock_density: float = 0.08
    rock_min: float = 0.02
    rock_max: float = 0.10
    rock_alpha: float = 2.0


@dataclass(frozen=True)
class QuarryParams:
    """``quarry``: terraces, steps and rubble with steep banks.

    Terraces of ``bench`` m (along a random direction, bent by a smooth warp of ``warp`` m), each ``bank_height``
    m above the last through a bank of slope ``bank_slope`` rad; ``step_density`` sharp ledges per m of bench
    (heights ``step_height`` m); bench ground of RMS slope ``slope_rms``; rubble: ``rock_density`` rocks per m²
    everywhere plus ``rubble_density`` per m² on the toe of each bank.
    """

    bench: float = 7.0
    bank_height: tuple[float, float] = (0.5, 1.2)
    bank_slope: float = 30.0 * _DEG
    warp: float = 1.0
    step_density: float = 0.25
    step_height: tuple[float, float] = (0.05, 0.20)
    slope_rms: float = 3.0 * _DEG
    texture: float = 0.004
    rock_density: float = 0.3
    rubble_density: float = 2.0
    rock_min: float = 0.02
    rock_max: float = 0.20
    rock_alpha: float = 1.5


@dataclass(frozen=True)
class GravelpitParams:
    """``gravelpit``: gravel piles, ridges and dense small stones.

    Piles: cones of flank slope ``pile_slope`` rad and radius ``pile_radius`` m with rounded tops,
    ``pile_density`` per m². Ridges: Gaussian cross-section of width σ ``ridge_width`` m and steepest flank
    ``ridge_slope`` rad along segments of ``ridge_length`` m, ``ridge_density`` per m². Base of RMS slope
    ``slope_rms``; gravel texture ``texture`` m at 0.125–0.5 m; stones as rocks (dense, small).
    """

    pile_density: float = 0.006
    pile_radius: tuple[float, float] = (1.5, 4.0)
    pile_slope: tuple[float, float] = (15.0 * _DEG, 27.0 * _DEG)
    ridge_density: float = 0.004
    ridge_length: tuple[float, float] = (6.0, 15.0)
    ridge_width: tuple[float, float] = (0.4, 1.0)
    ridge_slope: tuple[float, float] = (12.0 * _DEG, 25.0 * _DEG)
    slope_rms: float = 3.0 * _DEG
    texture: float = 0.006
    rock_density: float = 4.0
    rock_min: float = 0.02
    rock_max: float = 0.08
    rock_alpha: float = 2.0


@dataclass(frozen=True)
class SmoothParams:
    """``smooth``: smooth, gentle ground (lawns, graded yards, flat floors): where a model must be right first.

    A regional tilt of ``tilt`` (min, max) rad in a random direction plus a smooth field of RMS slope ``slope_rms``
    over ``wavelength`` m (spectral exponent ``beta``) and ``texture`` m of fine texture at 0.1–1 m; no rocks.
    ``slope_rms = 0``, ``tilt = (0, 0)``, ``texture = 0`` is a flat plane at z = 0.
    """

    tilt: tuple[float, float] = (0.0, 3.0 * _DEG)
    slope_rms: float = 3.0 * _DEG
    wavelength: tuple[float, float] = (4.0, 30.0)
    beta: float = 3.5
    texture: float = 0.001


@dataclass(frozen=True)
class SlopesParams:
    """``slopes``: long planar-ish slopes up to the safety limits (hillsides, embankments).

    A regional tilt of ``tilt`` (min, max) rad (default 5–25°: up to the rover's 25° pitch limit; driven across,
    the roll limit of 20° prunes part of it) in a random direction, gentle undulation of RMS slope ``slope_rms``
    over ``wavelength`` m, ``texture`` m fine texture and sparse small rocks (as in `MetParams`).
    """

    tilt: tuple[float, float] = (5.0 * _DEG, 25.0 * _DEG)
    slope_rms: float = 2.0 * _DEG
    wavelength: tuple[float, float] = (10.0, 60.0)
    beta: float = 3.5
    texture: float = 0.002
    rock_density: float = 0.05
    rock_min: float = 0.02
    rock_max: float = 0.08
    rock_alpha: float = 2.0


@dataclass(frozen=True)
class GravelParams:
    """``gravel``: gravel and stone textures at and below the wheel-trace cell size (6.25 cm).

    Gentle ground of RMS slope ``slope_rms`` (2–12 m wavelengths) under a grain texture of RMS height ``grain`` m
    at wavelengths ``grain_wavelength`` m (clipped to 2 cells: generate at 3.125 cm to put grains below the
    6.25 cm cell), and dense small stones, ``rock_density`` per m², heights ``rock_min``–``rock_max`` m
    (horizontal size 2.4–4.4 × the height: 2–18 cm across with the defaults, mostly below a cell).
    """

    slope_rms: float = 3.0 * _DEG
    grain: float = 0.004
    grain_wavelength: tuple[float, float] = (0.0625, 0.25)
    rock_density: float = 12.0
    rock_min: float = 0.008
    rock_max: float = 0.04
    rock_alpha: float = 2.0


@dataclass(frozen=True)
class StepsParams:
    """``steps``: steps and low terraces the rover can climb: kerbs, ledges, stepped paving, shallow terraces.

    Step edges cross the map perpendicular to a random direction, bent by a smooth warp of ``warp`` m; the gap
    between edges is uniform in ``spacing`` m; each edge goes up or down (``down_fraction`` of them down) by a
    height uniform in ``step_height`` m, over a bank of horizontal width uniform in ``bank_width`` m (0 = a sharp
    step). Between edges: ground of RMS slope ``slope_rms`` (2–12 m) and ``texture`` m fine texture.
    """

    spacing: tuple[float, float] = (1.5, 5.0)
    step_height: tuple[float, float] = (0.02, 0.12)
    bank_width: tuple[float, float] = (0.0, 0.3)
    down_fraction: float = 0.5
    warp: float = 0.5
    slope_rms: float = 2.0 * _DEG
    texture: float = 0.002


@dataclass(frozen=True)
class SurveyParams:
    """``survey``: a window of a real elevation survey (shipped, `SURVEY_DIR`) with seeded micro-roughness added.

    ``source`` 0 = the HiRISE Mars crater wall (120 × 70 m at 1 m), 1 = the Pozo (Santa Cruz Island) lidar terrain
    model (654 × 590 m at 1 m, nodata outside the catchment). A window of the map's size is cut at a random
    position holding data only (a map larger than the survey is refused), its relief scaled by ``relief_scale``
    (the surveys' mean slope is ~22°; the default halves it), interpolated to the resolution by cubic splines and
    roughened with ``texture`` m of fine texture (0.1–1 m) and rocks as in `MetParams`. The files are the copies
    shipped in the package (`SURVEY_DIR`; ``$JOULEPATH_REAL_DATA`` for another directory); nothing is downloaded.
    """

    source: int = 0
    relief_scale: float = 0.5
    texture: float = 0.004
    rock_density: float = 0.2
    rock_min: float = 0.02
    rock_max: float = 0.12
    rock_alpha: float = 1.5


PARAMS = {
    "ramps": RampsParams,
    "met": MetParams,
    "utias": UtiasParams,
    "seeker": SeekerParams,
    "quarry": QuarryParams,
    "gravelpit": GravelpitParams,
    "smooth": SmoothParams,
    "slopes": SlopesParams,
    "gravel": GravelParams,
    "steps": StepsParams,
    "survey": SurveyParams,
}
FAMILIES = tuple(PARAMS)

RANGES: dict[str, dict[str, tuple[float, float]]] = {
    # (low, high) of each family's slope statistics [degrees here, for reading] and mean roughness [m] with the
    # default parameters, any seed, size ≥ 20 m, resolution 6.25 cm. Measured over seeds 0–9 at 20 m and 0–5 at
    # 40 m (docs/terrain.md gives the figures), widened by a margin; tests/terrain/test_families.py checks them.
    # ramps: |pitch|, |roll| ≤ 25° give a plane slope of at most 36.7°.
    "ramps": {"slope_mean_deg": (0.0, 37.0), "slope_p99_deg": (0.0, 37.0), "roughness_mean": (0.0, 1e-6)},
    "met": {"slope_mean_deg": (8.0, 12.0), "slope_p95_deg": (16.0, 22.0), "slope_p99_deg": (20.0, 32.0),
            "roughness_mean": (0.006, 0.010)},
    "utias": {"slope_mean_deg": (3.0, 12.0), "slope_p95_deg": (10.0, 30.0), "slope_p99_deg": (20.0, 38.0),
              "roughness_mean": (0.003, 0.007)},
    "seeker": {"slope_mean_deg": (7.0, 18.0), "slope_p95_deg": (15.0, 28.0), "slope_p99_deg": (20.0, 32.0),
               "roughness_mean": (0.0015, 0.0035)},
    "quarry": {"slope_mean_deg": (7.0, 16.0), "slope_p95_deg": (26.0, 45.0), "slope_p99_deg": (38.0, 65.0),
               "roughness_mean": (0.006, 0.018)},
    "gravelpit": {"slope_mean_deg": (5.0, 13.0), "slope_p95_deg": (12.0, 30.0), "slope_p99_deg": (20.0, 36.0),
                  "roughness_mean": (0.006, 0.011)},
    # The broad-mixture families (issue 12), measured the same way.
    "smooth": {"slope_mean_deg": (2.0, 5.5), "slope_p95_deg": (4.0, 10.0), "slope_p99_deg": (5.0, 12.0),
               "roughness_mean": (0.0008, 0.0016)},
    "slopes": {"slope_mean_deg": (4.0, 27.0), "slope_p95_deg": (6.0, 30.0), "slope_p99_deg": (6.0, 32.0),
               "roughness_mean": (0.0015, 0.0026)},
    "gravel": {"slope_mean_deg": (3.5, 6.0), "slope_p95_deg": (7.0, 12.0), "slope_p99_deg": (10.0, 16.0),
               "roughness_mean": (0.0035, 0.006)},
    "steps": {"slope_mean_deg": (2.0, 5.0), "slope_p95_deg": (4.0, 16.0), "slope_p99_deg": (8.0, 50.0),
              "roughness_mean": (0.002, 0.007)},
    "survey": {"slope_mean_deg": (3.0, 24.0), "slope_p95_deg": (7.0, 40.0), "slope_p99_deg": (10.0, 50.0),
               "roughness_mean": (0.003, 0.008)},
}


def family_stats(hm: HeightMap) -> dict[str, float]:
    """The statistics `RANGES` bounds: slope mean / p95 / p99 [deg] and mean roughness [m] of a map."""
    st = hm.stats()
    slope = hm.slope()
    return {
        "slope_mean_deg": float(np.degrees(st.slope_mean)),
        "slope_p95_deg": float(np.degrees(st.slope_p95)),
        "slope_p99_deg": float(np.degrees(np.nanpercentile(slope, 99))),
        "roughness_mean": st.roughness_mean,
    }


# ====================================================================== entry point
def generate(family: str, size: float = 40.0, resolution: float = 0.0625, seed: int = 0, **params) -> HeightMap:
    """A ``size`` × ``size`` m height map of ``family`` (one of `FAMILIES`) at ``resolution`` m.

    Parameters
    ----------
    family : str
    size : float
        Side of the square [m].
    resolution : float
        Cell size [m].
    seed : int
        Seed of every random choice.
    **params
        Overrides of the family's parameter dataclass (`PARAMS[family]`).

    Returns
    -------
    HeightMap
        ``z`` (n, n) with n = round(size / resolution) + 1, origin (0, 0).
    """
    if family not in PARAMS:
        raise JoulepathError(f"unknown terrain family {family!r} (choose from {', '.join(FAMILIES)})")
    p = make_params(family, **params)
    if not (size > 0 and resolution > 0 and np.isfinite(size) and np.isfinite(resolution)):
        raise JoulepathError(f"size and resolution must be positive, got {size} and {resolution}")
    n = int(round(size / resolution)) + 1
    if n < 2:
        raise JoulepathError(f"size {size} m at resolution {resolution} m gives fewer than 2 cells per side")
    if n > 8193:
        raise JoulepathError(f"size {size} m at resolution {resolution} m gives {n}² cells (limit 8193²)")
    z = _BUILDERS[family](p, n, float(resolution), np.random.default_rng(seed))
    return HeightMap(z, resolution, (0.0, 0.0))


def make_params(family: str, **params):
    """The family's parameter dataclass with ``params`` overriding the defaults (JoulepathError on unknown keys)."""
    cls = PARAMS[family]
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(params) - names)
    if unknown:
        raise JoulepathError(f"family {family!r} has no parameter {unknown[0]!r} (has: {', '.join(sorted(names))})")
    for name, value in params.items():
        _check_param(family, name, value)
    p = cls(**params)
    for name in names:
        if name.endswith("_min") and name[:-4] + "_max" in names:
            lo, hi = getattr(p, name), getattr(p, name[:-4] + "_max")
            if lo > hi:
                raise JoulepathError(f"family {family!r}: {name} {lo:g} is greater than {name[:-4]}_max {hi:g}")
    return p


SIGNED_PARAMS = frozenset({"pitch", "roll"})
"""Parameters that may be negative (a plane's pitch and roll [rad]); every other parameter is ≥ 0."""
POSITIVE_PARAMS = frozenset({"bench", "bank_slope", "spacing"})
"""Parameters that must be > 0 (besides the power-law exponents ``*alpha``): the quarry's terrace length [m] and
bank slope [rad], the steps' spacing [m]."""
FRACTION_PARAMS = frozenset({"down_fraction"})
"""Parameters that are fractions, in [0, 1]."""
SURVEYS = ("hirise_mars_crater_wall_1m.npy", "Pozo_USGS_UTM11_NAD83_cat17_clg_cl2_1m.tif")
"""The real surveys (the project's ``shared/data/real`` samples, shipped in `SURVEY_DIR`) the ``survey`` family cuts
windows from, by ``source`` index."""
MAX_DENSITY = 100.0
"""Largest accepted ``*_density`` [features per m²] (the defaults are 0.01–10)."""
MAX_VALUE = 200.0
"""Largest accepted value of every other parameter (lengths [m], heights [m], exponents; the defaults are ≤ 60):
a 200 m wavelength already synthesises a 3,200² field at 6.25 cm."""


def _check_param(family: str, name: str, value: Any) -> None:
    """One-line `JoulepathError` unless ``value`` is a finite number (or a (lo, hi) pair with lo ≤ hi) in range:
    ≥ 0 unless signed, angles (``*slope*``, ``pitch``, ``roll``, ``max_*``) below 90°, densities ≤ `MAX_DENSITY`,
    everything else ≤ `MAX_VALUE`, power-law exponents > 0, fractions ≤ 1, ``source`` an index into `SURVEYS`."""
    where = f"family {family!r} parameter {name}"
    values = value if isinstance(value, tuple | list) else (value,)
    if value is None and name in SIGNED_PARAMS:
        return
    if name == "source":
        integral = isinstance(value, int | np.integer | float) and not isinstance(value, bool) and float(
            value).is_integer()  # `terrain generate --param source=1` passes 1.0
        if not integral or not 0 <= value < len(SURVEYS):
            raise JoulepathError(f"{where}: {value!r} must be an integer 0 … {len(SURVEYS) - 1} "
                                 f"({', '.join(f'{i} = {n}' for i, n in enumerate(SURVEYS))})")
        return
    try:
        nums = [float(v) for v in values]
    except (TypeError, ValueError):
        raise JoulepathError(f"{where}: {value!r} is not a number") from None
    if not all(np.isfinite(nums)):
        raise JoulepathError(f"{where}: {value!r} is not finite")
    if name not in SIGNED_PARAMS and min(nums) < 0:
        raise JoulepathError(f"{where}: {value!r} must be ≥ 0")
    if len(nums) == 2 and nums[0] > nums[1]:
        raise JoulepathError(f"{where}: ({nums[0]:g}, {nums[1]:g}) must be (low, high)")
    angle = "slope" in name or name in SIGNED_PARAMS or name.startswith("max_") or name == "tilt"
    if angle and max(abs(v) for v in nums) >= 90.0 * _DEG:
        raise JoulepathError(f"{where}: {value!r} rad must be below 90° ({np.pi / 2:.4f} rad)")
    if "density" in name and max(nums) > MAX_DENSITY:
        raise JoulepathError(f"{where}: {value!r} per m² must be ≤ {MAX_DENSITY:g}")
    if not angle and "density" not in name and max(nums) > MAX_VALUE:
        raise JoulepathError(f"{where}: {value!r} must be ≤ {MAX_VALUE:g}")
    if ("alpha" in name or name in POSITIVE_PARAMS) and min(nums) <= 0:
        raise JoulepathError(f"{where}: {value!r}  must be > 0")
    if name in FRACTION_PARAMS and max(nums) > 1.0:
        raise JoulepathError(f"{where}: {value!r} must be a fraction in [0, 1]")


def describe(family: str) -> dict:
    """The default parameters of ``family`` as a dict."""
    return asdict(PARAMS[family]())


# ====================================================================== ingredients
def _coords(n: int, res: float) -> tuple[np.ndarray, np.ndarray]:
    x = res * np.arange(n)
    return np.meshgrid(x, x)


def _field(n: int, res: float, rng: np.random.Generator, wl: tuple[float, float], beta: float) -> np.ndarray:
    """(n, n) zero-mean Gaussian field with spectrum ∝ f^-β between wavelengths wl [m], unit RMS slope.

    Synthesised on a periodic domain at least as long as the longest wavelength and cropped, so wavelengths
    longer than the map still contribute (as trends)."""
    m = max(n, int(np.ceil(wl[1] / res)))
    m += m % 2
    fx = np.fft.fftfreq(m, d=res)
    fy = fx[:, None]
    f = np.hypot(fx[None, : m // 2 + 1], fy)
    band = (f >= 1.0 / wl[1]) & (f <= 1.0 / wl[0])
    amp = np.where(band, np.maximum(f, 1e-12) ** (-beta / 2.0), 0.0)
    noise = rng.standard_normal((m, m))
    spec = np.fft.rfft2(noise) * amp
    z = np.fft.irfft2(spec, s=(m, m))[:n, :n]
    gy, gx = np.gradient(z, res)
    rms = np.sqrt(np.mean(gx**2 + gy**2))
    return (z - z.mean()) / rms if rms > 0 else z * 0.0


def _texture(n: int, res: float, rng: np.random.Generator, rms: float, wl: tuple[float, float]) -> np.ndarray:
    """(n, n) fine texture of RMS height ``rms`` [m] (white-ish spectrum between wavelengths wl, clipped to 2 cells)."""
    if rms <= 0:
        return np.zeros((n, n))
    wl = (max(wl[0], 2.0 * res), max(wl[1], 4.0 * res))
    z = _field(n, res, rng, wl, 1.0)
    return rms * z / max(np.std(z), 1e-300)


def _power_law(rng: np.random.Generator, k: int, lo: float, hi: float, alpha: float) -> np.ndarray:
    """(k,) samples of a power law N(> h) ∝ h^-α truncated to [lo, hi] (inverse CDF)."""
    u = rng.uniform(size=k)
    return lo * (1.0 - u * (1.0 - (lo / hi) ** alpha)) ** (-1.0 / alpha)


def _stamp(z: np.ndarray, res: float, cx, cy, radius, shape_fn, combine: str = "add") -> None:
    """Evaluate ``shape_fn(dx, dy, i)`` [m] of feature i over the cells within ``radius[i]`` of (cx[i], cy[i]) and
    add it to ``z`` in place (``combine="max"``: take the maximum). Features of equal window size are vectorised."""
    n = z.shape[0]
    cx, cy, radius = (np.atleast_1d(np.asarray(v, dtype=np.float64)) for v in (cx, cy, radius))
    w = np.ceil(radius / res).astype(np.int64) + 1
    flat = z.reshape(-1)
    for wk in np.unique(w):
        sel = np.flatnonzero(w == wk)
        off = np.arange(-wk, wk + 1)
        ci = np.rint(cy[sel] / res).astype(np.int64)
        cj = np.rint(cx[sel] / res).astype(np.int64)
        ii = ci[:, None, None] + off[None, :, None]
        jj = cj[:, None, None] + off[None, None, :]
        ii, jj = np.broadcast_arrays(ii, jj)
        dx = jj * res - cx[sel, None, None]
        dy = ii * res - cy[sel, None, None]
        val = shape_fn(dx, dy, sel)
        ok = (ii >= 0) & (ii < n) & (jj >= 0) & (jj < n) & (val != 0)
        idx = (ii * n + jj)[ok]
        if combine == "max":
            np.maximum.at(flat, idx, val[ok])
        else:
            np.add.at(flat, idx, val[ok])


def _rocks(n: int, res: float, rng: np.random.Generator, density: float, lo: float, hi: float, alpha: float,
           where: np.ndarray | None = None) -> np.ndarray:
    """(n, n) heights [m] of half-ellipsoid rocks, ``density`` per m² (``where``: (n, n) bool cells allowed)."""
    out = np.zeros((n, n))
    if density <= 0:
        return out
    size = (n - 1) * res
    k = rng.poisson(density * size * size)
    x, y = rng.uniform(0, size, k), rng.uniform(0, size, k)
    if where is not None:
        keep = where[np.rint(y / res).astype(int), np.rint(x / res).astype(int)]
        x, y = x[keep], y[keep]
        k = x.size
    h = _power_law(rng, k, lo, hi, alpha)
    h = np.where(h > 0, h, 0.0)  # rock_min = 0 (or NaN from 0/0): such rocks are flat, drawn but not stamped
    a = np.maximum(h * rng.uniform(1.2, 2.2, k), 1e-12)  # horizontal semi-axes: rocks 2.4–4.4 × wider than high
    b = a * rng.uniform(0.6, 1.0, k)
    th = rng.uniform(0, np.pi, k)
    c, s = np.cos(th), np.sin(th)

    def shape(dx, dy, i):
        u = (c[i, None, None] * dx + s[i, None, None] * dy) / a[i, None, None]
        v = (-s[i, None, None] * dx + c[i, None, None] * dy) / b[i, None, None]
        return h[i, None, None] * np.sqrt(np.clip(1.0 - u * u - v * v, 0.0, None))

    _stamp(out, res, x, y, a, shape, combine="max")
    return out


def _count(rng: np.random.Generator, density: float, size: float) -> int:
    return int(rng.poisson(density * size * size)) if density > 0 else 0


# ====================================================================== families
def _ramps(p: RampsParams, n: int, res: float, rng: np.random.Generator) -> np.ndarray:
    xx, yy = _coords(n, res)
    size = (n - 1) * res
    if p.tile <= 0:
        pitch = p.pitch if p.pitch is not None else rng.uniform(-p.max_pitch, p.max_pitch)
        roll = p.roll if p.roll is not None else rng.uniform(-p.max_roll, p.max_roll)
        a, b = ramp_plane(pitch, roll)
        return a * (xx - size / 2) + b * (yy - size / 2)
    if p.tile < 3.0:
        raise JoulepathError(f"ramps tile must be ≥ 3 m to hold a whole primitive, got {p.tile}")
    tiles = ramp_tiles(size, p, rng)
    ti = np.minimum((yy // p.tile).astype(int), tiles["pitch"].shape[0] - 1)
    tj = np.minimum((xx // p.tile).astype(int), tiles["pitch"].shape[1] - 1)
    a, b = ramp_plane(tiles["pitch"], tiles["roll"])
    return a[ti, tj] * (xx - tiles["cx"][ti, tj]) + b[ti, tj] * (yy - tiles["cy"][ti, tj])


def ramp_plane(pitch, roll):
    """Gradient (dz/dx, dz/dy) of the plane on which a rover heading +x has ``pitch`` and ``roll`` [rad].

    pitch = atan(dz/dx); the lateral axis (in the plane, ⊥ heading) rises by sin(roll):
    dz/dy = sin(roll) / (cos(pitch) · sqrt(cos²(pitch) − sin²(roll))); needs |roll| < π/2 − |pitch|.
    """
    pitch, roll = np.asarray(pitch, dtype=np.float64), np.asarray(roll, dtype=np.float64)
    a = np.tan(pitch)
    b = np.sin(roll) / (np.cos(pitch) * np.sqrt(np.cos(pitch) ** 2 - np.sin(roll) ** 2))
    return a, b


def ramp_tiles(size: float, p: RampsParams | None = None, rng: np.random.Generator | int = 0) -> dict:
    """The tiles of a ``ramps`` mosaic: dict of (rows, cols) arrays ``cx``, ``cy`` (tile centre [m]), ``pitch``,
    ``roll`` [rad]. Called with the same seed as `generate` (``rng = default_rng(seed)``) it lists that map's tiles."""
    p = p or RampsParams(tile=4.0)
    rng = np.random.default_rng(rng)
    k = max(1, int(np.floor(size / p.tile + 1e-9)))
    centres = (np.arange(k) + 0.5) * p.tile
    cx, cy = np.meshgrid(centres, centres)
    pitch = rng.uniform(-p.max_pitch, p.max_pitch, (k, k))
    roll = rng.uniform(-p.max_roll, p.max_roll, (k, k))
    return {"cx": cx, "cy": cy, "pitch": pitch, "roll": roll}


def _met(p: MetParams, n: int, res: float, rng: np.random.Generator) -> np.ndarray:
    r_ground, r_tex, r_rock = rng.spawn(3)
    z = np.tan(p.slope_rms) * _field(n, res, r_ground, p.wavelength, p.beta)
    z += _texture(n, res, r_tex, p.texture, (0.1, 1.0))
    return z + _rocks(n, res, r_rock, p.rock_density, p.rock_min, p.rock_max, p.rock_alpha)


def _utias(p: UtiasParams, n: int, res: float, rng: np.random.Generator) -> np.ndarray:
    r_floor, r_tex, r_mound, r_crater, r_rock = rng.spawn(5)
    size = (n - 1) * res
    z = np.tan(p.floor_slope_rms) * _field(n, res, r_floor, (2.0, 10.0), 3.0)
    z += _texture(n, res, r_tex, p.texture, (0.1, 1.0))
    k = _count(r_mound, p.mound_density, size)
    if k:
        mx, my = r_mound.uniform(0, size, k), r_mound.uniform(0, size, k)
        sig = r_mound.uniform(*p.mound_sigma, k)
        # Gaussian h·exp(−r²/2σ²) has its steepest flank h/σ·e^(−1/2) at r = σ.
        h = np.tan(r_mound.uniform(*p.mound_slope, k)) * sig / np.exp(-0.5)
        _stamp(z, res, mx, my, 3.5 * sig,
               lambda dx, dy, i: h[i, None, None] * np.exp(-(dx * dx + dy * dy) / (2 * sig[i, None, None] ** 2)))
    k = _count(r_crater, p.crater_density, size)
    if k:
        cx, cy = r_crater.uniform(0, size, k), r_crater.uniform(0, size, k)
        rad = r_crater.uniform(*p.crater_radius, k)
        dep = r_crater.uniform(*p.crater_depth, k)

        def crater(dx, dy, i):
            r = np.hypot(dx, dy) / rad[i, None, None]
            d = dep[i, None, None]
            bowl = np.where(r < 1.0, -d * (1.0 - r * r), 0.0)
            return bowl + 0.3 * d * np.exp(-(((r - 1.0) / 0.3) ** 2))

        _stamp(z, res, cx, cy, 2.0 * rad, crater)
    return z + _rocks(n, res, r_rock, p.rock_density, p.rock_min, p.rock_max, p.rock_alpha)


def _seeker(p: SeekerParams, n: int, res: float, rng: np.random.Generator) -> np.ndarray:
    r_tilt, r_ground, r_tex, r_rock = rng.spawn(4)
    xx, yy = _coords(n, res)
    tilt = np.tan(r_tilt.uniform(*p.tilt))
    az = r_tilt.uniform(0, 2 * np.pi)
    z = tilt * (np.cos(az) * xx + np.sin(az) * yy)
    z += np.tan(p.slope_rms) * _field(n, res, r_ground, p.wavelength, p.beta)
    z += _texture(n, res, r_tex, p.texture, (0.1, 1.0))
    z -= z.mean()
    return z + _rocks(n, res, r_rock, p.rock_density, p.rock_min, p.rock_max, p.rock_alpha)


def _quarry(p: QuarryParams, n: int, res: float, rng: np.random.Generator) -> np.ndarray:
    r_dir, r_warp, r_bank, r_step, r_ground, r_tex, r_rock, r_rubble = rng.spawn(8)
    xx, yy = _coords(n, res)
    size = (n - 1) * res
    az = r_dir.uniform(0, 2 * np.pi)
    warp = _field(n, res, r_warp, (15.0, 40.0), 3.0)
    warp *= p.warp / max(np.std(warp), 1e-300)
    u = np.cos(az) * (xx - size / 2) + np.sin(az) * (yy - size / 2) + warp
    u -= u.min()
    t = np.floor(u / p.bench).astype(np.int64)
    n_t = int(t.max()) + 2
    bank_h = r_bank.uniform(*p.bank_height, n_t)
    base = np.concatenate([[0.0], np.cumsum(bank_h)])  # height of terrace t's bench
    bank_w = bank_h / np.tan(p.bank_slope)  # horizontal width of each bank (at the end of its bench)
    f = u - t * p.bench  # position within the bench [m], 0 … bench
    ramp = np.clip((f - (p.bench - bank_w[t])) / bank_w[t], 0.0, 1.0)
    z = base[t] + bank_h[t] * ramp
    # Sharp ledges across the benches: steps of step_height at random positions along u.
    n_steps = r_step.poisson(p.step_density * (u.max() + p.bench))
    su = np.sort(r_step.uniform(0, u.max(), n_steps))
    sh = r_step.uniform(*p.step_height, n_steps)
    fs = su - np.floor(su / p.bench) * p.bench
    on_bench = fs < p.bench - bank_w[np.floor(su / p.bench).astype(int)] - 0.3
    su, sh = su[on_bench], sh[on_bench]
    cum = np.concatenate([[0.0], np.cumsum(sh)])
    z += cum[np.searchsorted(su, u.ravel(), side="right").reshape(u.shape)]
    z += np.tan(p.slope_rms) * _field(n, res, r_ground, (2.0, 12.0), 3.0)
    z += _texture(n, res, r_tex, p.texture, (0.1, 1.0))
    z += _rocks(n, res, r_rock, p.rock_density, p.rock_min, p.rock_max, p.rock_alpha)
    toe = f < 1.5  # the first 1.5 m of each bench, at the foot of the bank below it... or above: rubble
    z += _rocks(n, res, r_rubble, p.rubble_density, p.rock_min, p.rock_max, p.rock_alpha, where=toe & (t > 0))
    return z - z.mean()


def _gravelpit(p: GravelpitParams, n: int, res: float, rng: np.random.Generator) -> np.ndarray:
    r_ground, r_tex, r_pile, r_ridge, r_rock = rng.spawn(5)
    size = (n - 1) * res
    z = np.tan(p.slope_rms) * _field(n, res, r_ground, (2.0, 15.0), 3.0)
    mounds = np.zeros((n, n))
    k = _count(r_pile, p.pile_density, size)
    if k:
        px, py = r_pile.uniform(0, size, k), r_pile.uniform(0, size, k)
        rad = r_pile.uniform(*p.pile_radius, k)
        g = np.tan(r_pile.uniform(*p.pile_slope, k))

        def pile(dx, dy, i):
            r = np.hypot(dx, dy)
            big_r, gi = rad[i, None, None], g[i, None, None]
            rho = 0.3 * big_r  # parabolic cap inside rho, C¹ with the cone
            cone = gi * (big_r - r)
            cap = gi * (big_r - rho / 2 - r * r / (2 * rho))
            return np.where(r < rho, cap, np.clip(cone, 0.0, None))

        _stamp(mounds, res, px, py, rad, pile, combine="max")
    k = _count(r_ridge, p.ridge_density, size)
    if k:
        rx, ry = r_ridge.uniform(0, size, k), r_ridge.uniform(0, size, k)
        half = r_ridge.uniform(*p.ridge_length, k) / 2
        wid = r_ridge.uniform(*p.ridge_width, k)
        hgt = np.tan(r_ridge.uniform(*p.ridge_slope, k)) * wid / np.exp(-0.5)
        th = r_ridge.uniform(0, np.pi, k)
        c, s = np.cos(th), np.sin(th)

        def ridge(dx, dy, i):
            along = c[i, None, None] * dx + s[i, None, None] * dy
            across = -s[i, None, None] * dx + c[i, None, None] * dy
            beyond = np.clip(np.abs(along) - half[i, None, None], 0.0, None)
            d2 = across * across + beyond * beyond
            return hgt[i, None, None] * np.exp(-d2 / (2 * wid[i, None, None] ** 2))

        _stamp(mounds, res, rx, ry, half + 3.5 * wid, ridge, combine="max")
    z += mounds
    z += _texture(n, res, r_tex, p.texture, (0.125, 0.5))
    return z + _rocks(n, res, r_rock, p.rock_density, p.rock_min, p.rock_max, p.rock_alpha)


def _tilted(n: int, res: float, rng: np.random.Generator, tilt: tuple[float, float]) -> np.ndarray:
    """(n, n) plane through z = 0 at the map centre, slope uniform in ``tilt`` [rad], random downhill direction."""
    xx, yy = _coords(n, res)
    size = (n - 1) * res
    g = np.tan(rng.uniform(*tilt))
    az = rng.uniform(0, 2 * np.pi)
    return g * (np.cos(az) * (xx - size / 2) + np.sin(az) * (yy - size / 2))


def _smooth(p: SmoothParams, n: int, res: float, rng: np.random.Generator) -> np.ndarray:
    r_tilt, r_ground, r_tex = rng.spawn(3)
    z = _tilted(n, res, r_tilt, p.tilt)
    z += np.tan(p.slope_rms) * _field(n, res, r_ground, p.wavelength, p.beta)
    return z + _texture(n, res, r_tex, p.texture, (0.1, 1.0))


def _slopes(p: SlopesParams, n: int, res: float, rng: np.random.Generator) -> np.ndarray:
    r_tilt, r_ground, r_tex, r_rock = rng.spawn(4)
    z = _tilted(n, res, r_tilt, p.tilt)
    z += np.tan(p.slope_rms) * _field(n, res, r_ground, p.wavelength, p.beta)
    z += _texture(n, res, r_tex, p.texture, (0.1, 1.0))
    return z + _rocks(n, res, r_rock, p.rock_density, p.rock_min, p.rock_max, p.rock_alpha)


def _gravel(p: GravelParams, n: int, res: float, rng: np.random.Generator) -> np.ndarray:
    r_ground, r_grain, r_rock = rng.spawn(3)
    z = np.tan(p.slope_rms) * _field(n, res, r_ground, (2.0, 12.0), 3.0)
    z += _texture(n, res, r_grain, p.grain, p.grain_wavelength)
    return z + _rocks(n, res, r_rock, p.rock_density, p.rock_min, p.rock_max, p.rock_alpha)


def _steps(p: StepsParams, n: int, res: float, rng: np.random.Generator) -> np.ndarray:
    r_dir, r_warp, r_edge, r_ground, r_tex = rng.spawn(5)
    xx, yy = _coords(n, res)
    size = (n - 1) * res
    if p.spacing[0] < 2.0 * res:
        raise JoulepathError(f"family 'steps' parameter spacing: {p.spacing[0]:g} m must be ≥ 2 cells ({2 * res:g} m)")
    az = r_dir.uniform(0, 2 * np.pi)
    warp = _field(n, res, r_warp, (10.0, 40.0), 3.0)
    u = np.cos(az) * (xx - size / 2) + np.sin(az) * (yy - size / 2) + p.warp * warp / max(np.std(warp), 1e-300)
    lo, hi = float(u.min()), float(u.max())
    k = int(np.ceil((hi - lo) / p.spacing[0])) + 1  # enough gaps to cross the map at the shortest spacing
    edges = lo + np.cumsum(r_edge.uniform(*p.spacing, k))
    sign = np.where(r_edge.uniform(size=k) < p.down_fraction, -1.0, 1.0)
    height = sign * r_edge.uniform(*p.step_height, k)
    width = r_edge.uniform(*p.bank_width, k)
    z = np.zeros((n, n))
    for e, h, w in zip(edges[edges < hi], height, width, strict=False):
        z += h * (np.clip((u - e) / w, 0.0, 1.0) if w > 0 else (u >= e))
    z += np.tan(p.slope_rms) * _field(n, res, r_ground, (2.0, 12.0), 3.0)
    z += _texture(n, res, r_tex, p.texture, (0.1, 1.0))
    return z - z.mean()


SURVEY_DIR = Path(__file__).parent / "surveys"
"""The surveys shipped with the package (byte copies of the project's real samples; README there)."""


def real_data_dir() -> Path:
    """Directory of the real surveys `SURVEYS`: ``$JOULEPATH_REAL_DATA`` when set, else the copies shipped in the
    package (`SURVEY_DIR`)."""
    env = os.environ.get("JOULEPATH_REAL_DATA")
    return Path(env) if env else SURVEY_DIR


@lru_cache(maxsize=4)
def _survey_map(source: int) -> HeightMap:
    from joulepath.terrain import io  # function-level: io imports the formats, which the families do not need

    return io.read(real_data_dir() / SURVEYS[source])


def _survey(p: SurveyParams, n: int, res: float, rng: np.random.Generator) -> np.ndarray:
    from scipy import ndimage

    r_win, r_tex, r_rock = rng.spawn(3)
    src = _survey_map(int(p.source))
    z_src = src.z
    size = (n - 1) * res
    k = int(np.ceil(size / src.resolution)) + 1  # survey cells under the window (+ one for interpolation)
    rows, cols = z_src.shape
    if k > min(rows, cols):
        raise JoulepathError(f"family 'survey' parameter source: {SURVEYS[int(p.source)]} is {cols} × {rows} cells of "
                             f"{src.resolution:g} m, too small for a {size:g} m map")
    # Windows holding data only: the top-left corners whose k × k block has no NaN (summed-area table).
    bad = np.pad(np.cumsum(np.cumsum(~np.isfinite(z_src), 0), 1), ((1, 0), (1, 0)))
    nan_count = bad[k:, k:] - bad[:-k, k:] - bad[k:, :-k] + bad[:-k, :-k]
    corners = np.argwhere(nan_count == 0)
    if corners.size == 0:
        raise JoulepathError(f"family 'survey' parameter source: {SURVEYS[int(p.source)]} has no {size:g} m window "
                             "without nodata")
    i0, j0 = corners[r_win.integers(corners.shape[0])]
    block = z_src[i0 : i0 + k, j0 : j0 + k].astype(np.float64)
    block = p.relief_scale * (block - block.mean())
    t = np.arange(n) * res / src.resolution  # window cell centres in survey cells
    ii, jj = np.meshgrid(t, t, indexing="ij")
    z = ndimage.map_coordinates(block, [ii, jj], order=3, mode="nearest")
    z += _texture(n, res, r_tex, p.texture, (0.1, 1.0))
    return z + _rocks(n, res, r_rock, p.rock_density, p.rock_min, p.rock_max, p.rock_alpha)


_BUILDERS = {
    "ramps": _ramps,
    "met": _met,
    "utias": _utias,
    "seeker": _seeker,
    "quarry": _quarry,
    "gravelpit": _gravelpit,
    "smooth": _smooth,
    "slopes": _slopes,
    "gravel": _gravel,
    "steps": _steps,
    "survey": _survey,
}
