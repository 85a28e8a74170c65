"""`PointCloud`: unordered terrain points, with density, re-centring and fast oriented-band queries along arcs."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import NamedTuple

import numpy as np

from joulepath.terrain.arcs import arc_coordinates, arc_poses
from joulepath.terrain.heightmap import recentre_shift
from joulepath.terrain.index import GridIndex

INDEX_CELL = 0.25
"""Bucket size [m] of the `GridIndex` behind `PointCloud.query_band` (about a third of the 0.75 m swath)."""

_CHUNK = 64  # bands per vectorised pass of query_band


class BandPoints(NamedTuple):
    """Points found inside oriented bands along arcs (k hits in all).

    Attributes
    ----------
    point_idx : (k,) int64
        Indices into `PointCloud.points`.
    band_idx : (k,) int64
        The band (query row) of each hit, non-decreasing.
    s : (k,) float64
        Arc length [m] of the hit's foot point along its band's arc, measured from the query pose.
    lateral : (k,) float64
        Signed lateral offset [m] from the arc, positive to the left of the direction of travel.
    """

    point_idx: np.ndarray
    band_idx: np.ndarray
    s: np.ndarray
    lateral: np.ndarray


@dataclass(frozen=True, eq=False)
class PointCloud:
    """Unordered terrain points.

    Attributes
    ----------
    points : (n, 3) float64
        x, y, z [m].
    crs : str or None
        Coordinate reference system when read from a georeferenced file.
    offset : (3,) float
        (x, y, z) [m] subtracted by `recentred`; world coordinates are ``points + offset``.
    """

    points: np.ndarray
    crs: str | None = field(default=None, compare=False)
    offset: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0), compare=False)

    def __post_init__(self) -> None:
        p = np.asarray(self.points, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"point cloud must have shape (n, 3), got {p.shape}")
        object.__setattr__(self, "points", p)
        object.__setattr__(self, "offset", tuple(float(v) for v in self.offset))

    def __len__(self) -> int:
        return self.points.shape[0]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) [m] of the points (same layout as `HeightMap.bounds`)."""
        lo = self.points[:, :2].min(axis=0)
        hi = self.points[:, :2].max(axis=0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    @property
    def zrange(self) -> tuple[float, float]:
        """(zmin, zmax) [m]."""
        return (float(self.points[:, 2].min()), float(self.points[:, 2].max()))

    def density(self, cell: float = 1.0) -> float:
        """Points per m²: the number of points over the area of the ``cell`` × ``cell`` [m] squares holding any,
        each square clipped to the points' x-y bounding box.

        Clipping matters at the edges: the cell centres of a map exported as a cloud put their last row and column
        exactly on the bounding box, at the start of a square of which they cover nothing, and counting such
        squares whole would halve the density of a 10 m map (and double its `auto_resolution`). A cloud with no
        x-y extent (a line or a point) counts its squares whole."""
        xy = self.points[:, :2]
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        ij = np.floor((xy - lo) / cell).astype(np.int64)
        ncol = int(ij[:, 0].max()) + 1
        cells = np.unique(ij[:, 1] * ncol + ij[:, 0])
        i, j = cells % ncol, cells // ncol
        width = np.clip(hi[0] - lo[0] - i * cell, 0.0, cell)
        height = np.clip(hi[1] - lo[1] - j * cell, 0.0, cell)
        area = float(np.sum(width * height))
        if area <= 0.0:
            area = cells.size * cell * cell
        return len(self) / area

    def recentred(self, offset: np.ndarray | None = None) -> PointCloud:
        """A copy in local coordinates: ``offset`` (3,) [m] is subtracted (default: the centre of the x-y bounds,
        z untouched) and accumulated in `offset` so `restored` gives back the world (e.g. UTM) coordinates."""
        off, total = recentre_shift(self.bounds, self.offset, offset)
        return replace(self, points=self.points - off, offset=total)

    def restored(self) -> PointCloud:
        """A copy in world coordinates (the inverse of every `recentred` applied so far)."""
        return self.recentred(-np.asarray(self.offset))

    # ------------------------------------------------------------------ spatial queries
    @cached_property
    def index(self) -> GridIndex:
        """The `GridIndex` over x-y (bucket `INDEX_CELL`), built on first use."""
        return GridIndex(self.points[:, :2], INDEX_CELL)

    @cached_property
    def _sorted_xy(self) -> tuple[np.ndarray, np.ndarray]:
        """(n,) x and (n,) y in the index's bucket order, so band candidates are read from contiguous memory."""
        order = self.index.order
        return np.take(self.points[:, 0], order), np.take(self.points[:, 1], order)

    def query_band(
        self,
        poses: np.ndarray,
        curvature: np.ndarray,
        length: float,
        half_width: float,
        start: float = 0.0,
    ) -> BandPoints:
        """The points inside m oriented bands: band b follows the arc of ``curvature[b]`` from ``poses[b]`` over
        arc length ``s ∈ [start, start + length]`` and extends ``half_width`` to each side (|lateral| ≤ half_width).

        Parameters
        ----------
        poses : (m, 3) float
            (x [m], y [m], yaw [rad]) where s = 0.
        curvature : (m,) float or scalar
            Signed curvature [1/m], positive = left turn.
        length : float
            Arc length of the band [m]; ``|curvature| · length`` must be below 2π.
        half_width : float
            Half the band's width [m]; must be below ``1 / |curvature|``.
        start : float
            Arc length [m] where the band begins (negative = behind the pose).

        Returns
        -------
        BandPoints
            Hits grouped by band, with their arc coordinates (s, lateral).
        """
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        m = poses.shape[0]
        k = np.broadcast_to(np.asarray(curvature, dtype=np.float64).reshape(-1), (m,))
        if np.any(np.abs(k) * length >= 2 * np.pi) or np.any(np.abs(k) * half_width >= 1.0):
            raise ValueError("band too long or too wide for its curvature (need |k|·length < 2π, |k|·half_width < 1)")
        if m > _CHUNK:  # keep each pass's temporaries in cache: ~2× faster per band on large batches
            parts = [self.query_band(poses[i : i + _CHUNK], k[i : i + _CHUNK], length, half_width, start)
                     for i in range(0, m, _CHUNK)]
            return BandPoints(
                np.concatenate([p.point_idx for p in parts]),
                np.concatenate([p.band_idx + i * _CHUNK for i, p in enumerate(parts)]),
                np.concatenate([p.s for p in parts]),
                np.concatenate([p.lateral for p in parts]),
            )
        # Buckets the band touches: sample the band on an (s, lateral) grid finer than a bucket in x and y (the
        # outer edge of a turn stretches s by 1 + |k|·half_width), take each sample's bucket and its 8 neighbours.
        # Every band point lies within 0.71 bucket of a sample in each axis, so its bucket is among them.
        idx = self.index
        cell = idx.cell
        stretch = 1.0 + float(np.max(np.abs(k), initial=0.0)) * half_width
        s_samp = start + np.linspace(0.0, length, int(np.ceil(length * stretch / cell)) + 1)
        l_samp = np.linspace(-half_width, half_width, int(np.ceil(2 * half_width / cell)) + 1)
        ap = arc_poses(poses, k, s_samp)  # (m, ns, 3)
        nxv, nyv = -np.sin(ap[..., 2]), np.cos(ap[..., 2])
        sx = ap[..., 0, None] + l_samp * nxv[..., None]  # (m, ns, nl)
        sy = ap[..., 1, None] + l_samp * nyv[..., None]
        ix, iy = idx.cells(np.stack([sx, sy], axis=-1))
        d = np.array([-1, 0, 1])
        ix, iy = np.broadcast_arrays(ix[..., None, None] + d[:, None], iy[..., None, None] + d[None, :])
        ix, iy = ix.reshape(m, -1), iy.reshape(m, -1)
        group = np.broadcast_to(np.arange(m)[:, None], ix.shape)
        pos, band = idx.query_cells(ix, iy, group)
        xs, ys = self._sorted_xy
        s, lat = arc_coordinates((np.take(xs, pos), np.take(ys, pos)), poses, k, start + 0.5 * length, which=band)
        keep = (np.abs(lat) <= half_width) & (s >= start) & (s <= start + length)
        return BandPoints(self.index.order[pos[keep]], band[keep], s[keep], lat[keep])
