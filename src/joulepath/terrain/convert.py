"""Conversions between the two terrain representations: rasterise a cloud, sample a cloud from a map."""

from __future__ import annotations

import numpy as np

from joulepath.errors import TerrainFileError
from joulepath.terrain.heightmap import HeightMap, fill_nodata
from joulepath.terrain.pointcloud import PointCloud

MIN_COVERAGE = 0.5
"""Default least fraction of cells that must hold a point for `rasterise` to interpolate the rest."""


def rasterise(
    cloud: PointCloud,
    resolution: float,
    *,
    min_coverage: float = MIN_COVERAGE,
    fill: str = "linear",
) -> HeightMap:
    """Height map of a cloud: each cell's height is the mean z of the points nearest its centre.

    Cell centres lie on the multiples of ``resolution`` (a point at x belongs to column ``⌊x / resolution + ½⌋``),
    so clouds sampled from a map whose origin is a multiple of the resolution land back on its grid. Cells without
    a point are filled by linear interpolation (nearest cell outside the hull of the data, see `HeightMap.filled`).

    Parameters
    ----------
    cloud : PointCloud
        n ≥ 1 points.
    resolution : float
        Cell size [m].
    min_coverage : float
        Least fraction of the bounding grid's cells holding at least one point; below it a `TerrainFileError`
        says the cloud is too sparse for this resolution.
    fill : str
        Fill policy for empty cells: "linear", "nearest", or "raise".

    Returns
    -------
    HeightMap
        With the cloud's crs and offset.
    """
    if not (resolution > 0 and np.isfinite(resolution)):
        raise ValueError(f"resolution must be positive, got {resolution}")
    p = cloud.points
    if len(p) == 0:
        raise TerrainFileError("cannot rasterise an empty point cloud")
    inv = 1.0 / resolution
    # Round half up, not to even: a lattice half a cell off the centres then fills every cell, not every other.
    ix = np.floor(np.ascontiguousarray(p[:, 0]) * inv + 0.5).astype(np.int64)  # contiguous columns: ~2× faster
    iy = np.floor(np.ascontiguousarray(p[:, 1]) * inv + 0.5).astype(np.int64)
    lo = (int(ix.min()), int(iy.min()))
    nx, ny = int(ix.max()) - lo[0] + 1, int(iy.max()) - lo[1] + 1
    if nx < 2 or ny < 2:
        raise TerrainFileError(f"point cloud spans fewer than 2×2 cells at resolution {resolution} m")
    if nx * ny > 400_000_000:
        raise TerrainFileError(f"rasterising at {resolution} m would make {nx}×{ny} cells; use a coarser resolution")
    flat = (iy - lo[1]) * nx + (ix - lo[0])
    count = np.bincount(flat, minlength=nx * ny)
    total = np.bincount(flat, weights=p[:, 2], minlength=nx * ny)
    coverage = np.count_nonzero(count) / count.size
    if coverage < min_coverage:
        raise TerrainFileError(
            f"point cloud too sparse to rasterise at {resolution} m: {coverage:.0%} of cells hold a point "
            f"(need {min_coverage:.0%}; density {cloud.density():.3g} pts/m²); use a coarser resolution"
        )
    with np.errstate(invalid="ignore", divide="ignore"):
        z = (total / count).reshape(ny, nx)
    z = fill_nodata(z, fill)  # type: ignore[arg-type]
    return HeightMap(z, resolution, (lo[0] * resolution, lo[1] * resolution), crs=cloud.crs, offset=cloud.offset)


def sample_cloud(
    hm: HeightMap,
    density: float = 256.0,
    noise: float = 0.0,
    seed: int | np.random.Generator = 0,
) -> PointCloud:
    """A cloud sampled uniformly over a height map, as a sensor would see it.

    ``round(density · area)`` x-y positions are drawn uniformly over the cell-centre extent, z is the bilinear
    height plus N(0, ``noise``²) sensor noise; points falling on no-data are dropped.

    Parameters
    ----------
    hm : HeightMap
    density : float
        Points per m² (the paper's clouds have 256).
    noise : float
        Standard deviation [m] of the Gaussian noise added to z.
    seed : int or numpy.random.Generator

    Returns
    -------
    PointCloud
        With the map's crs and offset.
    """
    if not (density > 0 and np.isfinite(density)):
        raise ValueError(f"density must be positive, got {density}")
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = hm.bounds
    n = int(round(density * (xmax - xmin) * (ymax - ymin)))
    x = rng.uniform(xmin, xmax, n)
    y = rng.uniform(ymin, ymax, n)
    z = hm.height(x, y)
    if noise > 0:
        z = z + rng.normal(0.0, noise, n)
    ok = np.isfinite(z)
    return PointCloud(np.stack([x[ok], y[ok], z[ok]], axis=1), crs=hm.crs, offset=hm.offset)


DENSITY_SLACK = 0.9
"""`auto_resolution` keeps a resolution for clouds down to this fraction of one point per cell: the density estimate
of a uniformly sampled cloud scatters by a few per cent, and 255 pts/m² must not make 12.5 cm cells of 6.25."""


def auto_resolution(density: float, base: float = 0.0625) -> float:
    """The finest of ``base · 2^k`` [m] at which a cloud of ``density`` pts/m² puts about one point per cell on
    average (≥ `DENSITY_SLACK`; about 63 % of cells hit for uniform points, every cell for a map's exported cell
    centres; `rasterise` interpolates the rest). A map exported at ``base · 2^k`` comes back at that resolution."""
    if not (density > 0 and np.isfinite(density)):
        raise ValueError(f"density must be positive, got {density}")
    res = base
    while density * res * res < DENSITY_SLACK:
        res *= 2
    return res

