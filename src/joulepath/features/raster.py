"""The fast path: wheel-trace grids and safety checks sampled from a per-terrain point-statistics raster.

:func:`edge_features` (``joulepath.features.grid``) is the definition: every cloud point is placed in its
trajectory-aligned cell by exact arc coordinates. That needs a point query per edge (≈ 490 candidates), which costs
≈ 1 ms per planner node of 9 edges. Here the cloud is summarised once per terrain on a fine world-aligned raster
(``sub`` × ``sub`` raster cells per 6.25 cm grid cell: 6.25 cm by default, 3.125 cm for ``sub = 2``) holding, per
occupied raster cell, the point moments (Σ1, Σx, Σy, Σx², Σy², Σxy, Σz, Σxz, Σyz, Σz²) and the highest point. An edge
then reads, for each of its 32 × 12 swath cells, the ``sub²`` raster cells under the cell's sub-cell centres (fixed
per primitive, moved to the edge's pose: a complex product, a floor and two gathers), sums the moments, and runs
the exact path's arithmetic on them:

* cell mean = Σz / Σ1 over the cell's sampled raster cells (empty cells filled along travel as the exact path, to
  within 1e-9 m: `grid._fill_lines_fast`);
* plane fit, residual: the exact least-squares fit over the points of the sampled raster cells (from their moments);
* belly = highest raster-cell maximum in the central band above the plane; steps, gaps, coverage as exact.

The result is an approximation of the exact features: a point is counted in the cell whose sub-cell centre falls
in its raster cell, so points within about one raster cell of a cell boundary may be counted in the neighbouring
cell (or twice, or not at all, on a rotated edge). ``docs/features.md`` gives the measured differences to the
exact path and where each path is used (exact for datasets, training and evaluation; this one for planning).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np

from joulepath.features.grid import (
    CELL,
    GRID_ROWS,
    N_CENTRAL,
    N_LATERAL,
    SWATH_HALF_WIDTH,
    EdgeFeatures,
    _empty_features,
    assemble_features,
    edge_arguments,
    fit_plane,
)
from joulepath.lattice import Lattice, arc_poses
from joulepath.rover import RoverSpec
from joulepath.terrain.pointcloud import PointCloud

RASTER_SUB = 1
"""Raster cells per grid cell side in the default raster (1: 6.25 cm raster cells, the speed the planner needs;
2 halves the energy difference to the exact path at 2.5× the time, see docs/features.md)."""
_CHUNK = 512
"""Edges per internal chunk."""
_LATERAL_ORDER = np.r_[0:N_CENTRAL, N_LATERAL - N_CENTRAL : N_LATERAL, N_CENTRAL : N_LATERAL - N_CENTRAL]
"""Swath lateral cells in sample order: left band, right band (grid-column order), then the central band."""
_REACH = 2.5
"""Distance [m] from an edge's start pivot beyond which no swath sample lies (≈ 1.69 m + 0.375 m, with margin)."""


_MOMENTS = ("n", "x", "y", "xx", "yy", "xy", "z", "xz", "yz", "zz")
"""Columns of `PointRaster.stats` before the last (``top``): Σ1, Σx, Σy, Σx², Σy², Σxy, Σz, Σxz, Σyz, Σz²."""


@dataclass(frozen=True, eq=False)
class PointRaster:
    """Per-cell point statistics of a cloud on a regular xy grid (built once per cloud, cached).

    Attributes
    ----------
    lo : (2,) float64
        xy [m] of the raster's lower-left corner; the moments' x, y are relative to it.
    cell : float
        Raster cell size [m] (``CELL / sub``).
    sub : int
        Raster cells per grid cell side.
    shape : (int, int)
        (nx, ny) cells; cell (ix, iy) has flat index ``iy * nx + ix``.
    index : (nx * ny + 1,) int32
        Row of ``stats`` for each cell (the last entry, read for samples off the raster, and every empty cell point
        to the empty row 0), so only occupied cells are stored.
    stats : (m + 1, 11) float64
        Per occupied cell (row 0: empty): the point moments of `_MOMENTS` (x, y relative to ``lo``, z relative to
        ``centre_z`` [m, m²]) and the highest point [m] relative to ``centre_z`` (−inf for row 0).
    centre_z : float
        Mean height [m] of the cloud.
    """

    lo: np.ndarray
    cell: float
    sub: int
    shape: tuple[int, int]
    index: np.ndarray
    stats: np.ndarray
    centre_z: float

    @property
    def empty_index(self) -> int:
        """Flat cell index that reads the empty row (for samples off the raster)."""
        return self.shape[0] * self.shape[1]


def build_raster(points: np.ndarray, sub: int = RASTER_SUB) -> PointRaster:
    """Point statistics of ``points`` (N, 3) float [m] on raster cells of ``CELL / sub``."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] == 0:
        raise ValueError(f"cloud must be a non-empty (N, 3) array of points, got shape {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError("cloud holds non-finite coordinates")
    cell = CELL / int(sub)
    lo = points[:, :2].min(axis=0) - cell
    xy = points[:, :2] - lo
    ij = np.floor(xy / cell).astype(np.int64)
    nx, ny = (int(v) for v in ij.max(axis=0) + 2)
    centre_z = float(points[:, 2].mean())
    cells, row = np.unique(ij[:, 1] * nx + ij[:, 0], return_inverse=True)
    row += 1  # row 0 is the empty cell
    x, y, z = xy[:, 0], xy[:, 1], points[:, 2] - centre_z
    m = cells.size + 1
    cols = (None, x, y, x * x, y * y, x * y, z, x * z, y * z, z * z)
    stats = np.empty((m, len(_MOMENTS) + 1))
    for j, w in enumerate(cols):
        stats[:, j] = np.bincount(row, w, minlength=m)
    top = np.full(m, -np.inf)
    np.maximum.at(top, row, z)
    stats[:, -1] = top
    stats[0] = 0.0
    stats[0, -1] = -np.inf
    index = np.zeros(nx * ny + 1, dtype=np.int32)
    index[cells] = np.arange(1, m, dtype=np.int32)
    return PointRaster(lo=lo, cell=cell, sub=int(sub), shape=(nx, ny), index=index, stats=stats, centre_z=centre_z)


_CACHE: dict[tuple[int, int], PointRaster] = {}
"""PointRaster of live PointCloud objects, keyed by (id(), sub) and dropped when the cloud dies."""


def cloud_raster(cloud: PointCloud | np.ndarray, sub: int = RASTER_SUB) -> PointRaster:
    """The `PointRaster` of ``cloud`` (PointCloud or (N, 3) float); cached per PointCloud object and ``sub``."""
    if not isinstance(cloud, PointCloud):
        return build_raster(np.asarray(cloud, dtype=np.float64), sub)
    key = (id(cloud), int(sub))
    hit = _CACHE.get(key)
    if hit is None:
        hit = _CACHE[key] = build_raster(cloud.points, sub)
        weakref.finalize(cloud, _CACHE.pop, key, None)
    return hit


@dataclass(frozen=True, eq=False)
class _Template:
    """Sample positions of every primitive's swath in its start frame, ordered (lateral cell, row, sub-cell).

    Attributes
    ----------
    curvatures : (p,) float
        [1/m] per primitive id.
    ones : (S,) float
        Ones (to sum over the samples with a matrix product).
    central : (p, 2, S_c) float
        (u, v) [m] of the central-band samples (the last S_c = 4 · 32 · sub² samples).
    w : (p, S) complex
        u + i·v [m] of each sample.
    chord : (p, 2) float
        cos, sin of half the primitive's heading change (κL/2): the chord heading relative to the start yaw.

    The S = 12 · 32 · sub² samples are ordered (lateral cell, row, sub-cell) with the lateral cells in the order
    of `_LATERAL_ORDER`: the 8 band cells first (grid-column order), then the 4 central ones.
    """

    curvatures: np.ndarray
    ones: np.ndarray
    central: np.ndarray
    w: np.ndarray
    chord: np.ndarray


_TEMPLATES: dict[tuple, _Template] = {}


def _template(lattice: Lattice, s_start: float, sub: int) -> _Template:
    """The sample positions of the sub-cell centres of the 12 × 32 swath cells of each primitive (cached)."""
    key = (lattice.length, lattice.max_curvature, lattice.n, float(s_start), int(sub))
    hit = _TEMPLATES.get(key)
    if hit is not None:
        return hit
    curv = np.asarray(lattice.curvatures, dtype=np.float64)
    offs = (np.arange(sub) + 0.5) / sub
    row = (np.arange(GRID_ROWS)[:, None] + offs[None, :]).reshape(-1)  # (32·sub,) in row units
    lat = (np.arange(N_LATERAL)[:, None] + offs[None, :]).reshape(-1)  # (12·sub,)
    s = s_start + row * CELL
    d = SWATH_HALF_WIDTH - lat * CELL
    c = arc_poses(np.zeros((curv.size, 3)), curv, s)  # (p, 32·sub, 3)
    nx, ny = -np.sin(c[..., 2]), np.cos(c[..., 2])
    u = c[:, None, :, 0] + d[None, :, None] * nx[:, None, :]  # (p, 12·sub, 32·sub)
    v = c[:, None, :, 1] + d[None, :, None] * ny[:, None, :]
    # (p, lat, sub_d, row, sub_s) → (p, lat (band cells first), row, sub_d, sub_s)
    shape = (curv.size, N_LATERAL, sub, GRID_ROWS, sub)
    u = u.reshape(shape)[:, _LATERAL_ORDER].transpose(0, 1, 3, 2, 4).reshape(curv.size, -1)
    v = v.reshape(shape)[:, _LATERAL_ORDER].transpose(0, 1, 3, 2, 4).reshape(curv.size, -1)
    nb = 2 * N_CENTRAL * GRID_ROWS * sub * sub
    central = np.ascontiguousarray(np.stack([u[:, nb:], v[:, nb:]], axis=1))
    half = curv * lattice.length / 2.0  # the arithmetic of `plane_angles`
    out = _TEMPLATES[key] = _Template(
        curvatures=curv,
        ones=np.ones(u.shape[1]),
        central=central,
        w=u + 1j * v,
        chord=np.stack([np.cos(half), np.sin(half)], axis=1),
    )
    return out


def raster_features(
    cloud: PointCloud | np.ndarray | PointRaster,
    poses: np.ndarray,
    primitives: np.ndarray,
    lattice: Lattice,
    spec: RoverSpec,
    *,
    max_step: float | None = None,
    max_gap: float = 0.25,
    sub: int = RASTER_SUB,
    chunk: int = _CHUNK,
) -> EdgeFeatures:
    """Wheel-trace grids and safety checks of n edges from the cloud's point raster (fast, approximate).

    Same parameters and result type as :func:`joulepath.features.grid.edge_features`, plus:

    Parameters
    ----------
    cloud : PointCloud, (N, 3) float or PointRaster
        A ``PointCloud``'s raster is built once (≈ 0.1 s per 400k points) and cached for the object's lifetime.
    sub : int
        Raster cells per 6.25 cm grid cell side (default 1: 6.25 cm raster cells; 2: 3.125 cm).

    Returns
    -------
    EdgeFeatures
        ``n_points`` is the sum of the sampled raster cells' counts (approximately the swath's point count).
    """
    poses, primitives, step, gap_rows = edge_arguments(poses, primitives, spec, max_step, max_gap)
    n = poses.shape[0]
    if n == 0:
        return _empty_features()
    raster = cloud if isinstance(cloud, PointRaster) else cloud_raster(cloud, sub)
    tmpl = _template(lattice, -spec.geometry.wheelbase / 2.0, raster.sub)
    chunk = max(int(chunk), 1)
    parts = [
        _raster_chunk(
            raster, tmpl, poses[i : i + chunk], primitives[i : i + chunk], lattice.length, spec, step, gap_rows
        )
        for i in range(0, n, chunk)
    ]
    return parts[0] if len(parts) == 1 else EdgeFeatures.concatenate(parts)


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
    xy = poses[:, :2] - raster.lo  # (n, 2) pivots relative to the raster's corner [m]
    heading = np.exp(1j * poses[:, 2])  # (n,) cos θ + i sin θ
    flat = None
    if n <= _FEW and (n == 1 or (poses[1:] == poses[0]).all()):  # one planner node: its pivot's cell offsets
        flat = _node_cells(raster, tmpl, xy[0].tolist(), float(poses[0, 2]), heading[:1], primitives)
    if flat is None:
        flat = _sample_cells(raster, tmpl, xy, heading, primitives)
    st = raster.stats.take(raster.index.take(flat), axis=0)  # (n, S, 11): moments of the cells' points, top

    # Plane: the exact least-squares fit over the points of the sampled raster cells, from their moments summed per
    # edge, in the raster's axes (x, y relative to its corner; fit_plane centres the moments, so that loses nothing
    # on maps up to kilometres); then moved to the pivot and the slopes rotated into the start frame.
    mom = tmpl.ones @ st  # (n, 11): a matrix product is the fastest sum over the samples
    chord = tmpl.chord.take(primitives, axis=0)  # (n, 2): cos, sin of the chord heading relative to the start
    planes = _planes_few if n <= _FEW else _planes_many
    gu, gv, ref, residual, ok, pitch, roll = planes(mom, xy, heading, chord)
    n1 = mom[:, 0]
    reference_z = ref + raster.centre_z
    if not n1.all():
        reference_z[n1 == 0] = np.nan

    # Belly: highest raster-cell maximum of the central band above the plane (at the sample position).
    nb = 2 * N_CENTRAL * GRID_ROWS * k  # samples of the two wheel bands (they come first)
    uvc = tmpl.central.take(primitives, axis=0)
    above = st[:, nb:, -1] - ref[:, None]
    above -= gu[:, None] * uvc[:, 0]
    above -= gv[:, None] * uvc[:, 1]
    max_belly = above.max(axis=1)

    per_cell = (n, 2 * N_CENTRAL, GRID_ROWS, k)
    bcount = st[:, :nb, 0].reshape(per_cell)
    bsum = st[:, :nb, 6].reshape(per_cell)
    if k > 1:
        bcount, bsum = bcount.sum(axis=3), bsum.sum(axis=3)
    else:
        bcount, bsum = bcount[..., 0], bsum[..., 0]
    return assemble_features(
        bcount, bsum, ref, pitch, roll, residual, n1, ok, reference_z, max_belly, spec, max_step, gap_rows,
        fast_fill=True,
    )


def _sample_cells(
    raster: PointRaster, tmpl: _Template, xy: np.ndarray, heading: np.ndarray, primitives: np.ndarray
) -> np.ndarray:
    """(n, S) int64 flat raster cell of every sample of n edges (`PointRaster.empty_index` off the raster).

    The world position in raster cells of every sample is (u + iv)·e^{iθ}/cell + pivot, one complex product;
    ``xy`` (n, 2) are the pivots relative to the raster corner [m], ``heading`` (n,) e^{iθ}.
    """
    nx, ny = raster.shape
    inv = 1.0 / raster.cell
    lo, hi = xy.min(axis=0) * inv, xy.max(axis=0) * inv
    f = tmpl.w.take(primitives, axis=0)
    f *= (heading * inv)[:, None]
    f += xy.view(np.complex128) * inv  # (n, 1): x + iy of the pivot [raster cells]
    # Truncation is floor() for samples on the raster (≥ 0); a sample in (−1, 0) lands in row or column 0, which is
    # empty by construction (the raster starts one cell before the first point), like a sample off the raster.
    ij = f.view(np.float64).astype(np.int64)  # (n, 2 S): x, y cell of each sample, interleaved
    flat = ij[:, 1::2] * nx
    flat += ij[:, 0::2]
    reach = _REACH * inv  # no sample lies farther than this from its pivot [raster cells]
    if not (lo[0] >= reach and lo[1] >= reach and hi[0] < nx - reach and hi[1] < ny - reach):
        inside = (ij[:, 0::2].view(np.uint64) < nx) & (ij[:, 1::2].view(np.uint64) < ny)  # off the raster: empty row
        flat = np.where(inside, flat, raster.empty_index)
    return flat


_OFFSETS: dict[tuple, np.ndarray | int] = {}
"""`_node_cells`' tables: per (raster width, cell, template, yaw, rounded fractional pivot cell) the (p, S) flat cell
offsets of every primitive's samples, or how often the key was seen before its table is built (at the second
sighting; −1: refused)."""
_OFFSETS_MAX = 4096
"""Keys `_OFFSETS` holds at most (lattice mode needs heading bins × a few fractions; hybrid poses rarely repeat)."""
_TABLES_MAX = 512
"""Tables `_OFFSETS` builds at most (27 kB each for 9 primitives at ``sub = 1``: ≤ 14 MB)."""
_TABLES_BUILT = [0]
_FRACTION_DIGITS = 9
"""Pivots whose fractional cell position agrees to this many decimals share a table."""
_TIE = 1e-6
"""A table is refused when a sample lies within this [raster cells] of a cell boundary, where the pivot's own
fraction (within 5e-10 of the key's) could floor it the other way."""


def _node_cells(
    raster: PointRaster, tmpl: _Template, pivot: list[float], yaw: float, heading: np.ndarray, primitives: np.ndarray
) -> np.ndarray | None:
    """`_sample_cells` for edges that all start at one pose (a planner node), from a cached table; None: not cached.

    The lattice planner's states repeat the same headings at the same fractional raster position (its 0.125 m
    cells are 2 raster cells), so a sample's cell is the pivot's cell plus an offset fixed per (heading,
    primitive): floor(o + d) = floor(o) + floor(frac(o) + d) for pivot o and rotated sample offset d. The table is
    built from the exact ``d`` of `_sample_cells` and refused if any frac + d lies within `_TIE` of an integer, so
    a cached result equals `_sample_cells`' exactly (tested); off-raster pivots, unseen keys and ties return None.
    """
    inv = 1.0 / raster.cell
    ox, oy = pivot[0] * inv, pivot[1] * inv
    ix, iy = math.floor(ox), math.floor(oy)
    nx, ny = raster.shape
    reach = _REACH * inv
    if not (reach <= ix and ix + 1 < nx - reach and reach <= iy and iy + 1 < ny - reach):
        return None
    fx, fy = round(ox - ix, _FRACTION_DIGITS), round(oy - iy, _FRACTION_DIGITS)
    key = (nx, raster.cell, id(tmpl), yaw, fx, fy)  # what the offsets depend on (templates live for good)
    table = _OFFSETS.get(key, 0)
    if isinstance(table, int):  # not built: count the sighting, build at the second one
        if table <= 0 or _TABLES_BUILT[0] >= _TABLES_MAX:
            if table == 0 and len(_OFFSETS) < _OFFSETS_MAX:
                _OFFSETS[key] = 1
            return None
        _TABLES_BUILT[0] += 1
        f = tmpl.w * (heading[0] * inv)  # (p, S): the same rotated offsets as `_sample_cells`
        f += complex(fx, fy)
        part = f.view(np.float64)
        if np.abs(part - np.round(part)).min() < _TIE:
            _OFFSETS[key] = table = -1  # a sample on a cell boundary: never cached
        else:
            ij = np.floor(part).astype(np.int64)
            table = _OFFSETS[key] = ij[:, 1::2] * nx + ij[:, 0::2]
        if isinstance(table, int):
            return None
    return table.take(primitives, axis=0) + (iy * nx + ix)


_FEW = 16
"""Batches of at most this many edges (the planner's 9 successors) fit their planes in Python floats."""


def _planes_many(
    mom: np.ndarray, xy: np.ndarray, heading: np.ndarray, chord: np.ndarray
) -> tuple[np.ndarray, ...]:
    """Planes of n edges from their summed raster moments, vectorised.

    Parameters
    ----------
    mom : (n, 11) float
        Σ of `PointRaster.stats` over each edge's samples (x, y relative to the raster corner).
    xy : (n, 2) float
        Pivots relative to the raster corner [m].
    heading : (n,) complex
        e^{iθ} of the start yaw.
    chord : (n, 2) float
        cos, sin of the chord heading relative to the start yaw.

    Returns
    -------
    gu, gv, ref, residual, ok, pitch, roll : (n,) arrays
        Start-frame slopes [m/m], plane height at the pivot relative to ``centre_z`` [m], RMS residual [m], fit
        well posed, pitch and roll [rad] (`fit_plane` and `plane_angles`' arithmetic).
    """
    n1, sx, sy, sxx, syy, sxy, sz, sxz, syz, szz = mom[:, :-1].T
    gx, gy, ref, residual, ok = fit_plane(n1, sx, sy, sz, sxx, syy, sxy, sxz, syz, szz)
    ref += gx * xy[:, 0]
    ref += gy * xy[:, 1]
    c, s = heading.real, heading.imag
    gu, gv = c * gx + s * gy, c * gy - s * gx
    ca, sa = chord.T
    slope_fwd = gu * ca + gv * sa
    slope_left = gv * ca - gu * sa
    pitch = np.arctan(slope_fwd)
    roll = np.arctan2(slope_left, np.sqrt(1.0 + slope_fwd * slope_fwd))
    return gu, gv, ref, residual, ok, pitch, roll


def _planes_few(
    mom: np.ndarray, xy: np.ndarray, heading: np.ndarray, chord: np.ndarray
) -> tuple[np.ndarray, ...]:
    """`_planes_many` for a few edges, edge by edge in Python floats: the same arithmetic in the same order (IEEE
    double either way; ``math.atan``/``atan2`` may differ from numpy's in the last bit), without the ≈ 60 numpy calls
    on 9-element arrays that cost more than the arithmetic (tested equal to 1e-12)."""
    rows = []
    for (cnt, sx, sy, sxx, syy, sxy, sz, sxz, syz, szz, _), (x0, y0), th, (ca, sa) in zip(
        mom.tolist(), xy.tolist(), heading.tolist(), chord.tolist(), strict=True
    ):
        safe = cnt if cnt > 1.0 else 1.0
        ubar, vbar, zbar = sx / safe, sy / safe, sz / safe
        cuu = sxx - sx * ubar
        cvv = syy - sy * vbar
        cuv = sxy - sx * vbar
        cuz = sxz - sx * zbar
        cvz = syz - sy * zbar
        czz = szz - sz * zbar
        det = cuu * cvv - cuv * cuv
        ok = cnt >= 3 and det > 1e-9 * max(cuu * cvv, 1e-300)
        gx = (cvv * cuz - cuv * cvz) / det if ok else 0.0
        gy = (cuu * cvz - cuv * cuz) / det if ok else 0.0
        residual = math.sqrt(max(czz - gx * cuz - gy * cvz, 0.0) / safe)
        ref = zbar - gx * ubar - gy * vbar
        ref += gx * x0
        ref += gy * y0
        c, s = th.real, th.imag
        gu, gv = c * gx + s * gy, c * gy - s * gx
        fwd = gu * ca + gv * sa
        left = gv * ca - gu * sa
        rows.append((gu, gv, ref, residual, ok, math.atan(fwd), math.atan2(left, math.sqrt(1.0 + fwd * fwd))))
    gu, gv, ref, residual, ok, pitch, roll = np.array(rows, dtype=np.float64).T
    return gu, gv, ref, residual, ok.astype(bool), pitch, roll
