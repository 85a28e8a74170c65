"""`GridIndex`: a uniform-grid spatial hash over 2-D points with vectorised box queries."""

from __future__ import annotations

import numpy as np


class GridIndex:
    """Buckets points into square cells of ``cell`` [m] so that many axis-aligned boxes are queried at once.

    Parameters
    ----------
    xy : (n, 2) float
        Point coordinates [m].
    cell : float
        Bucket size [m]; a box query visits every bucket it overlaps.
    """

    def __init__(self, xy: np.ndarray, cell: float = 0.25) -> None:
        xy = np.asarray(xy, dtype=np.float64)
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise ValueError(f"xy must have shape (n, 2), got {xy.shape}")
        if xy.shape[0] == 0:
            raise ValueError("cannot index an empty set of points")
        self.cell = float(cell)
        self.lo = xy.min(axis=0)
        # Division (not a reciprocal product) so boundary points bucket exactly as queries compute them.
        ix = np.floor((np.ascontiguousarray(xy[:, 0]) - self.lo[0]) / self.cell).astype(np.int64)
        iy = np.floor((np.ascontiguousarray(xy[:, 1]) - self.lo[1]) / self.cell).astype(np.int64)
        self.shape = (int(ix.max()) + 1, int(iy.max()) + 1)  # (nx, ny)
        flat = iy * self.shape[0] + ix
        n = flat.shape[0]
        if n < 2**31 and self.shape[0] * self.shape[1] < 2**31:
            # Stable argsort by sorting (bucket << 32 | index): same order, ~2.5× faster (SIMD sort of int64).
            key = (flat << 32) | np.arange(n, dtype=np.int64)
            key.sort()
            self.order = key & 0xFFFFFFFF
        else:
            self.order = np.argsort(flat, kind="stable")
        counts = np.bincount(flat, minlength=self.shape[0] * self.shape[1])
        self.starts = np.concatenate([[0], np.cumsum(counts)])

    def query_boxes(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Candidate points of m boxes: every point in a bucket the box overlaps (a superset of the box).

        Parameters
        ----------
        lo, hi : (m, 2) float
            Box corners [m].

        Returns
        -------
        point_idx : (k,) int64
            Indices into the indexed points.
        box_idx : (k,) int64
            The box each candidate belongs to, non-decreasing.
        """
        pos, box = self.query_positions(lo, hi)
        return self.order[pos], box

    def query_positions(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Like `query_boxes` but returns positions into `order` (the bucket-sorted point order), so callers that
        keep a bucket-sorted copy of their points (``points[order]``) read candidates from contiguous memory.

        Returns
        -------
        pos : (k,) int64
            Positions; the point indices are ``order[pos]``.
        box_idx : (k,) int64
            The box of each candidate, non-decreasing.
        """
        lo = np.atleast_2d(np.asarray(lo, dtype=np.float64))
        hi = np.atleast_2d(np.asarray(hi, dtype=np.float64))
        nx, ny = self.shape
        i0 = np.clip(np.floor((lo - self.lo) / self.cell).astype(np.int64), 0, [nx - 1, ny - 1])
        i1 = np.clip(np.floor((hi - self.lo) / self.cell).astype(np.int64), 0, [nx - 1, ny - 1])
        outside = np.any(hi < self.lo, axis=1) | np.any(lo >= self.lo + self.cell * np.array(self.shape), axis=1)
        wx = np.where(outside, 0, i1[:, 0] - i0[:, 0] + 1)
        wy = np.where(outside, 0, i1[:, 1] - i0[:, 1] + 1)
        # One "run" per (box, bucket row): buckets i0x..i1x of row iy are contiguous in the flat order.
        run_box = np.repeat(np.arange(lo.shape[0]), wy)
        run_row = i0[run_box, 1] + _ragged_arange(wy)
        first = self.starts[run_row * nx + i0[run_box, 0]]
        last = self.starts[run_row * nx + i0[run_box, 0] + wx[run_box]]
        lengths = last - first
        point_pos = np.repeat(first, lengths) + _ragged_arange(lengths)
        return point_pos, np.repeat(run_box, lengths)


    def cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bucket column and row (ix, iy) of points ``xy`` (..., 2) [m], not clipped to the grid."""
        xy = np.asarray(xy, dtype=np.float64)
        return (np.floor((xy[..., 0] - self.lo[0]) / self.cell).astype(np.int64),
                np.floor((xy[..., 1] - self.lo[1]) / self.cell).astype(np.int64))

    def query_cells(self, ix: np.ndarray, iy: np.ndarray, group: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every point of the buckets (ix, iy), one visit per distinct (group, bucket); buckets outside the grid
        are ignored.

        Parameters
        ----------
        ix, iy, group : (k,) int
            Bucket column, row and the query each bucket belongs to.

        Returns
        -------
        pos : (j,) int64
            Positions into `order` (point indices are ``order[pos]``).
        group : (j,) int64
            The query of each candidate, non-decreasing.
        """
        nx, ny = self.shape
        ix, iy, group = (np.asarray(v, dtype=np.int64).ravel() for v in (ix, iy, group))
        ok = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        nb = nx * ny
        key = np.unique(group[ok] * nb + iy[ok] * nx + ix[ok])
        bucket = key % nb
        first = self.starts[bucket]
        lengths = self.starts[bucket + 1] - first
        return np.repeat(first, lengths) + _ragged_arange(lengths), np.repeat(key // nb, lengths)


def _ragged_arange(lengths: np.ndarray) -> np.ndarray:
    """Concatenation of arange(l) for each l in ``lengths`` (k,) int."""
    lengths = np.asarray(lengths, dtype=np.int64)
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offsets = np.repeat(np.cumsum(lengths) - lengths, lengths)
    return np.arange(total, dtype=np.int64) - offsets
