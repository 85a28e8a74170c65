"""Frozen copy of the raster path as it was before the speed-up of issue 9 (commit d8c4cb7), the reference the
fast path is tested against: `reference_raster_features` is the old `raster_features` (same raster, same sample
template), `reference_assemble` the old `assemble_features` (shared with the exact path)."""

from __future__ import annotations

import numpy as np

from joulepath.features.grid import (
    _FLAG_BITS,
    GRID_COLS,
    GRID_ROWS,
    N_CENTRAL,
    EdgeFeatures,
    edge_arguments,
)
from joulepath.features.raster import _REACH, PointRaster, _Template, _template, cloud_raster
from joulepath.lattice import Lattice
from joulepath.rover import RoverSpec


def reference_raster_features(cloud, poses, primitives, lattice: Lattice, spec: RoverSpec, *, sub: int = 1,
                              max_step: float | None = None, max_gap: float = 0.25) -> EdgeFeatures:
    """The old `raster_features` (one chunk: fine for the few thousand edges of a test)."""
    poses, primitives, step, gap_rows = edge_arguments(poses, primitives, spec, max_step, max_gap)
    raster = cloud if isinstance(cloud, PointRaster) else cloud_raster(cloud, sub)
    tmpl = _template(lattice, -spec.geometry.wheelbase / 2.0, raster.sub)
    return _raster_chunk(raster, tmpl, poses, primitives, lattice.length, spec, step, gap_rows)


def fit_plane(
    count: np.ndarray,
    su: np.ndarray,
    sv: np.ndarray,
    sz: np.ndarray,
    suu: np.ndarray,
    svv: np.ndarray,
    suv: np.ndarray,
    suz: np.ndarray,
    svz: np.ndarray,
    szz: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares planes ``z = a + gu·u + gv·v`` from the raw moments of n point sets.

    Parameters
    ----------
    count : (n,) float or int
        Points (or total weight) per set.
    su, sv, sz, suu, svv, suv, suz, svz, szz : (n,) float
        Σu, Σv, Σz, Σu², Σv², Σuv, Σuz, Σvz, Σz² [m, m²] over each set (z relative to any per-set origin, best
        one close to the points so the moments do not cancel).

    Returns
    -------
    gu, gv : (n,) float
        Slopes [m/m]; 0 where the fit is not well posed.
    a : (n,) float
        Height [m] of the plane at u = v = 0, relative to the same origin as z.
    residual : (n,) float
        RMS vertical distance [m] of the points from the plane.
    ok : (n,) bool
        At least 3 points and a non-degenerate (u, v) spread.
    """
    safe = np.maximum(count, 1).astype(np.float64)
    ubar, vbar, zbar = su / safe, sv / safe, sz / safe
    cuu = suu - su * ubar
    cvv = svv - sv * vbar
    cuv = suv - su * vbar
    cuz = suz - su * zbar
    cvz = svz - sv * zbar
    czz = szz - sz * zbar
    det = cuu * cvv - cuv * cuv
    ok = (count >= 3) & (det > 1e-9 * np.maximum(cuu * cvv, 1e-300))
    sdet = np.where(ok, det, 1.0)
    gu = np.where(ok, (cvv * cuz - cuv * cvz) / sdet, 0.0)
    gv = np.where(ok, (cuu * cvz - cuv * cuz) / sdet, 0.0)
    residual = np.sqrt(np.maximum(czz - gu * cuz - gv * cvz, 0.0) / safe)
    return gu, gv, zbar - gu * ubar - gv * vbar, residual, ok


def plane_angles(
    gu: np.ndarray, gv: np.ndarray, curvature: np.ndarray, arc_length: float
) -> tuple[np.ndarray, np.ndarray]:
    """Pitch and roll [rad] of planes ``z = a + gu·u + gv·v`` (slopes in the start frame) along the chord heading.

    Parameters
    ----------
    gu, gv : (n,) float
        Slopes [m/m] along the start heading (u) and to its left (v).
    curvature : (n,) float
        [1/m]; the chord heading is the start yaw + κL/2.
    arc_length : float
        L [m].

    Returns
    -------
    pitch, roll : (n,) float
        The ZYX angles of a body resting on the plane with its yaw on the chord (> 0 = uphill, left side higher).
    """
    half = curvature * arc_length / 2.0
    ca, sa = np.cos(half), np.sin(half)
    slope_fwd = gu * ca + gv * sa
    slope_left = gv * ca - gu * sa
    return np.arctan(slope_fwd), np.arctan2(slope_left, np.sqrt(1.0 + slope_fwd * slope_fwd))


def reference_assemble(
    bcount: np.ndarray,
    bsum: np.ndarray,
    offset: np.ndarray,
    pitch: np.ndarray,
    roll: np.ndarray,
    residual: np.ndarray,
    n_points: np.ndarray,
    fit_ok: np.ndarray,
    reference_z: np.ndarray,
    max_belly: np.ndarray,
    spec: RoverSpec,
    max_step: float,
    gap_rows: int,
) -> EdgeFeatures:
    """Grids (cell means, filled), steps, gaps and flags from per-cell point counts and height sums.

    Shared by the exact path (this module) and the raster path (`joulepath.features.raster`).

    Parameters
    ----------
    bcount : (n, 8, 32) int or float
        Points per band cell (grid column, row): lateral cells 0–3 and 8–11 of the swath.
    bsum : (n, 8, 32) float
        Sum of the cell's point heights [m], relative to any per-edge origin.
    offset : (n,) float
        Height [m] of the fitted plane at the start pivot relative to that origin: grid = cell mean − offset.
    pitch, roll, residual, n_points, reference_z, max_belly : (n,)
        As in `EdgeFeatures`.
    fit_ok : (n,) bool
        Whether the plane fit was well posed (≥ 3 points, non-degenerate); False sets ``no_data``.
    spec, max_step, gap_rows
        Limits; ``gap_rows`` is the longest allowed run of rows without a point in a wheel band.
    """
    n = bcount.shape[0]
    f32 = np.float32
    filled = bcount > 0
    mean = np.divide(bsum, bcount, out=np.zeros(bsum.shape), where=filled)
    mean -= offset[:, None, None]
    mean = mean.astype(f32)
    grid = _fill_linear(mean, filled)  # along travel, per column
    missing = np.isnan(grid)
    if missing.any():  # whole columns empty: across the columns of each row, then zero (the reference)
        across = _fill_linear(np.ascontiguousarray(grid.transpose(0, 2, 1)), ~missing.transpose(0, 2, 1))
        grid = np.nan_to_num(across.transpose(0, 2, 1), nan=0.0)
    coverage = np.count_nonzero(filled.reshape(n, -1), axis=1) / float(GRID_COLS * GRID_ROWS)

    # Data gaps along each wheel band and steps along the filled grid.
    hit = filled.reshape(n, 2, N_CENTRAL, GRID_ROWS).any(axis=2)  # (n, 2 bands, 32)
    gap = _longest_false_run(hit).max(axis=1)
    profile = np.add.reduce(grid.reshape(n, 2, N_CENTRAL, GRID_ROWS), axis=2) / f32(N_CENTRAL)  # (n, 2 bands, 32)
    step = np.abs(profile[:, :, 2:] - profile[:, :, :-2]).max(axis=(1, 2)).astype(np.float64)

    lim = spec.limits
    values = np.stack([np.abs(pitch), np.abs(roll), residual, max_belly, step, gap])  # (6, n), in _FLAG_BITS order
    belly = spec.geometry.belly_clearance
    limits = np.array([lim.max_pitch, lim.max_roll, lim.max_residual, belly, max_step, gap_rows], dtype=np.float64)
    failed = values > limits[:, None]
    failed[5] |= ~fit_ok
    flags = _FLAG_BITS @ failed
    return EdgeFeatures(
        grids=np.ascontiguousarray(grid.transpose(0, 2, 1), dtype=f32),
        pitch=pitch,
        roll=roll,
        residual=residual,
        n_points=np.asarray(n_points).astype(np.int64),
        traversable=flags == 0,
        flags=flags,
        reference_z=reference_z,
        coverage=coverage,
        max_belly=max_belly,
        max_step=step,
    )


def _fill_linear(values: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Fill unknown entries by linear interpolation between the nearest known ones along the last axis.

    Entries before the first or after the last known entry of their line take that entry's value; lines with no
    known entry are NaN.

    Parameters
    ----------
    values : (..., m) float
    known : (..., m) bool
    """
    shape = values.shape
    m = shape[-1]
    v = values.reshape(-1)
    kn = known.reshape(-1, m)
    holes = np.flatnonzero(~kn)
    if holes.size == 0:
        return values.copy()
    out = v.copy()
    kidx = np.flatnonzero(kn)
    if kidx.size == 0:
        out[holes] = np.nan
        return out.reshape(shape)
    # Interior holes lie between two known entries of the same line, so interpolating over the flat index is exact
    # for them; holes before the first / after the last known entry of a line take that entry's value.
    fill = np.interp(holes, kidx, v[kidx])
    has = kn.any(axis=1)
    first = np.argmax(kn, axis=1)
    last = m - 1 - np.argmax(kn[:, ::-1], axis=1)
    line, j = np.divmod(holes, m)
    base = line * m
    fill = np.where(j < first[line], v[base + first[line]], fill)
    fill = np.where(j > last[line], v[base + last[line]], fill)
    out[holes] = np.where(has[line], fill, np.nan)
    return out.reshape(shape)


def _longest_false_run(flags: np.ndarray) -> np.ndarray:
    """Length of the longest run of False along the last axis of a bool array (that axis removed)."""
    m = flags.shape[-1]
    idx = np.arange(m)
    last_true = np.maximum.accumulate(np.where(flags, idx, -1), axis=-1)
    return (idx - last_true).max(axis=-1)


def _raster_chunk(
    raster: PointRaster,
    tmpl: _Template,
    poses: np.ndarray,
    primitives: np.ndarray,
    arc_length: float,
    spec: RoverSpec,
    max_step: float,
    gap_rows: int,
) -> EdgeFeatures:
    n = poses.shape[0]
    k = raster.sub * raster.sub
    nx, ny = raster.shape
    # World position in raster cells of every sample: (u + iv)·e^{iθ}/cell + pivot, as one complex product.
    inv = 1.0 / raster.cell
    rot = np.exp(1j * poses[:, 2]) * inv
    origin = (poses[:, 0] - raster.lo[0]) * inv + 1j * ((poses[:, 1] - raster.lo[1]) * inv)
    f = tmpl.w[primitives] * rot[:, None]
    f += origin[:, None]
    # Truncation is floor() for samples on the raster (≥ 0); a sample in (−1, 0) lands in row or column 0, which is
    # empty by construction (the raster starts one cell before the first point), like a sample off the raster.
    ij = f.view(np.float64).astype(np.int64).reshape(n, -1, 2)
    flat = ij[..., 1] * nx
    flat += ij[..., 0]
    margin = _REACH * inv
    safe_x = (origin.real >= margin) & (origin.real < nx - margin)
    if not np.all(safe_x & (origin.imag >= margin) & (origin.imag < ny - margin)):  # some samples may lie off it
        inside = (ij[..., 0].view(np.uint64) < nx) & (ij[..., 1].view(np.uint64) < ny)
        flat = np.where(inside, flat, raster.empty_index)
    st = np.take(raster.stats, np.take(raster.index, flat), axis=0)  # (n, S, 11): moments of the cells' points, top

    # Plane: the exact least-squares fit over the points of the sampled raster cells, from their moments summed per
    # edge, in the raster's axes (x, y relative to its corner; fit_plane centres the moments, so that loses nothing
    # on maps up to kilometres); then moved to the pivot and the slopes rotated into the start frame.
    mom = tmpl.ones @ st  # (n, 11): a matrix product is the fastest sum over the samples
    n1, sx, sy, sxx, syy, sxy, sz, sxz, syz, szz = mom[:, :-1].T
    gx, gy, ref, residual, ok = fit_plane(n1, sx, sy, sz, sxx, syy, sxy, sxz, syz, szz)
    ref += gx * (poses[:, 0] - raster.lo[0])
    ref += gy * (poses[:, 1] - raster.lo[1])
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    gu, gv = c * gx + s * gy, c * gy - s * gx
    reference_z = np.where(n1 > 0, ref + raster.centre_z, np.nan)
    pitch, roll = plane_angles(gu, gv, tmpl.curvatures[primitives], arc_length)

    # Belly: highest raster-cell maximum of the central band above the plane (at the sample position).
    nb = 2 * N_CENTRAL * GRID_ROWS * k  # samples of the two wheel bands (they come first)
    uvc = tmpl.central[primitives]
    above = st[:, nb:, -1] - ref[:, None]
    above -= gu[:, None] * uvc[:, 0]
    above -= gv[:, None] * uvc[:, 1]
    max_belly = above.max(axis=1)

    per_cell = (n, 2 * N_CENTRAL, GRID_ROWS, k)
    bcount = st[:, :nb, 0].reshape(per_cell).sum(axis=3)
    bsum = st[:, :nb, 6].reshape(per_cell).sum(axis=3)
    return reference_assemble(
        bcount, bsum, ref, pitch, roll, residual, n1, ok, reference_z, max_belly, spec, max_step, gap_rows
    )
