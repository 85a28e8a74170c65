"""Small height-map queries the planner needs (bilinear height, in-bounds tests), vectorised."""

from __future__ import annotations

import numpy as np

from joulepath.terrain.heightmap import HeightMap


def height_at(hm: HeightMap, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear height [m] of ``hm`` at points ``x``, ``y`` (same shape) [m]; NaN outside the cell-centre bounds.

    `HeightMap.height` (one bilinear look-up for the whole code base, `bilinear_height`), kept under this name for
    the planner's call sites.
    """
    return hm.height(x, y)


def inside_bounds(hm: HeightMap, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Boolean mask, same shape as ``x``: points within the height map's cell-centre bounds."""
    xmin, ymin, xmax, ymax = hm.bounds
    return (x >= xmin) & (x <= xmax) & (y >= ymin) & (y <= ymax)
