"""Constructed point clouds for the features tests (numpy only, seeded)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from joulepath.features.grid import CELL, SWATH_HALF_WIDTH
from joulepath.lattice import arc_poses
from joulepath.terrain import PointCloud

S_START = -0.3125  # −wheelbase/2 of the default spec


def surface_cloud(
    f: Callable[[np.ndarray, np.ndarray], np.ndarray],
    lo: tuple[float, float] = (-4.0, -4.0),
    hi: tuple[float, float] = (4.0, 4.0),
    density: float = 256.0,
    seed: int = 0,
) -> PointCloud:
    """A jittered-grid cloud of ``density`` pts/m² on the surface z = f(x, y)."""
    rng = np.random.default_rng(seed)
    h = 1.0 / np.sqrt(density)
    xs = np.arange(lo[0], hi[0], h)
    ys = np.arange(lo[1], hi[1], h)
    gx, gy = np.meshgrid(xs, ys)
    x = gx.ravel() + rng.uniform(0, h, gx.size)
    y = gy.ravel() + rng.uniform(0, h, gy.size)
    return PointCloud(np.c_[x, y, f(x, y)])


def arc_to_world(pose: np.ndarray, curvature: float, s: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(k, 2) world xy of points at arc length ``s`` (k,) and lateral offset ``d`` (k,) of an arc from ``pose``."""
    p = arc_poses(np.asarray(pose, dtype=float).reshape(1, 3), np.array([curvature]), np.asarray(s)[None, :])[0]
    return p[:, :2] + np.asarray(d)[:, None] * np.c_[-np.sin(p[:, 2]), np.cos(p[:, 2])]


def cell_centres(row: np.ndarray, lateral: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(s, d) [m] of the centres of swath cells (row along s, lateral cell 0 = leftmost of 12)."""
    return S_START + (np.asarray(row) + 0.5) * CELL, SWATH_HALF_WIDTH - (np.asarray(lateral) + 0.5) * CELL


def swath_cell_cloud(
    pose: np.ndarray, curvature: float, z_of_sd: Callable[[np.ndarray, np.ndarray], np.ndarray]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One point at the centre of each of the 32 × 12 swath cells of an arc: (xy (384, 2), s, d) and its z."""
    r, c = np.meshgrid(np.arange(32), np.arange(12), indexing="ij")
    s, d = cell_centres(r.ravel(), c.ravel())
    xy = arc_to_world(pose, curvature, s, d)
    return np.c_[xy, z_of_sd(s, d)], s, d
