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
    check_tiff_layout(path)  # after GDAL, whose words on a file it cannot read stand ("cannot read as GeoTIFF")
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


_TIFF_TYPES = {3: ("H", 2), 4: ("I", 4), 16: ("Q", 8)}  # SHORT, LONG, LONG8: the types of sizes and offsets


def check_tiff_layout(path: Path) -> None:
    """`TerrainFileError` unless the first image of a classic (non-Big) TIFF holds the strips or tiles its size
    declares, each inside the file. GDAL reads as many rows as ``ImageLength`` says and no more, so a header edited
    to fewer rows than its strips hold would otherwise be read short without a word. Other files are left to GDAL.
    """
    import math
    import struct

    raw = path.read_bytes()
    if len(raw) < 8 or raw[:4] not in (b"II*\x00", b"MM\x00*"):
        return
    bo = "<" if raw[:2] == b"II" else ">"
    (ifd,) = struct.unpack_from(bo + "I", raw, 4)
    if ifd + 2 > len(raw):
        raise fail(path, f"truncated GeoTIFF: its directory at byte {ifd} lies beyond the file's {len(raw)} bytes")
    (n,) = struct.unpack_from(bo + "H", raw, ifd)
    if ifd + 2 + 12 * n > len(raw):
        raise fail(path, f"truncated GeoTIFF: its directory of {n} entries ends beyond the file's {len(raw)} bytes")
    tags: dict[int, list[int]] = {}
    for i in range(n):
        tag, typ, count = struct.unpack_from(bo + "HHI", raw, ifd + 2 + 12 * i)
        if typ not in _TIFF_TYPES or tag not in (256, 257, 273, 277, 278, 279, 284, 322, 323, 324, 325):
            continue
        code, size = _TIFF_TYPES[typ]
        at = ifd + 2 + 12 * i + 8
        if count * size > 4:
            (at,) = struct.unpack_from(bo + "I", raw, at)
        if at + count * size > len(raw):
            raise fail(path, f"truncated GeoTIFF: tag {tag} data ends beyond the file's {len(raw)} bytes")
        tags[tag] = list(struct.unpack_from(f"{bo}{count}{code}", raw, at))
    if 256 not in tags or 257 not in tags:
        return
    width, height = tags[256][0], tags[257][0]
    planes = tags.get(277, [1])[0] if tags.get(284, [1])[0] == 2 else 1
    if 324 in tags and 322 in tags and 323 in tags:
        tw, th = tags[322][0], tags[323][0]
        want, have, what = math.ceil(width / max(tw, 1)) * math.ceil(height / max(th, 1)) * planes, tags[324], "tiles"
        sizes = tags.get(325, [])
    elif 273 in tags:
        rows = min(tags.get(278, [height])[0], height) or height
        want, have, what = math.ceil(height / max(rows, 1)) * planes, tags[273], "strips"
        sizes = tags.get(279, [])
    else:
        return
    if len(have) != want:
        raise fail(path, f"GeoTIFF declares {width} × {height} cells in {want} {what}, but holds {len(have)}")
    for k, (off, size) in enumerate(zip(have, sizes, strict=False)):
        if off + size > len(raw):
            raise fail(path, f"truncated GeoTIFF: {what[:-1]} {k} ends at byte {off + size}, the file has "
                             f"{len(raw)} bytes")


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
