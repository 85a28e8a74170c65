"""LAS / LAZ (``.las``, ``.laz``): a cloud with its CRS (GeoKeys or WKT), via laspy (+ lazrs for LAZ)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from joulepath.terrain.formats.registry import Format, as_cloud, fail, register
from joulepath.terrain.pointcloud import PointCloud

LAS_SCALE = 0.001
"""LAS/LAZ coordinate quantum [m]: written coordinates are exact to ±0.5 mm (int32 range ±2147 km of the offset)."""


def read_las(path: Path, resolution: float | None = None) -> PointCloud:
    """The points of a LAS/LAZ file (n, 3) [m] and its CRS; ``resolution`` is ignored."""
    import laspy

    las = laspy.read(str(path))
    h = las.header
    if len(las.points) != h.point_count:
        raise fail(path, f"LAS header declares {h.point_count} points but the file holds {len(las.points)} records")
    if path.suffix.lower() == ".las" and not getattr(h, "number_of_evlrs", 0):
        end = h.offset_to_point_data + h.point_count * h.point_format.size
        size = path.stat().st_size
        if size != end:
            raise fail(path, f"LAS header declares {h.point_count} points of {h.point_format.size} bytes ending at "
                             f"byte {end}, but the file has {size} bytes")
    pts = np.stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)], axis=1)
    return as_cloud(path, pts, _las_crs(las.header))


def _las_crs(header) -> str | None:
    """CRS of a LAS header from its WKT or GeoKey VLR, without pyproj."""
    from laspy.vlrs.known import GeoKeyDirectoryVlr, WktCoordinateSystemVlr

    for vlr in list(header.vlrs) + list(getattr(header, "evlrs", None) or []):
        if isinstance(vlr, WktCoordinateSystemVlr) and vlr.string.strip():
            return _normalise_crs(vlr.string.strip("\x00 \n"))
        if isinstance(vlr, GeoKeyDirectoryVlr):
            keys = {k.id: k.value_offset for k in vlr.geo_keys}
            for key in (3072, 2048):  # ProjectedCSTypeGeoKey, GeographicTypeGeoKey
                if 1024 <= keys.get(key, 0) < 32767:
                    return f"EPSG:{keys[key]}"
    return None


def _normalise_crs(crs: str) -> str:
    """'EPSG:n' when rasterio (GDAL) identifies the CRS, else the text as given."""
    try:
        from rasterio.crs import CRS

        return CRS.from_user_input(crs).to_string() or crs
    except Exception:
        return crs


def write_las(cloud: PointCloud, path: Path, binary: bool = True) -> None:
    """Write ``cloud`` as LAS 1.4 point format 6 at `LAS_SCALE`, compressed when ``path`` ends in ``.laz``."""
    import laspy
    from laspy.vlrs.known import WktCoordinateSystemVlr

    p = cloud.points
    header = laspy.LasHeader(point_format=6, version="1.4")
    lo, hi = p.min(axis=0), p.max(axis=0)
    offset = np.round(0.5 * (lo + hi))  # whole metres near the centre: int32 covers ±2147 km at 1 mm
    if np.any(np.maximum(hi - offset, offset - lo) / LAS_SCALE >= 2**31 - 1):
        raise fail(path, "points span more than ±2147 km, beyond LAS int32 coordinates at 1 mm")
    header.offsets = offset
    header.scales = np.full(3, LAS_SCALE)
    if cloud.crs:
        try:
            from rasterio.crs import CRS

            header.vlrs.append(WktCoordinateSystemVlr(CRS.from_user_input(cloud.crs).to_wkt()))
            header.global_encoding.wkt = True
        except Exception:
            pass  # an unparseable CRS is dropped rather than written wrong
    las = laspy.LasData(header)
    las.x, las.y, las.z = p[:, 0], p[:, 1], p[:, 2]
    las.write(str(path))


register(Format(".las", "LAS", "cloud", read_las, write_las))
register(Format(".laz", "LAZ", "cloud", read_las, write_las))
