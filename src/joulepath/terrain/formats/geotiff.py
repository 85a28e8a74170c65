"""GeoTIFF (``.tif``, ``.tiff``): a height map from band 1 with its georeferencing and CRS, via rasterio.

No-data cells read as NaN. This project's rows run +y (south → north); GeoTIFF rows usually run north → south, so
rows (and columns, for a negative x step) are flipped on the way in and out.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from joulepath.terrain.formats.registry import Format, fail, register
from joulepath.terrain.heightmap import HeightMap


def read_geotiff(path: Path, resolution: float | None = None) -> HeightMap:
    """Band 1 of a north-up (or south-up) GeoTIFF with square pixels as a height map; ``resolution`` is ignored."""
    import rasterio

    with rasterio.open(path) as src:
        if src.count < 1:
            raise fail(path, "GeoTIFF has no band")
        t = src.transform
        z = src.read(1).astype(np.float64)
        if z.shape != (src.height, src.width):
            raise fail(path, f"GeoTIFF declares {src.width} × {src.height} cells but band 1 holds {z.shape[1]} × "
                             f"{z.shape[0]}")
        nodata = src.nodata
        crs = src.crs.to_string() if src.crs else None
    if abs(t.b) > 1e-12 or abs(t.d) > 1e-12:
        raise fail(path, "rotated or sheared GeoTIFF grids are not supported")
    if not np.isclose(abs(t.a), abs(t.e), rtol=1e-9, atol=0):
        raise fail(path, f"non-square pixels ({abs(t.a)} × {abs(t.e)} m) are not supported")
    if nodata is not None:
        z[z == nodata if np.isfinite(nodata) else np.isnan(z)] = np.nan
    h, w = z.shape
    res = abs(t.a)
    if t.e < 0:
        z = z[::-1]
        y0 = t.f + t.e * (h - 0.5)
    else:
        y0 = t.f + 0.5 * t.e
    if t.a < 0:
        z = z[:, ::-1]
        x0 = t.c + t.a * (w - 0.5)
    else:
        x0 = t.c + 0.5 * t.a
    if h < 2 or w < 2:
        raise fail(path, f"GeoTIFF has {h}×{w} cells, need at least 2×2")
    return HeightMap(np.ascontiguousarray(z), res, (x0, y0), crs=crs)


def write_geotiff(hm: HeightMap, path: Path, binary: bool = True) -> None:
    """Write ``hm`` as a north-up float64 LZW GeoTIFF, NaN as no-data; ``binary`` is ignored."""
    import rasterio
    from rasterio.transform import Affine  # re-exported from the affine package rasterio depends on

    ny, nx = hm.shape
    r = hm.resolution
    xmin, _, _, ymax = hm.bounds
    profile = dict(
        driver="GTiff", height=ny, width=nx, count=1, dtype="float64", nodata=float("nan"), compress="lzw",
        transform=Affine(r, 0.0, xmin - r / 2, 0.0, -r, ymax + r / 2),
    )
    if hm.crs:
        profile["crs"] = hm.crs
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(hm.z[::-1], 1)  # north row first


register(Format(".tif", "GeoTIFF", "map", read_geotiff, write_geotiff))
register(Format(".tiff", "GeoTIFF", "map", read_geotiff, write_geotiff))
