"""A `HeightMap` as a MuJoCo heightfield, and the terrain look-ups the simulator needs (heights, map mask).

MuJoCo samples a heightfield of ``nrow × ncol`` over ``[-size_x, size_x] × [-size_y, size_y]`` around the
geom's position, row ``i`` at ``y = -size_y + 2 size_y i / (nrow-1)`` and column ``j`` at
``x = -size_x + 2 size_x j / (ncol-1)``, height ``pos_z + data · size_z`` with ``data`` normalised to [0, 1].
A `HeightMap` (``z[i, j]`` at ``origin + (j, i)·res``) therefore maps with no flip:
``size_x = (nx-1)·res/2``, centre ``x = origin_x + size_x`` (same for y), ``pos_z = min z``,
``size_z = max z − min z``. Between samples MuJoCo interpolates on two triangles per cell, the bilinear
`height` here on the full cell: they agree at the samples and on planar cells.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from joulepath.rover.mjcf import HField
from joulepath.terrain.heightmap import HeightMap, bilinear_height

BASE_THICKNESS = 1.0
"""Depth of the heightfield's solid base below its lowest point [m]."""
MIN_RELIEF = 1e-3
"""Elevation range used for a perfectly flat map (MuJoCo needs a positive range) [m]."""


def fill_nans(z: np.ndarray) -> np.ndarray:
    """(ny, nx) heights with every NaN replaced by its nearest valid cell's height (all-NaN raises ValueError)."""
    z = np.asarray(z, dtype=np.float64)
    bad = ~np.isfinite(z)
    if not bad.any():
        return z.copy()
    if bad.all():
        raise ValueError("height map holds no finite height")
    idx = ndimage.distance_transform_edt(bad, return_distances=False, return_indices=True)
    return z[tuple(idx)]


def hfield_for(heightmap: HeightMap) -> tuple[HField, np.ndarray]:
    """Heightfield placement and its normalised data for ``heightmap``.

    Returns
    -------
    HField
        Placement (see module docstring).
    (ny*nx,) float32
        Row-major elevations normalised to [0, 1] (MuJoCo ``hfield_data``).
    """
    z = fill_nans(heightmap.z)
    ny, nx = z.shape
    res = heightmap.resolution
    sx, sy = 0.5 * (nx - 1) * res, 0.5 * (ny - 1) * res
    zmin, zmax = float(z.min()), float(z.max())
    relief = max(zmax - zmin, MIN_RELIEF)
    data = ((z - zmin) / relief).astype(np.float32).ravel()
    ox, oy = heightmap.origin
    hf = HField(nrow=ny, ncol=nx, size=(sx, sy, relief, BASE_THICKNESS), pos=(ox + sx, oy + sy, zmin))
    return hf, data


def height(heightmap: HeightMap, z_filled: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear height [m] of ``z_filled`` (NaN-free ``heightmap.z``) at points ``x, y`` (...), clamped to the map."""
    return bilinear_height(z_filled, heightmap.origin, heightmap.resolution, x, y, clamp=True, nodata=False)


def on_map(heightmap: HeightMap, x: np.ndarray, y: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """(...) bool: points at least ``margin`` [m] inside the map bounds and over a cell that has data."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    xmin, ymin, xmax, ymax = heightmap.bounds
    inside = (x >= xmin + margin) & (x <= xmax - margin) & (y >= ymin + margin) & (y <= ymax - margin)
    inside &= np.isfinite(x) & np.isfinite(y)
    ny, nx = heightmap.shape
    res = heightmap.resolution
    j = np.clip(np.rint((np.where(inside, x, xmin) - heightmap.origin[0]) / res).astype(np.int64), 0, nx - 1)
    i = np.clip(np.rint((np.where(inside, y, ymin) - heightmap.origin[1]) / res).astype(np.int64), 0, ny - 1)
    return inside & np.isfinite(heightmap.z[i, j])
