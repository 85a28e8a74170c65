"""Small height-map queries the planner needs (bilinear height, in-bounds tests), vectorised."""

from __future__ import annotations

import numpy as np

from joulepath.terrain.heightmap import HeightMap


def height_at(hm: HeightMap, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear height [m] of ``hm`` at points ``x``, ``y`` (same shape) [m]; NaN outside the cell-centre bounds.

    Same convention as ``HeightMap.height`` (tests check they agree), but leaner: the planner calls it for a few
    points per node, where call overhead dominates.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    ny, nx = hm.z.shape
    u = (x - hm.origin[0]) / hm.resolution
    v = (y - hm.origin[1]) / hm.resolution
    inside = (u >= 0) & (u <= nx - 1) & (v >= 0) & (v <= ny - 1)
    u = np.minimum(np.maximum(u, 0.0), nx - 1)
    v = np.minimum(np.maximum(v, 0.0), ny - 1)
    j0 = np.minimum(u.astype(np.int64), nx - 2)
    i0 = np.minimum(v.astype(np.int64), ny - 2)
    fu, fv = u - j0, v - i0
    z = hm.z
    z00, z01, z10, z11 = z[i0, j0], z[i0, j0 + 1], z[i0 + 1, j0], z[i0 + 1, j0 + 1]
    h = (1 - fv) * ((1 - fu) * z00 + fu * z01) + fv * ((1 - fu) * z10 + fu * z11)
    return np.where(inside, h, np.nan)


def inside_bounds(hm: HeightMap, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Boolean mask, same shape as ``x``: points within the height map's cell-centre bounds."""
    xmin, ymin, xmax, ymax = hm.bounds
    return (x >= xmin) & (x <= xmax) & (y >= ymin) & (y <= ymax)
