"""Held-out terrains: seeded height maps built by code that shares nothing with the training families.

`joulepath.terrain.families` builds every training terrain from spectrally synthesised Gaussian fields, power-law
half-ellipsoid rocks placed uniformly, and closed-form stamps. None of that is used here (this module imports
nothing from ``families``; a test checks it), so a model that learned the families' generator rather than the
physics shows it on these maps:

* ``bumps``: a sum of ~0.12 bumps per m² of random sign, Gaussian profile of σ log-uniform in 0.3–3 m and steepest
  flank uniform in 2–10°, evaluated as one matrix product (each bump is separable: an outer product of two 1-D
  Gaussians);
* ``waves``: a superposition of 48 plane sinusoids, random directions and phases, wavelengths log-uniform in
  1.5–40 m with amplitude ∝ wavelength, scaled to an RMS slope of 8°, plus 24 short ripples (0.15–0.6 m, 2 mm);
* ``fractal``: diamond-square midpoint displacement (Hurst exponent 0.85) on a 2^m + 1 grid at the map's
  resolution, cropped, scaled to an RMS slope of 6° over 1 m baselines;
* ``boulders``: a gentle ``bumps`` ground (flanks 1–5°) under boulders placed by a Matérn cluster process (parents
  0.06 per m², Poisson(10) boulders each within 2 m of it) with log-normal heights (median 5 cm, σ_ln 0.5, at most
  25 cm) and paraboloid-cap shapes (base radius 1.5–2.5 × the height), merged by their maximum.

`LEFT_OUT_FAMILY` names the training family that the generalist's mixture leaves out entirely
(`joulepath.sim.collection.mixture`), for the Table I held-out protocol.

Randomness: ``numpy.random.default_rng([HELDOUT_STREAM, seed])`` (a stream apart from the families'), one child
generator per ingredient; the same arguments give the same bytes.
"""

from __future__ import annotations

import numpy as np

from joulepath.errors import JoulepathError
from joulepath.terrain.heightmap import HeightMap

HELDOUT_KINDS = ("bumps", "waves", "fractal", "boulders")
"""The held-out terrain kinds `generate_heldout` makes."""
LEFT_OUT_FAMILY = "quarry"
"""The training family left out of the generalist's mixture entirely (terraces with 30° banks, ledges, rubble):
the mixture's nearest kin are ``steps`` (low ledges and terraces) and ``gravel``, so it tests generalisation to a
new composition of features seen separately."""
HELDOUT_STREAM = 0x4E4C44
"""First word of every held-out seed sequence: held-out seed s never reproduces a family's seed s stream."""
_DEG = np.pi / 180.0


def generate_heldout(kind: str, size: float = 40.0, resolution: float = 0.0625, seed: int = 0) -> HeightMap:
    """A ``size`` × ``size`` m held-out height map of ``kind`` (one of `HELDOUT_KINDS`) at ``resolution`` m.

    Parameters
    ----------
    kind : str
    size : float
        Side of the square [m].
    resolution : float
        Cell size [m].
    seed : int

    Returns
    -------
    HeightMap
        ``z`` (n, n), n = round(size / resolution) + 1, origin (0, 0), zero mean.
    """
    if kind not in _KINDS:
        raise JoulepathError(f"unknown held-out terrain {kind!r} (choose from {', '.join(HELDOUT_KINDS)})")
    if not (np.isfinite(size) and np.isfinite(resolution) and size > 0 and resolution > 0):
        raise JoulepathError(f"size and resolution must be positive and finite, got {size} and {resolution}")
    n = int(round(size / resolution)) + 1
    if not 2 <= n <= 4097:
        raise JoulepathError(f"size {size} m at resolution {resolution} m gives {n} cells per side (2 … 4097)")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise JoulepathError(f"seed must be a non-negative integer, got {seed!r}")
    rng = np.random.default_rng([HELDOUT_STREAM, int(seed)])
    z = _KINDS[kind](n, float(resolution), rng)
    return HeightMap(z - z.mean(), resolution, (0.0, 0.0))


# ------------------------------------------------------------------ kinds
def _axis(n: int, res: float) -> np.ndarray:
    return res * np.arange(n)


def _gaussian_bumps(n: int, res: float, rng: np.random.Generator, density: float,
                    sigma: tuple[float, float], flank: tuple[float, float]) -> np.ndarray:
    """(n, n) sum of separable Gaussian bumps: z = Gy · diag(A) · Gxᵀ (one BLAS product for all bumps)."""
    x = _axis(n, res)
    size = x[-1]
    k = max(1, int(rng.poisson(density * (size + 6.0) ** 2)))
    cx, cy = rng.uniform(-3.0, size + 3.0, (2, k))  # centres also just outside, so the borders are not bare
    sig = np.exp(rng.uniform(np.log(sigma[0]), np.log(sigma[1]), k))
    # steepest flank of A·exp(−r²/2σ²) is A/σ·e^(−1/2)
    amp = rng.choice([-1.0, 1.0], k) * np.tan(rng.uniform(flank[0], flank[1], k)) * sig * np.exp(0.5)
    gx = np.exp(-((x[:, None] - cx[None, :]) ** 2) / (2.0 * sig**2))  # (n, k)
    gy = np.exp(-((x[:, None] - cy[None, :]) ** 2) / (2.0 * sig**2))
    return (gy * amp) @ gx.T


def _bumps(n: int, res: float, rng: np.random.Generator) -> np.ndarray:
    return _gaussian_bumps(n, res, rng, 0.12, (0.3, 3.0), (2.0 * _DEG, 10.0 * _DEG))


def _sinusoids(n: int, res: float, rng: np.random.Generator, k: int, wl: tuple[float, float]) -> tuple[
        np.ndarray, np.ndarray]:
    """(n, n) sum of k plane waves of slope amplitude 2π each, and their expected RMS slope."""
    x = _axis(n, res)
    lam = np.exp(rng.uniform(np.log(wl[0]), np.log(wl[1]), k))
    th = rng.uniform(0.0, 2.0 * np.pi, k)
    ph = rng.uniform(0.0, 2.0 * np.pi, k)
    kx, ky = 2.0 * np.pi / lam * np.cos(th), 2.0 * np.pi / lam * np.sin(th)
    amp = lam  # amplitude ∝ wavelength: every wave has the same slope amplitude 2π
    z = np.zeros((n, n))
    for i in range(k):  # cos(a + b) = cos a cos b − sin a sin b: two outer products per wave
        ax, ay = kx[i] * x + ph[i], ky[i] * x
        z += amp[i] * (np.outer(np.cos(ay), np.cos(ax)) - np.outer(np.sin(ay), np.sin(ax)))
    slope_rms = 2.0 * np.pi * np.sqrt(k / 2.0)  # each wave's gradient has RMS 2π/√2; independent phases add
    return z, slope_rms


def _waves(n: int, res: float, rng: np.random.Generator) -> np.ndarray:
    r_long, r_ripple = rng.spawn(2)
    z, s = _sinusoids(n, res, r_long, 48, (1.5, 40.0))
    z *= np.tan(8.0 * _DEG) / s
    ripple, _ = _sinusoids(n, res, r_ripple, 24, (0.15, 0.6))
    return z + 0.002 * ripple / max(np.std(ripple), 1e-300)


def _fractal(n: int, res: float, rng: np.random.Generator, hurst: float = 0.85) -> np.ndarray:
    m = 1
    while m + 1 < n:
        m *= 2
    g = np.zeros((m + 1, m + 1))
    g[:: m, :: m] = rng.standard_normal((2, 2))
    step, scale = m, 1.0
    while step > 1:
        h = step // 2
        scale *= 0.5**hurst
        # diamond: centres of squares from their 4 corners
        c = 0.25 * (g[0:-1:step, 0:-1:step] + g[0:-1:step, step::step] + g[step::step, 0:-1:step]
                    + g[step::step, step::step])
        g[h::step, h::step] = c + scale * rng.standard_normal(c.shape)
        # square: edge midpoints from their (up to 4) neighbours
        for i0, j0 in ((0, h), (h, 0)):
            ii, jj = np.meshgrid(np.arange(i0, m + 1, step), np.arange(j0, m + 1, step), indexing="ij")
            acc = np.zeros(ii.shape)
            cnt = np.zeros(ii.shape)
            for di, dj in ((-h, 0), (h, 0), (0, -h), (0, h)):
                a, b = ii + di, jj + dj
                ok = (a >= 0) & (a <= m) & (b >= 0) & (b <= m)
                acc[ok] += g[a[ok], b[ok]]
                cnt += ok
            g[ii, jj] = acc / cnt + scale * rng.standard_normal(ii.shape)
        step = h
    z = g[:n, :n]
    lag = max(1, int(round(1.0 / res)))  # RMS slope over 1 m baselines
    if n > lag:
        dx, dy = (z[:, lag:] - z[:, :-lag]) / (lag * res), (z[lag:, :] - z[:-lag, :]) / (lag * res)
        rms = np.sqrt(np.mean(dx**2) + np.mean(dy**2))
        z = z * (np.tan(6.0 * _DEG) / rms if rms > 0 else 0.0)
    return z


def _boulders(n: int, res: float, rng: np.random.Generator) -> np.ndarray:
    r_ground, r_parent, r_child = rng.spawn(3)
    z = _gaussian_bumps(n, res, r_ground, 0.1, (1.0, 4.0), (1.0 * _DEG, 5.0 * _DEG))
    size = res * (n - 1)
    parents = r_parent.uniform(-2.0, size + 2.0, (int(r_parent.poisson(0.06 * (size + 4.0) ** 2)), 2))
    counts = r_child.poisson(10.0, parents.shape[0])
    centre = np.repeat(parents, counts, axis=0)
    rad = 2.0 * np.sqrt(r_child.uniform(size=centre.shape[0]))
    ang = r_child.uniform(0.0, 2.0 * np.pi, centre.shape[0])
    bx, by = centre[:, 0] + rad * np.cos(ang), centre[:, 1] + rad * np.sin(ang)
    h = np.minimum(0.05 * np.exp(0.5 * r_child.standard_normal(bx.size)), 0.25)
    base = h * r_child.uniform(1.5, 2.5, bx.size)
    rocks = np.zeros((n, n))
    for x0, y0, hi, ri in zip(bx, by, h, base, strict=True):
        j0, j1 = max(0, int(np.floor((x0 - ri) / res))), min(n, int(np.ceil((x0 + ri) / res)) + 1)
        i0, i1 = max(0, int(np.floor((y0 - ri) / res))), min(n, int(np.ceil((y0 + ri) / res)) + 1)
        if j0 >= j1 or i0 >= i1:
            continue
        dx = res * np.arange(j0, j1) - x0
        dy = res * np.arange(i0, i1) - y0
        cap = hi * (1.0 - (dx[None, :] ** 2 + dy[:, None] ** 2) / ri**2)
        np.maximum(rocks[i0:i1, j0:j1], cap, out=rocks[i0:i1, j0:j1])
    return z + rocks


_KINDS = {"bumps": _bumps, "waves": _waves, "fractal": _fractal, "boulders": _boulders}
