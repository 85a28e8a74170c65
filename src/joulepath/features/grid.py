"""Wheel-trace grids and the geometric safety check of lattice edges, vectorised over many edges.

An *edge* is a start pose ``(x, y, yaw)`` plus a primitive (a constant-curvature arc, ``joulepath.lattice``).
Its *swath* is the strip of ground the rover sweeps: arc length ``s ∈ [−wheelbase/2, −wheelbase/2 + 2.0 m)``
(rear axle at the start to front axle at the end) and signed lateral offset ``d ∈ (−0.375, 0.375] m``
(positive = left of the path), measured exactly in the arc's own coordinates (polar coordinates around the
turning centre; a straight line is the limit κ → 0).

For every edge :func:`edge_features` returns

* a plane fitted by least squares to all swath points, as pitch, roll and RMS residual, and the safety flags;
* the 32 × 8 wheel-trace grid: cell means on 6.25 cm × 6.25 cm cells (32 rows along ``s``, 12 lateral cells of
  which the central 4 are dropped), empty cells filled by linear interpolation, elevations relative to the
  fitted plane's height at the start pivot.

The exact definition is in ``docs/features.md``. All work is done with flat numpy arrays over the candidate
points of all edges at once (no Python loop over edges).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, fields

import numpy as np

from joulepath.lattice import Lattice, arc_poses
from joulepath.rover import RoverSpec
from joulepath.terrain.index import GridIndex
from joulepath.terrain.pointcloud import PointCloud

CELL = 0.0625
"""Grid cell size [m], along the arc and laterally."""
GRID_ROWS = 32
"""Rows of the grid along the arc: 32 × 6.25 cm = 2.0 m = arc length 1.375 m + wheelbase 0.625 m."""
N_LATERAL = 12
"""Lateral cells of the full swath (0.75 m), before the central band is dropped."""
N_CENTRAL = 4
"""Central lateral cells dropped from the grid (0.25 m under the belly)."""
GRID_COLS = N_LATERAL - N_CENTRAL
"""Columns of the returned grid: cols 0–3 left band (outermost first), cols 4–7 right band (innermost first)."""
SWATH_HALF_WIDTH = N_LATERAL * CELL / 2.0
"""Half width of the full swath (12 cells × 6.25 cm / 2 = 0.375 m, the rover's wheel-track width) [m]."""

# Safety-check flags (bit mask in EdgeFeatures.flags).
FLAG_PITCH = 1
"""|pitch| > spec.limits.max_pitch."""
FLAG_ROLL = 2
"""|roll| > spec.limits.max_roll."""
FLAG_RESIDUAL = 4
"""RMS residual > spec.limits.max_residual."""
FLAG_BELLY = 8
"""A central-band point lies more than spec.geometry.belly_clearance above the fitted plane."""
FLAG_STEP = 16
"""A wheel band rises or drops more than ``max_step`` within 2 rows (12.5 cm) along the arc."""
FLAG_NO_DATA = 32
"""A wheel band has a gap longer than ``max_gap`` along the arc without a single point (or the edge is off the map)."""

FLAG_NAMES = {
    FLAG_PITCH: "pitch",
    FLAG_ROLL: "roll",
    FLAG_RESIDUAL: "residual",
    FLAG_BELLY: "belly",
    FLAG_STEP: "step",
    FLAG_NO_DATA: "no_data",
}

_INDEX_CELL = 0.0625
"""Bucket size [m] of the spatial index built over the cloud."""
_N_SUB = 4
"""Pieces per swath along s for the candidate query (each covered by a grown quadrilateral)."""
_CHUNK = 256
"""Edges processed per internal chunk: small enough that the per-candidate arrays stay in the CPU cache."""
_FLAG_BITS = np.array([FLAG_PITCH, FLAG_ROLL, FLAG_RESIDUAL, FLAG_BELLY, FLAG_STEP, FLAG_NO_DATA], dtype=np.int64)
"""The flags in the order `assemble_features` tests them."""
_BAND = np.r_[0:N_CENTRAL, N_LATERAL - N_CENTRAL : N_LATERAL]
"""Lateral cells of the two wheel bands, in grid-column order."""


@dataclass(frozen=True, eq=False)
class EdgeFeatures:
    """Features and safety-check results of n edges.

    Attributes
    ----------
    grids : (n, 32, 8) float32
        Wheel-trace grids [m], relative to ``reference_z``. Row 0 is the rear axle at the start.
    pitch : (n,) float64
        Pitch [rad] of the fitted plane along the edge's chord heading; > 0 = uphill in the direction of travel.
    roll : (n,) float64
        Roll [rad] of the fitted plane about the (pitched) chord heading; > 0 = left side higher.
    residual : (n,) float64
        RMS vertical distance [m] of the swath points from the fitted plane.
    n_points : (n,) int64
        Cloud points inside the swath.
    traversable : (n,) bool
        ``flags == 0``.
    flags : (n,) int64
        Bit mask of the failed checks (``FLAG_*`` constants of this module).
    reference_z : (n,) float64
        Absolute height [m] of the fitted plane at the start pivot; ``grids`` are relative to it.
    coverage : (n,) float64
        Fraction of the 32 × 8 band cells that held at least one point (the rest were interpolated).
    max_belly : (n,) float64
        Highest central-band point above the fitted plane [m] (−inf where the central band is empty).
    max_step : (n,) float64
        Largest rise or drop [m] within 12.5 cm along either wheel band of the (filled) grid.
    """

    grids: np.ndarray
    pitch: np.ndarray
    roll: np.ndarray
    residual: np.ndarray
    n_points: np.ndarray
    traversable: np.ndarray
    flags: np.ndarray
    reference_z: np.ndarray
    coverage: np.ndarray
    max_belly: np.ndarray
    max_step: np.ndarray

    def __len__(self) -> int:
        return int(self.grids.shape[0])

    def take(self, index: np.ndarray) -> EdgeFeatures:
        """The features of a subset of edges, ``index`` an int or boolean array over the n edges."""
        return EdgeFeatures(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    @staticmethod
    def concatenate(parts: list[EdgeFeatures]) -> EdgeFeatures:
        """Features of several batches, one after the other."""
        if not parts:
            return _empty_features()
        names = [f.name for f in fields(EdgeFeatures)]
        return EdgeFeatures(**{name: np.concatenate([getattr(p, name) for p in parts]) for name in names})

    def reasons(self, i: int) -> list[str]:
        """Names of the checks edge ``i`` failed (empty when traversable)."""
        return [name for bit, name in FLAG_NAMES.items() if int(self.flags[i]) & bit]


def edge_features(
    cloud: PointCloud | np.ndarray,
    poses: np.ndarray,
    primitives: np.ndarray,
    lattice: Lattice,
    spec: RoverSpec,
    *,
    max_step: float | None = None,
    max_gap: float = 0.25,
    chunk: int = _CHUNK,
) -> EdgeFeatures:
    """Wheel-trace grids and safety checks of n edges.

    Parameters
    ----------
    cloud : PointCloud or (N, 3) float
        Terrain points [m]. For a ``PointCloud`` the spatial index is built once and cached for the object's
        lifetime (``cloud_data``).
    poses : (n, 3) float
        Start poses (x [m], y [m], yaw [rad]) of the rover's pivot.
    primitives : (n,) int
        Primitive ids into ``lattice``.
    lattice : Lattice
    spec : RoverSpec
        Supplies the wheelbase (where the swath starts), the limits and the belly clearance.
    max_step : float, optional
        Largest rise or drop [m] allowed within 12.5 cm along a wheel band; default ``spec.geometry.wheel_radius``.
        ``numpy.inf`` disables the check.
    max_gap : float
        Longest stretch [m] along the arc that a wheel band may have without a single point (0.25 m = 4 rows).
    chunk : int
        Edges per internal batch.

    Returns
    -------
    EdgeFeatures
    """
    poses, primitives, step, gap_rows = edge_arguments(poses, primitives, spec, max_step, max_gap)
    n = poses.shape[0]
    if n == 0:
        return _empty_features()
    data = cloud_data(cloud)
    curvature = lattice.curvature(primitives)
    chunk = max(int(chunk), 1)
    parts = [
        _features_chunk(data, poses[i : i + chunk], curvature[i : i + chunk], lattice.length, spec, step, gap_rows)
        for i in range(0, n, chunk)
    ]
    return parts[0] if len(parts) == 1 else EdgeFeatures.concatenate(parts)


def edge_arguments(
    poses: np.ndarray, primitives: np.ndarray, spec: RoverSpec, max_step: float | None, max_gap: float
) -> tuple[np.ndarray, np.ndarray, float, int]:
    """Checked ``poses`` (n, 3) float64 and ``primitives`` (n,) int64, the step limit [m] (default the wheel radius)
    and the longest allowed gap in rows, for :func:`edge_features` and the raster path."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    primitives = np.asarray(primitives, dtype=np.int64).reshape(-1)
    if poses.shape[0] != primitives.shape[0]:
        raise ValueError(f"{poses.shape[0]} poses but {primitives.shape[0]} primitives")
    step = spec.geometry.wheel_radius if max_step is None else float(max_step)
    return poses, primitives, step, int(np.floor(max_gap / CELL + 1e-9))


# --------------------------------------------------------------------------------------------------------------
# Cloud preparation (cached)


@dataclass(frozen=True, eq=False)
class CloudData:
    """A cloud prepared for swath queries: its GridIndex and bucket-ordered, centred float32 coordinates.

    Attributes
    ----------
    index : GridIndex
        Over the cloud's xy (6.25 cm buckets).
    x, y, z : (N,) float32
        Coordinates minus ``centre`` [m], in the index's bucket order (``points[index.order]``), so the points
        of bucket b are ``index.starts[b] : index.starts[b + 1]``. Centring keeps float32 exact to ~1e-7 of the
        map's extent (0.1 mm on a 1 km map) even for georeferenced coordinates.
    centre : (3,) float64
        Mean of the points [m].
    """

    index: GridIndex
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    centre: np.ndarray


_CACHE: dict[int, CloudData] = {}
"""CloudData of live PointCloud objects, keyed by id() and dropped by weakref.finalize when the cloud dies (not
stored on the cloud, so pickling a cloud stays cheap)."""


def cloud_data(cloud: PointCloud | np.ndarray) -> CloudData:
    """Prepare ``cloud`` (PointCloud or (N, 3) float) for :func:`edge_features`; cached per PointCloud object."""
    if isinstance(cloud, PointCloud) and id(cloud) in _CACHE:
        return _CACHE[id(cloud)]
    points = cloud.points if isinstance(cloud, PointCloud) else np.asarray(cloud, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] == 0:
        raise ValueError(f"cloud must be a non-empty (N, 3) array of points, got shape {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError("cloud holds non-finite coordinates")
    index = GridIndex(points[:, :2], cell=_INDEX_CELL)
    centre = points.mean(axis=0)
    ordered = points[index.order] - centre
    x, y, z = (np.ascontiguousarray(ordered[:, i], dtype=np.float32) for i in range(3))
    data = CloudData(index=index, x=x, y=y, z=z, centre=centre)
    if isinstance(cloud, PointCloud):
        key = id(cloud)
        _CACHE[key] = data
        weakref.finalize(cloud, _CACHE.pop, key, None)
    return data


# --------------------------------------------------------------------------------------------------------------
# Swath geometry


def swath_quads(
    poses: np.ndarray, curvature: np.ndarray, s_start: float, n_sub: int = _N_SUB
) -> tuple[np.ndarray, np.ndarray]:
    """Quadrilaterals that, grown by ``pad``, cover each swath piece.

    Parameters
    ----------
    poses : (n, 3) float
    curvature : (n,) float [1/m]
    s_start : float
        Arc length [m] where the swath starts (−wheelbase/2); the swath is ``GRID_ROWS * CELL`` long.
    n_sub : int
        Pieces along s.

    Returns
    -------
    quads : (n, n_sub, 4, 2) float
        Corners (left start, left end, right end, right start) of each piece [m].
    pad : (n,) float
        Sagitta [m] of the outer boundary arc over one piece, (1/|κ| + w)(1 − cos(|κ| Δs / 2)): every swath point
        lies within ``pad`` of its piece's quadrilateral (radial sides are straight, the inner arc bulges less).
    """
    length = GRID_ROWS * CELL
    s = s_start + np.linspace(0.0, length, n_sub + 1)
    c = arc_poses(poses, curvature, s)  # (n, n_sub + 1, 3)
    normal = np.stack([-np.sin(c[..., 2]), np.cos(c[..., 2])], axis=-1)
    left = c[..., :2] + SWATH_HALF_WIDTH * normal
    right = c[..., :2] - SWATH_HALF_WIDTH * normal
    quads = np.stack([left[:, :-1], left[:, 1:], right[:, 1:], right[:, :-1]], axis=2)
    ak = np.abs(curvature)
    radius = np.where(ak > 0, 1.0 / np.where(ak > 0, ak, 1.0) + SWATH_HALF_WIDTH, 0.0)
    pad = radius * (1.0 - np.cos(ak * length / n_sub / 2.0)) + 1e-6
    return quads, pad


def _swath_runs(index: GridIndex, quads: np.ndarray, pad: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Runs of buckets covering each swath, one run per (edge, bucket row): a scan-line cover.

    Parameters
    ----------
    index : GridIndex
    quads : (n, p, 4, 2) float
        Piece corners [m] (from `swath_quads`), in order around the quadrilateral.
    pad : (n,) float
        Growth [m] of every quadrilateral.

    Returns
    -------
    first, length : (r,) int64
        Positions ``first … first + length − 1`` (in bucket order) of the run's candidate points.
    edge : (r,) int64
        Edge of each run (non-decreasing).

    Notes
    -----
    The x-range of (quadrilateral ∩ band ya ≤ y ≤ yb) is the x-range of its sides clipped to the band. Each side
    is written x = x_P + (y − y_P)·m; a horizontal side (m = 0) is covered by its neighbours' end points. The
    computation runs in float32 relative to each piece's first bucket, so it stays exact to ~1e-7 m.
    """
    n, p = quads.shape[:2]
    cell = index.cell
    nx, ny = index.shape
    f32 = np.float32
    q = (quads - index.lo).reshape(n * p, 4, 2)
    g = np.repeat(pad, p) + 1e-4
    ymin = q[:, :, 1].min(axis=1) - g
    ymax = q[:, :, 1].max(axis=1) + g
    ox = np.floor((q[:, :, 0].min(axis=1) - g) / cell)
    oy = np.floor(ymin / cell)
    nrow = (np.floor(ymax / cell) - oy).astype(np.int64) + 1
    r_max = int(nrow.max())
    # Side-major layout (4, N, R) so the reductions over the 4 sides are element-wise.
    px = (q[:, :, 0] - (ox * cell)[:, None]).astype(f32).T[:, :, None]
    py = (q[:, :, 1] - (oy * cell)[:, None]).astype(f32).T[:, :, None]
    qx, qy = np.roll(px, -1, axis=0), np.roll(py, -1, axis=0)
    dy = qy - py
    slope = np.where(dy != 0, (qx - px) / np.where(dy != 0, dy, f32(1.0)), f32(0.0))
    ey0 = np.minimum(py, qy)
    ey1 = np.maximum(py, qy)
    g32 = g.astype(f32)[:, None]
    ya = np.arange(r_max, dtype=f32) * f32(cell) - g32  # (N, R)
    yb = ya + (f32(cell) + 2 * g32)
    xmin = np.full(ya.shape, np.inf, dtype=f32)
    xmax = np.full(ya.shape, -np.inf, dtype=f32)
    hit = np.zeros(ya.shape, dtype=bool)
    for side in range(4):
        ylo = np.maximum(ya, ey0[side])
        yhi = np.minimum(yb, ey1[side])
        valid = ylo <= yhi
        xlo = px[side] + (ylo - py[side]) * slope[side]
        xhi = px[side] + (yhi - py[side]) * slope[side]
        xmin = np.where(valid, np.minimum(xmin, np.minimum(xlo, xhi)), xmin)
        xmax = np.where(valid, np.maximum(xmax, np.maximum(xlo, xhi)), xmax)
        hit |= valid
    xmin -= g32
    xmax += g32
    iy = oy.astype(np.int64)[:, None] + np.arange(r_max)
    use = hit & (np.arange(r_max) < nrow[:, None]) & (iy >= 0) & (iy < ny)
    piece, j = np.nonzero(use)
    iy = iy[piece, j]
    oxi = ox.astype(np.int64)[piece]
    ix0 = oxi + np.floor(xmin[piece, j] / f32(cell)).astype(np.int64)
    ix1 = oxi + np.floor(xmax[piece, j] / f32(cell)).astype(np.int64)
    # Merge the pieces of an edge: one run per (edge, bucket row) spanning the union of the pieces' x-ranges, so
    # points under two pieces are not fetched twice.
    edge = piece // p
    oy_edge = oy.reshape(n, p).min(axis=1).astype(np.int64)
    ry = iy - oy_edge[edge]
    r_edge = int(ry.max()) + 1 if ry.size else 1
    slot = edge * r_edge + ry
    lo = np.full(n * r_edge, np.iinfo(np.int64).max)
    hi = np.full(n * r_edge, np.iinfo(np.int64).min)
    np.minimum.at(lo, slot, ix0)
    np.maximum.at(hi, slot, ix1)
    slots = np.flatnonzero((hi >= lo) & (hi >= 0) & (lo < nx))
    run_edge, ry = np.divmod(slots, r_edge)
    base = (oy_edge[run_edge] + ry) * nx
    first = index.starts[base + np.maximum(lo[slots], 0)]
    length = index.starts[base + np.minimum(hi[slots], nx - 1) + 1] - first
    return first, length, run_edge


def arc_coordinates(
    u: np.ndarray, v: np.ndarray, curvature: np.ndarray, straight: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Exact arc coordinates of points given in the arc's start frame.

    Parameters
    ----------
    u, v : (k,) float
        The point in the start frame [m]: u forward along the start heading, v to the left.
    curvature : (k,) float
        Signed curvature [1/m] (> 0 turns left).
    straight : (k,) bool, optional
        ``curvature == 0`` (passed in when already known).

    Returns
    -------
    s : (k,) float
        Arc length [m] of the point's foot on the arc (negative = behind the start).
    d : (k,) float
        Signed lateral offset [m] from the arc, > 0 = left of the direction of travel.

    Notes
    -----
    In the start frame the turning centre is (0, 1/κ) and the point at arc length s and offset d is
    ``(0, 1/κ) + (1/κ − d)(sin κs, −cos κs)``, so ``κs = atan2(κu, 1 − κv)`` and ``1 − κd = |(κu, 1 − κv)|``;
    ``d = A / (1 + sqrt(1 − κA))`` with ``A = 2v − κ(u² + v²)`` is the cancellation-free form. At κ = 0 this gives
    ``s = u, d = v`` (the straight line). Valid for |d| < 1/|κ| (0.375 m < 0.877 m for this lattice) and
    |κs| < π.
    """
    if straight is None:
        straight = curvature == 0.0
    ku = curvature * u
    phi = np.arctan2(ku, 1.0 - curvature * v)
    s = np.where(straight, u, phi / np.where(straight, 1.0, curvature))
    # With A = 2v − κ(u² + v²): (κu)² + (1 − κv)² = 1 − κA, so d = A / (1 + sqrt(1 − κA)).
    a = v + v - curvature * (u * u + v * v)
    r = 1.0 - curvature * a  # ≥ 0 in exact arithmetic; clamp the rounding of a point on the turning centre
    d = a / (1.0 + np.sqrt(np.maximum(r, 0.0, out=r)))
    return s, d


# --------------------------------------------------------------------------------------------------------------
# Per-chunk computation


def _segment_sum(values: np.ndarray, starts: np.ndarray, present: np.ndarray) -> np.ndarray:
    """Sums of consecutive segments of ``values`` (k,) starting at ``starts`` (n,); 0 where not ``present``."""
    if values.size == 0:
        return np.zeros(starts.shape[0])
    return np.where(present, np.add.reduceat(values, np.minimum(starts, values.size - 1)), 0.0)


def _candidate_cells(
    data: CloudData, pos: np.ndarray, edge: np.ndarray, poses: np.ndarray, curvature: np.ndarray, s_start: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Row and lateral cell (int32, may lie outside the swath) and start-frame (u, v) of candidate points.

    The same arithmetic as :func:`arc_coordinates`, in float32 and in place to keep the working set small. Cell
    indices: truncating a value shifted by +64 is floor() for anything within 4 m of the swath, so that points
    just behind the start or beyond the edges get negative or too large indices.

    Parameters
    ----------
    data : CloudData
    pos : (k,) int
        Candidate positions into ``data.x/y/z``.
    edge : (k,) int
        Edge of each candidate (into ``poses`` / ``curvature``).
    poses : (n, 3) float
    curvature : (n,) float
    s_start : float
        Arc length of row 0's start [m].
    """
    f32 = np.float32
    c0 = np.cos(poses[:, 2]).astype(f32)
    s0 = np.sin(poses[:, 2]).astype(f32)
    k32 = curvature.astype(f32)
    straight = k32 == 0.0
    invk = np.where(straight, f32(0.0), f32(1.0) / np.where(straight, f32(1.0), k32)).astype(f32)
    x = data.x[pos]
    x -= ((poses[:, 0] - data.centre[0]).astype(f32))[edge]
    y = data.y[pos]
    y -= ((poses[:, 1] - data.centre[1]).astype(f32))[edge]
    ce, se = c0[edge], s0[edge]
    u = ce * x
    t = se * y
    u += t
    v = np.multiply(ce, y, out=ce)
    v -= np.multiply(se, x, out=t)
    k = k32[edge]
    # s = atan2(κu, 1 − κv) / κ  (= u on straight edges)
    np.multiply(k, u, out=x)
    np.multiply(k, v, out=y)
    np.subtract(f32(1.0), y, out=y)
    np.arctan2(x, y, out=x)
    x *= invk[edge]
    x += np.multiply(u, straight.astype(f32)[edge], out=t)
    # d = A / (1 + sqrt(1 − κA)),  A = 2v − κ(u² + v²)
    np.multiply(u, u, out=t)
    t += np.multiply(v, v, out=y)
    t *= k
    np.add(v, v, out=y)
    y -= t
    np.multiply(k, y, out=t)
    np.subtract(f32(1.0), t, out=t)
    np.maximum(t, f32(0.0), out=t)
    np.sqrt(t, out=t)
    t += f32(1.0)
    y /= t
    # Cell indices.
    x *= f32(1.0 / CELL)
    x += f32(64.0 - s_start / CELL)
    row = x.astype(np.int32)
    row -= np.int32(64)
    y *= f32(-1.0 / CELL)
    y += f32(64.0 + SWATH_HALF_WIDTH / CELL)
    lat = y.astype(np.int32)
    lat -= np.int32(64)
    return row, lat, u, v


def _features_chunk(
    data: CloudData,
    poses: np.ndarray,
    curvature: np.ndarray,
    arc_length: float,
    spec: RoverSpec,
    max_step: float,
    gap_rows: int,
) -> EdgeFeatures:
    n = poses.shape[0]
    s_start = -spec.geometry.wheelbase / 2.0

    # 1. Candidates: scan-line runs of buckets under each swath, edge-major.
    quads, pad = swath_quads(poses, curvature, s_start, _N_SUB)
    first, length, run_edge = _swath_runs(data.index, quads, pad)
    pos = np.repeat(first - (np.cumsum(length) - length), length) + np.arange(int(length.sum()))
    edge = np.repeat(run_edge, length)

    # 2. Exact arc coordinates (float32, in the start frame); keep the points inside the swath.
    row, lat, u, v = _candidate_cells(data, pos, edge, poses, curvature, s_start)
    keep = np.flatnonzero((row.view(np.uint32) < GRID_ROWS) & (lat.view(np.uint32) < N_LATERAL))
    edge, row, lat = edge[keep], row[keep], lat[keep]
    u = u[keep].astype(np.float64)
    v = v[keep].astype(np.float64)
    z = data.z[pos[keep]].astype(np.float64)

    # 3. Plane z = a + gu·u + gv·v per edge by least squares (u, v in the start frame, so a is the height at the
    #    pivot). `edge` is non-decreasing: per-edge sums are segment sums (np.add.reduceat). Heights are taken
    #    relative to each edge's first point (z0) so that the moments do not cancel on high terrain.
    starts = np.searchsorted(edge, np.arange(n))
    count = np.diff(np.append(starts, edge.size))
    present = count > 0
    z0 = np.where(present, z[np.minimum(starts, max(z.size - 1, 0))] if z.size else 0.0, 0.0)
    zc = z
    zc -= z0[edge]
    su, sv, sz = (_segment_sum(x, starts, present) for x in (u, v, zc))
    tmp = np.empty_like(u)
    suu, svv, suv, suz, svz, szz = (
        _segment_sum(np.multiply(a, b, out=tmp), starts, present)
        for a, b in ((u, u), (v, v), (u, v), (u, zc), (v, zc), (zc, zc))
    )
    gu, gv, ref_rel, residual, ok = fit_plane(count, su, sv, sz, suu, svv, suv, suz, svz, szz)
    reference_z = np.where(present, z0 + ref_rel + data.centre[2], np.nan)

    pitch, roll = plane_angles(gu, gv, curvature, arc_length)

    # 4. Belly clearance: the highest central-band point above the plane.
    central = np.flatnonzero((lat - np.int32(N_CENTRAL)).view(np.uint32) < N_LATERAL - 2 * N_CENTRAL)
    ec = edge[central]
    height = zc[central]
    height -= ref_rel[ec]
    height -= np.multiply(gu[ec], u[central], out=tmp[: central.size])
    height -= np.multiply(gv[ec], v[central], out=tmp[: central.size])
    cstart = np.searchsorted(ec, np.arange(n))
    has_central = np.diff(np.append(cstart, ec.size)) > 0
    max_belly = np.full(n, -np.inf)
    if ec.size:
        max_belly[has_central] = np.maximum.reduceat(height, cstart[has_central])

    # 5. Cell counts and sums of the 12 × 32 swath (column-major here: (n, lateral, row)).
    flat = edge * N_LATERAL
    flat += lat
    flat *= GRID_ROWS
    flat += row
    cells = n * N_LATERAL * GRID_ROWS
    ccount = np.bincount(flat, minlength=cells).reshape(n, N_LATERAL, GRID_ROWS)
    csum = np.bincount(flat, zc, minlength=cells).reshape(n, N_LATERAL, GRID_ROWS)
    return assemble_features(
        ccount[:, _BAND], csum[:, _BAND], ref_rel, pitch, roll, residual, count, ok, reference_z, max_belly,
        spec, max_step, gap_rows,
    )  # fmt: skip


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


def assemble_features(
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
    *,
    fast_fill: bool = False,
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
    fast_fill : bool
        Fill the holes with `_fill_lines_fast` (within 1e-9 m of the definition; the raster path) instead of
        exactly (the exact path: datasets and training).
    """
    n = bcount.shape[0]
    f32 = np.float32
    filled = bcount > 0
    mean = bsum / np.maximum(bcount, 1)  # empty cells: 0 (overwritten by the fill)
    mean -= offset[:, None, None]
    grid, some_empty = (_fill_lines_fast if fast_fill else _fill_lines)(mean.astype(f32), filled)  # along travel
    if some_empty:  # whole columns empty: across the columns of each row, then zero (the reference)
        missing = np.isnan(grid)
        across = _fill_linear(np.ascontiguousarray(grid.transpose(0, 2, 1)), ~missing.transpose(0, 2, 1))
        grid = np.nan_to_num(across.transpose(0, 2, 1), nan=0.0)
    coverage = filled.reshape(n, -1).sum(axis=1) / float(GRID_COLS * GRID_ROWS)

    # Data gaps along each wheel band and steps along the filled grid.
    hit = filled.reshape(n, 2, N_CENTRAL, GRID_ROWS).any(axis=2)  # (n, 2 bands, 32)
    gap_failed = _gap_exceeds(hit, gap_rows)
    profile = np.add.reduce(grid.reshape(n, 2, N_CENTRAL, GRID_ROWS), axis=2) / f32(N_CENTRAL)  # (n, 2 bands, 32)
    step = np.abs(profile[:, :, 2:] - profile[:, :, :-2]).max(axis=(1, 2)).astype(np.float64)

    lim = spec.limits
    values = np.stack([np.abs(pitch), np.abs(roll), residual, max_belly, step])  # (5, n), in _FLAG_BITS order
    limits = np.array([lim.max_pitch, lim.max_roll, lim.max_residual, spec.geometry.belly_clearance, max_step])
    failed = np.empty((6, n), dtype=bool)
    np.greater(values, limits[:, None], out=failed[:5])
    np.logical_or(gap_failed, ~fit_ok, out=failed[5])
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
    return _fill_lines(values, known)[0]


def _fill_lines(values: np.ndarray, known: np.ndarray) -> tuple[np.ndarray, bool]:
    """`_fill_linear`, and whether some line had no known entry (and so holds NaN)."""
    shape = values.shape
    m = shape[-1]
    v = values.reshape(-1)
    kn = known.reshape(-1, m)
    holes = np.flatnonzero(~kn)
    if holes.size == 0:
        return values.copy(), False
    out = v.copy()
    kidx = np.flatnonzero(kn)
    if kidx.size == 0:
        out[holes] = np.nan
        return out.reshape(shape), True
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
    some_empty = not has.all()
    out[holes] = np.where(has[line], fill, np.nan) if some_empty else fill
    return out.reshape(shape), some_empty


_LINE_GAP = float(2**36)
"""Spacing of consecutive lines on `_fill_lines_fast`'s interpolation axis (in entries)."""
_LINE_AXIS: dict[int, np.ndarray] = {}
"""`_fill_lines_fast`'s interpolation coordinate of every flat entry, per line length (one array, grown as needed:
the coordinates of n entries are the first n of any longer one)."""


def _fill_lines_fast(values: np.ndarray, known: np.ndarray) -> tuple[np.ndarray, bool]:
    """`_fill_lines` in one ``numpy.interp`` call (≈ 10 array operations instead of ≈ 25), to within 1e-9 m.

    The lines are laid one after the other on one axis, ``line · 2³⁶ + j``, and all holes are interpolated at once.
    An interior hole lies between two known entries of its own line with exact integer distances, so it gets the
    per-line value bit for bit. A hole before the first (after the last) known entry of its line is interpolated
    towards the previous (next) line's nearest known entry 2³⁶ entries away instead of being held constant: it
    differs from that entry's value by at most |Δy| · 32 / 2³⁶ (5e-10 m for a 1 m height difference), which the
    float32 result rounds away except below 1e-4 m (tested: ≤ 1e-9 m). Lines without any known entry are detected
    (the result is then `_fill_lines`'s); ``line · 2³⁶`` stays exact in float64 up to 2¹⁷ lines (16k edges).
    """
    shape = values.shape
    m = shape[-1]
    kn = known.reshape(-1)
    if not known.reshape(-1, m).any(axis=1).all() or kn.size // m > 2**17:
        return _fill_lines(values, known)
    v = values.reshape(-1)
    holes = np.flatnonzero(~kn)
    out = v.copy()
    if holes.size == 0:
        return out.reshape(shape), False
    axis = _LINE_AXIS.get(m)
    if axis is None or axis.size < kn.size:
        j = np.arange(min(max(kn.size, 2 * (0 if axis is None else axis.size)), 2**17 * m))
        axis = _LINE_AXIS[m] = j + (j // m) * (_LINE_GAP - m)
    kidx = np.flatnonzero(kn)
    out[holes] = np.interp(axis.take(holes), axis.take(kidx), v.take(kidx))
    return out.reshape(shape), False


def _gap_exceeds(hit: np.ndarray, gap_rows: int) -> np.ndarray:
    """(n,) bool: some line of ``hit`` (n, b, m) bool has a run of more than ``gap_rows`` consecutive False.

    A run of w = gap_rows + 1 False entries is a window whose OR is False: w − 1 ORs of shifted slices (a handful
    of tiny operations for the default 4 rows) instead of an accumulate over every entry.
    """
    m = hit.shape[-1]
    w = int(gap_rows) + 1
    if w > m:
        return np.zeros(hit.shape[0], dtype=bool)
    if w < 1:  # no gap allowed at all (a negative max_gap): every edge fails
        return np.ones(hit.shape[0], dtype=bool)
    if w > 8:
        return _longest_false_run(hit).max(axis=1) > gap_rows
    span = m - w + 1
    window = hit[..., :span].copy()
    for d in range(1, w):
        window |= hit[..., d : d + span]
    return ~window.reshape(hit.shape[0], -1).all(axis=1)


def _longest_false_run(flags: np.ndarray) -> np.ndarray:
    """Length of the longest run of False along the last axis of a bool array (that axis removed)."""
    m = flags.shape[-1]
    idx = np.arange(m)
    last_true = np.maximum.accumulate(np.where(flags, idx, -1), axis=-1)
    return (idx - last_true).max(axis=-1)


def _empty_features() -> EdgeFeatures:
    z = np.zeros(0)
    return EdgeFeatures(
        grids=np.zeros((0, GRID_ROWS, GRID_COLS), dtype=np.float32),
        pitch=z,
        roll=z,
        residual=z,
        n_points=np.zeros(0, dtype=np.int64),
        traversable=np.zeros(0, dtype=bool),
        flags=np.zeros(0, dtype=np.int64),
        reference_z=z,
        coverage=z,
        max_belly=z,
        max_step=z,
    )
