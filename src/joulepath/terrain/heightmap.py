"""`HeightMap`: elevations on a regular grid, with bilinear height/gradient queries, no-data fill and statistics."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Literal

import numpy as np

from joulepath.errors import TerrainFileError

FillPolicy = Literal["linear", "nearest", "raise"]

ROUGHNESS_WINDOW = 0.5
"""Default side [m] of the square window of the local plane fit behind `HeightMap.roughness` (about a wheel track)."""

_EDGE_TOL = 1e-9  # in cells: queries this close outside the last cell centre still count as inside


@dataclass(frozen=True, eq=False)
class HeightMap:
    """Elevations on a regular grid.

    Attributes
    ----------
    z : (ny, nx) float64
        Heights [m]; ``z[i, j]`` is the height at the centre of cell (row i, column j), i.e. at
        ``x = origin[0] + j * resolution``, ``y = origin[1] + i * resolution``. No-data cells are NaN.
    resolution : float
        Cell size [m], equal in x and y.
    origin : (2,) float
        (x, y) [m] of the centre of cell (0, 0).
    crs : str or None
        Coordinate reference system (WKT or "EPSG:…") when the map came from a georeferenced file.
    offset : (3,) float
        (x, y, z) [m] subtracted by `recentred`; world coordinates are local coordinates + offset.
    """

    z: np.ndarray
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)
    crs: str | None = field(default=None, compare=False)
    offset: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0), compare=False)

    def __post_init__(self) -> None:
        z = np.asarray(self.z, dtype=np.float64)
        if z.ndim != 2 or z.shape[0] < 2 or z.shape[1] < 2:
            raise ValueError(f"height map must be a 2-D array of at least 2×2 cells, got shape {z.shape}")
        if not (self.resolution > 0 and np.isfinite(self.resolution)):
            raise ValueError(f"resolution must be positive, got {self.resolution}")
        object.__setattr__(self, "z", z)
        object.__setattr__(self, "resolution", float(self.resolution))
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))
        object.__setattr__(self, "offset", tuple(float(v) for v in self.offset))

    # ------------------------------------------------------------------ geometry
    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx) number of rows (y) and columns (x)."""
        return self.z.shape  # type: ignore[return-value]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) [m] of the cell centres."""
        ny, nx = self.z.shape
        x0, y0 = self.origin
        return (x0, y0, x0 + (nx - 1) * self.resolution, y0 + (ny - 1) * self.resolution)

    @property
    def x(self) -> np.ndarray:
        """(nx,) float x [m] of the column centres."""
        return self.origin[0] + self.resolution * np.arange(self.z.shape[1])

    @property
    def y(self) -> np.ndarray:
        """(ny,) float y [m] of the row centres."""
        return self.origin[1] + self.resolution * np.arange(self.z.shape[0])

    @property
    def nodata(self) -> np.ndarray:
        """(ny, nx) bool: cells without data (NaN)."""
        return np.isnan(self.z)

    def cell_centres(self, *, drop_nodata: bool = True) -> np.ndarray:
        """(k, 3) float x, y, z [m] of the cell centres (row-major), without the no-data cells unless asked."""
        xx, yy = np.meshgrid(self.x, self.y)
        pts = np.stack([xx.ravel(), yy.ravel(), self.z.ravel()], axis=1)
        return pts[np.isfinite(pts[:, 2])] if drop_nodata else pts

    @cached_property
    def _has_nodata(self) -> bool:
        return bool(np.isnan(self.z).any())

    # ------------------------------------------------------------------ queries
    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear height [m] at points (x, y) [m] of any (broadcast) shape; see `bilinear_height`.

        NaN outside the map and wherever a no-data corner has a non-zero weight (exactly on a valid cell centre,
        or on a line between two valid centres, the height is defined even next to no-data)."""
        return bilinear_height(self.z, self.origin, self.resolution, x, y, nodata=self._has_nodata)

    def gradient(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(dz/dx, dz/dy) [-] of the bilinear surface at (x, y) [m], any shape; NaN outside the map."""
        inside, fu, fv, z00, z01, z10, z11 = _bilinear_cell(self.z, self.origin, self.resolution, x, y, False)
        r = self.resolution
        gx = ((1 - fv) * (z01 - z00) + fv * (z11 - z10)) / r
        gy = ((1 - fu) * (z10 - z00) + fu * (z11 - z01)) / r
        return np.where(inside, gx, np.nan), np.where(inside, gy, np.nan)

    # ------------------------------------------------------------------ derived maps
    def filled(self, policy: FillPolicy = "linear") -> HeightMap:
        """A copy with the NaN no-data cells filled.

        ``"linear"``: each hole cell is interpolated linearly along its row and along its column between the
        nearest valid cells on both sides, and the two estimates are averaged with weights 1 / gap length (exact on
        planes, O(cells), so millions of scattered holes fill in well under a second); cells no row or column
        brackets take the nearest valid cell. ``"nearest"``: nearest valid cell. ``"raise"``: `TerrainFileError`
        if any cell is NaN. Every policy raises `TerrainFileError` if no cell has data.
        """
        return replace(self, z=fill_nodata(self.z, policy))

    def crop(self, xmin: float, ymin: float, xmax: float, ymax: float) -> HeightMap:
        """The cells whose centres lie in [xmin, xmax] × [ymin, ymax] [m] (at least 2×2 of them, else ValueError)."""
        x, y = self.x, self.y
        eps = _EDGE_TOL * self.resolution
        cols = np.flatnonzero((x >= xmin - eps) & (x <= xmax + eps))
        rows = np.flatnonzero((y >= ymin - eps) & (y <= ymax + eps))
        if cols.size < 2 or rows.size < 2:
            raise ValueError(f"crop [{xmin}, {xmax}] × [{ymin}, {ymax}] holds fewer than 2×2 cells of the map")
        z = self.z[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
        return replace(self, z=z.copy(), origin=(x[cols[0]], y[rows[0]]))

    def resample(self, resolution: float) -> HeightMap:
        """The map on a grid of ``resolution`` [m] with the same origin, by bilinear interpolation.

        The new grid covers the old cell-centre extent (rounded down to whole cells). Coarsening point-samples
        (no pre-filtering), so features smaller than ``resolution`` may alias.
        """
        if not (resolution > 0 and np.isfinite(resolution)):
            raise ValueError(f"resolution must be positive, got {resolution}")
        xmin, ymin, xmax, ymax = self.bounds
        nx = int(np.floor((xmax - xmin) / resolution + 1e-9)) + 1
        ny = int(np.floor((ymax - ymin) / resolution + 1e-9)) + 1
        if nx < 2 or ny < 2:
            raise ValueError(f"resolution {resolution} m leaves fewer than 2×2 cells on a {xmax - xmin} m map")
        xx, yy = np.meshgrid(xmin + resolution * np.arange(nx), ymin + resolution * np.arange(ny))
        return replace(self, z=self.height(xx, yy), resolution=resolution)

    def recentred(self, offset: np.ndarray | None = None) -> HeightMap:
        """A copy in local coordinates: ``offset`` (3,) [m] is subtracted (default: the centre of the x-y extent,
        z untouched) and added to `offset` so `restored` gives back the world (e.g. UTM) coordinates."""
        off, total = recentre_shift(self.bounds, self.offset, offset)
        return replace(self, z=self.z - off[2], origin=(self.origin[0] - off[0], self.origin[1] - off[1]), offset=total)

    def restored(self) -> HeightMap:
        """A copy in world coordinates (the inverse of every `recentred` applied so far)."""
        return self.recentred(-np.asarray(self.offset))

    # ------------------------------------------------------------------ statistics
    def slope(self) -> np.ndarray:
        """(ny, nx) float slope [rad] of each cell: arctan of the gradient norm (central differences)."""
        gy, gx = np.gradient(self.z, self.resolution)
        return np.arctan(np.hypot(gx, gy))

    def roughness(self, window: float = ROUGHNESS_WINDOW) -> np.ndarray:
        """(ny, nx) float roughness [m]: RMS residual of the least-squares plane fitted to the square window of
        ``k × k`` cells centred on each cell, ``k`` the odd number of cells nearest to ``window`` [m] (at least 3).
        Borders repeat the edge cells; windows touching no-data are NaN."""
        from scipy import ndimage

        r = self.resolution
        h = max(1, int(round(window / (2 * r))))
        k = 2 * h + 1
        z = self.z - _global_plane(self)  # remove the trend first: small values, no cancellation
        valid = np.isfinite(z)
        z = np.where(valid, z, 0.0)  # the running sums of uniform_filter would carry a NaN along its whole line
        off = np.arange(-h, h + 1) * r
        kx = np.broadcast_to(off[None, :], (k, k)) / k**2
        ky = np.broadcast_to(off[:, None], (k, k)) / k**2
        s2 = np.mean(off**2)  # E[x²] = E[y²] over the window
        mz = ndimage.uniform_filter(z, k, mode="nearest")
        mzz = ndimage.uniform_filter(z * z, k, mode="nearest")
        # correlate(z, kx)[i, j] = mean over the window of x_offset · z ⇒ plane slope b = E[xz] / E[x²].
        mxz = ndimage.correlate(z, kx, mode="nearest")
        myz = ndimage.correlate(z, ky, mode="nearest")
        var = mzz - mz**2 - (mxz**2 + myz**2) / s2
        rough = np.sqrt(np.clip(var, 0.0, None))
        if not valid.all():
            full = ndimage.uniform_filter(valid.astype(np.float64), k, mode="nearest") > 1.0 - 1e-9
            rough[~full] = np.nan
        return rough

    def stats(self, window: float = ROUGHNESS_WINDOW) -> TerrainStats:
        """Summary statistics of slope and roughness over the cells with data."""
        s = self.slope()
        rough = self.roughness(window)
        s = s[np.isfinite(s)]
        rough = rough[np.isfinite(rough)]
        if s.size == 0:
            raise TerrainFileError("height map has no cell with data")
        return TerrainStats(
            slope_mean=float(np.mean(s)),
            slope_p95=float(np.percentile(s, 95)),
            slope_max=float(np.max(s)),
            roughness_mean=float(np.mean(rough)) if rough.size else float("nan"),
            roughness_p95=float(np.percentile(rough, 95)) if rough.size else float("nan"),
            relief=float(np.nanmax(self.z) - np.nanmin(self.z)),
            nodata_fraction=float(np.mean(np.isnan(self.z))),
            window=float(self.roughness_window(window)),
        )

    def roughness_window(self, window: float = ROUGHNESS_WINDOW) -> float:
        """Side [m] of the window `roughness` really uses for ``window``: an odd number (≥ 3) of cells."""
        return (2 * max(1, int(round(window / (2 * self.resolution)))) + 1) * self.resolution


@dataclass(frozen=True)
class TerrainStats:
    """Slope [rad] and roughness [m] summaries of a height map (see `HeightMap.slope`, `HeightMap.roughness`)."""

    slope_mean: float
    slope_p95: float
    slope_max: float
    roughness_mean: float
    roughness_p95: float
    relief: float
    nodata_fraction: float
    window: float
    """Side [m] of the roughness window actually used (odd number of cells, at least 3)."""


def bilinear_height(
    z: np.ndarray,
    origin: tuple[float, float],
    resolution: float,
    x: np.ndarray,
    y: np.ndarray,
    *,
    clamp: bool = False,
    nodata: bool = True,
) -> np.ndarray:
    """Bilinear interpolation of a regular grid of heights: the one height look-up of the code base.

    Parameters
    ----------
    z : (ny, nx) float
        Heights [m] at the cell centres, ``z[i, j]`` at ``(origin[0] + j·resolution, origin[1] + i·resolution)``
        (the `HeightMap` convention); ny, nx ≥ 2. May hold NaN (no data).
    origin : (2,) float
        (x, y) [m] of the centre of cell (0, 0).
    resolution : float
        Cell size [m].
    x, y : (...) float
        Query points [m]; any shapes that broadcast together.
    clamp : bool
        False: NaN outside the cell-centre extent (points within 1e-9 cell of it count as inside). True: a point
        outside takes the height of the nearest point of the extent (MuJoCo's view of a heightfield's edge).
    nodata : bool
        Whether ``z`` may hold NaN. True: a NaN corner of zero weight is ignored, so the height is defined on a
        valid cell centre, or on the line between two valid centres, even next to no-data; a NaN corner of non-zero
        weight gives NaN. False: faster, for NaN-free grids (a NaN would spread to all four neighbouring cells).

    Returns
    -------
    (...) float
        Heights [m], the broadcast shape of ``x`` and ``y``.
    """
    inside, fu, fv, z00, z01, z10, z11 = _bilinear_cell(z, origin, resolution, x, y, clamp)
    if not nodata:
        h = (1 - fv) * ((1 - fu) * z00 + fu * z01) + fv * ((1 - fu) * z10 + fu * z11)
    else:
        h = np.zeros(fu.shape)
        for w, zc in (((1 - fu) * (1 - fv), z00), (fu * (1 - fv), z01), ((1 - fu) * fv, z10), (fu * fv, z11)):
            h += np.where(w > 0, w * zc, 0.0)  # a no-data corner of weight 0 (on a cell line) does not count
    return h if clamp else np.where(inside, h, np.nan)


def _bilinear_cell(z: np.ndarray, origin: tuple[float, float], resolution: float, x: np.ndarray, y: np.ndarray,
                   clamp: bool):
    """The cell under each query point: (inside mask, fractions fu, fv ∈ [0, 1] along x and y, corner heights
    z00, z01, z10, z11), all of the broadcast shape of ``x`` and ``y``; see `bilinear_height`."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.shape != y.shape:
        x, y = np.broadcast_arrays(x, y)
    ny, nx = z.shape
    u = (x - origin[0]) / resolution
    v = (y - origin[1]) / resolution
    if clamp:
        inside = None
        uc = np.clip(u, 0.0, nx - 1.0)  # a NaN query stays NaN
        vc = np.clip(v, 0.0, ny - 1.0)
    else:
        inside = (u >= -_EDGE_TOL) & (u <= nx - 1 + _EDGE_TOL) & (v >= -_EDGE_TOL) & (v <= ny - 1 + _EDGE_TOL)
        uc = np.fmin(np.fmax(u, 0.0), nx - 1.0)  # fmax: a NaN query reads cell 0 (then masked by `inside`)
        vc = np.fmin(np.fmax(v, 0.0), ny - 1.0)
    j = np.minimum(uc.astype(np.int64), nx - 2)  # truncation is floor here: uc ≥ 0
    i = np.minimum(vc.astype(np.int64), ny - 2)
    fu = uc - j  # in [0, 1]: uc ≤ nx − 1
    fv = vc - i
    return inside, fu, fv, z[i, j], z[i, j + 1], z[i + 1, j], z[i + 1, j + 1]


def _global_plane(hm: HeightMap) -> np.ndarray:
    """(ny, nx) least-squares plane through the cells with data (zero if fewer than 3)."""
    ok = np.isfinite(hm.z)
    if ok.sum() < 3:
        return np.zeros_like(hm.z)
    jj, ii = np.meshgrid(np.arange(hm.z.shape[1], dtype=np.float64), np.arange(hm.z.shape[0], dtype=np.float64))
    a = np.stack([np.ones(ok.sum()), jj[ok], ii[ok]], axis=1)
    coef, *_ = np.linalg.lstsq(a, hm.z[ok], rcond=None)
    return coef[0] + coef[1] * jj + coef[2] * ii


def fill_nodata(z: np.ndarray, policy: FillPolicy = "linear") -> np.ndarray:
    """(ny, nx) copy of ``z`` with its NaN cells filled by ``policy`` (see `HeightMap.filled`)."""
    from scipy import ndimage

    z = np.array(z, dtype=np.float64)
    holes = np.isnan(z)
    if not holes.any():
        return z
    if holes.all():
        raise TerrainFileError("height map has no cell with data")
    if policy == "raise":
        raise TerrainFileError(f"height map has {int(holes.sum())} no-data (NaN) cells and fill policy 'raise'")
    if policy not in ("linear", "nearest"):
        raise ValueError(f"unknown fill policy {policy!r} (use 'linear', 'nearest' or 'raise')")
    if policy == "linear":
        hi, hj = np.nonzero(holes)
        zr, gr = _interp_line(z, hi, hj, axis=1)
        zc, gc = _interp_line(z, hi, hj, axis=0)
        wr = np.where(np.isfinite(zr), 1.0 / gr, 0.0)
        wc = np.where(np.isfinite(zc), 1.0 / gc, 0.0)
        w = wr + wc
        good = w > 0
        z[hi[good], hj[good]] = (np.nan_to_num(zr[good]) * wr[good] + np.nan_to_num(zc[good]) * wc[good]) / w[good]
        holes = np.isnan(z)
        if not holes.any():
            return z
    _, (ni, nj) = ndimage.distance_transform_edt(holes, return_distances=True, return_indices=True)
    return z[ni, nj]


def _interp_line(z: np.ndarray, hi: np.ndarray, hj: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of the NaN cells (hi, hj) of ``z`` (ny, nx) between the nearest valid cells on either
    side along ``axis`` (1: in the row, 0: in the column). Returns (k,) estimates (NaN where one side has no valid
    cell) and (k,) gap lengths [cells] between the two bracketing cells (inf where undefined)."""
    n = z.shape[axis]
    valid = np.isfinite(z)
    idx = np.arange(n, dtype=np.int32).reshape((1, n) if axis == 1 else (n, 1))
    prev = np.maximum.accumulate(np.where(valid, idx, np.int32(-1)), axis=axis)
    nxt = np.flip(np.minimum.accumulate(np.flip(np.where(valid, idx, np.int32(n)), axis), axis=axis), axis)
    p = prev[hi, hj].astype(np.int64)
    q = nxt[hi, hj].astype(np.int64)
    ok = (p >= 0) & (q < n)
    pos = hj if axis == 1 else hi
    est = np.full(hi.shape, np.nan)
    gap = np.full(hi.shape, np.inf)
    p, q, pos, i_, j_ = p[ok], q[ok], pos[ok], hi[ok], hj[ok]
    t = (pos - p) / (q - p)
    lo = z[i_, p] if axis == 1 else z[p, j_]
    up = z[i_, q] if axis == 1 else z[q, j_]
    est[ok] = (1 - t) * lo + t * up
    gap[ok] = q - p
    return est, gap


def recentre_shift(bounds: tuple[float, float, float, float], current: tuple[float, float, float],
                   offset: np.ndarray | None) -> tuple[np.ndarray, tuple[float, float, float]]:
    """The shift (3,) [m] a `recentred` copy subtracts and the accumulated offset it keeps.

    ``offset`` None means the centre of the x-y ``bounds`` (xmin, ymin, xmax, ymax), z untouched; ``current`` is
    the offset already applied, so the new total is ``current + shift``.
    """
    if offset is None:
        xmin, ymin, xmax, ymax = bounds
        offset = np.array([0.5 * (xmin + xmax), 0.5 * (ymin + ymax), 0.0])
    off = np.asarray(offset, dtype=np.float64).reshape(3)
    return off, tuple(float(v) for v in np.asarray(current) + off)
