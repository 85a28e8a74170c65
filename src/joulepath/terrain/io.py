"""Terrain file readers and writers, chosen by file extension.

| extension | holds | library |
| --- | --- | --- |
| ``.ply`` | cloud (vertex x, y, z; faces ignored) | plyfile |
| ``.las`` ``.laz`` | cloud, CRS (GeoKeys or WKT) | laspy + lazrs |
| ``.tif`` ``.tiff`` | height map (band 1), georeferencing, CRS, nodata → NaN | rasterio |
| ``.xyz`` ``.csv`` ``.txt`` | cloud: 3+ numeric columns, `,` `;` or blank separated, header lines skipped | numpy |
| ``.npy`` | (n, 3) array = cloud; any other 2-D array = height map (resolution 1 m unless given) | numpy |
| ``.npz`` | joulepath's own format: a height map or a cloud with resolution, origin, crs and offset | numpy |
| ``.pcd`` | cloud (fields x y z; DATA ascii, binary or binary_compressed) | own, PCD v0.7 |

Files always hold world coordinates (a re-centred object is written restored); ``.npz`` also records the offset so
reading gives the re-centred object back. Every problem with a file raises `TerrainFileError` with one line that
names the file and the problem.
"""

from __future__ import annotations

import io as _io
import re
import zipfile
from pathlib import Path

import numpy as np

from joulepath.errors import TerrainFileError
from joulepath.terrain.bundle import Terrain
from joulepath.terrain.convert import auto_resolution, rasterise, sample_cloud
from joulepath.terrain.heightmap import HeightMap
from joulepath.terrain.pointcloud import PointCloud

CLOUD_FORMATS = (".ply", ".las", ".laz", ".xyz", ".csv", ".txt", ".pcd")
MAP_FORMATS = (".tif", ".tiff")
EITHER_FORMATS = (".npy", ".npz")
FORMATS = CLOUD_FORMATS + MAP_FORMATS + EITHER_FORMATS

MAX_SAMPLED_POINTS = 20_000_000
"""Largest cloud `load_terrain` samples from a height map (20 M points ≈ 480 MB)."""

LAS_SCALE = 0.001
"""LAS/LAZ coordinate quantum [m]: written coordinates are exact to ±0.5 mm (int32 range ±2147 km of the offset)."""

_NAMES = {
    ".ply": "PLY",
    ".las": "LAS",
    ".laz": "LAZ",
    ".tif": "GeoTIFF",
    ".tiff": "GeoTIFF",
    ".xyz": "XYZ",
    ".csv": "CSV",
    ".txt": "text",
    ".npy": "NPY",
    ".npz": "NPZ",
    ".pcd": "PCD",
}


def _fail(path: Path | str, problem: str) -> TerrainFileError:
    return TerrainFileError(f"{path}: {problem}")


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__)[:200]


# ====================================================================== public API
def read(path: str | Path, *, resolution: float | None = None) -> HeightMap | PointCloud:
    """Read a terrain file; the format follows the extension (see the module docstring).

    Parameters
    ----------
    path : str or Path
    resolution : float or None
        Cell size [m] for a bare 2-D ``.npy`` array (default 1 m); ignored for other formats.

    Returns
    -------
    HeightMap or PointCloud

    Raises
    ------
    TerrainFileError
        Missing, empty, corrupt or truncated file, unknown extension, wrong columns, non-finite values.
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in FORMATS:
        raise _fail(path, f"unknown terrain format {ext or '(no extension)'!r} (supported: {' '.join(FORMATS)})")
    if not path.exists():
        raise _fail(path, "no such file")
    if path.is_dir():
        raise _fail(path, "is a directory, not a terrain file")
    if path.stat().st_size == 0:
        raise _fail(path, "empty file")
    reader = _READERS[ext]
    try:
        obj = reader(path, resolution) if ext == ".npy" else reader(path)
    except TerrainFileError:
        raise
    except MemoryError:
        raise _fail(path, f"not enough memory to read it as {_NAMES[ext]}") from None
    except Exception as exc:  # library errors: corrupt or truncated files
        raise _fail(path, f"cannot read as {_NAMES[ext]} ({type(exc).__name__}: {_one_line(exc)})") from exc
    return _validate(obj, path)


def write(obj: HeightMap | PointCloud | Terrain, path: str | Path, *, binary: bool = True,
          resolution: float | None = None) -> Path:
    """Write a height map or cloud; the format follows the extension.

    A height map written to a point format writes its cell centres (no-data cells dropped); a cloud written to
    ``.tif`` is rasterised (at ``resolution`` [m], default `auto_resolution` of its density). ``binary`` picks
    binary or ASCII PLY/PCD. A `Terrain` writes its height map to map formats and its cloud to point formats.
    Parent directories are created. Returns the path.
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in FORMATS:
        raise _fail(path, f"unknown terrain format {ext or '(no extension)'!r} (supported: {' '.join(FORMATS)})")
    if isinstance(obj, Terrain):
        obj = obj.heightmap if ext in MAP_FORMATS + EITHER_FORMATS else obj.cloud
    if not isinstance(obj, HeightMap | PointCloud):
        raise TypeError(f"cannot write a {type(obj).__name__} as a terrain")
    path.parent.mkdir(parents=True, exist_ok=True)
    if ext == ".npz":
        _write_npz(obj, path)
        return path
    world = obj.restored()
    if ext in MAP_FORMATS:
        if isinstance(world, PointCloud):
            world = rasterise(world, resolution or auto_resolution(world.density()))
        _write_tif(world, path)
    elif ext == ".npy":
        if isinstance(world, HeightMap):
            if world.z.shape[1] == 3:
                raise _fail(path, "a height map 3 cells wide would read back as a point cloud; use .npz")
            np.save(path, world.z)
        else:
            np.save(path, world.points)
    else:
        cloud = world if isinstance(world, PointCloud) else PointCloud(world.cell_centres(), crs=world.crs)
        _CLOUD_WRITERS[ext](cloud, path, binary)
    return path


def load_terrain(
    path: str | Path,
    *,
    resolution: float | None = None,
    density: float = 256.0,
    seed: int = 0,
    fill: str | None = None,
    recentre: bool = False,
    max_points: int = MAX_SAMPLED_POINTS,
) -> Terrain:
    """Read any supported file as a `Terrain` (cloud + height map).

    A cloud is rasterised for the physics at ``resolution`` [m] (default `auto_resolution` of its density, 6.25 cm
    for ≥ 256 pts/m²); a height map is resampled to ``resolution`` when given, and sampled into a cloud at
    ``density`` pts/m² (no noise) with ``seed``. For a bare 2-D ``.npy`` array, which has no cell size of its own,
    ``resolution`` is its cell size (default 1 m) rather than a resampling target. No-data cells stay NaN unless
    ``fill`` names a policy ("linear", "nearest", "raise"). ``recentre`` moves both into local coordinates (see
    `PointCloud.recentred`).
    A map whose sampled cloud would exceed ``max_points`` raises `TerrainFileError` (pass a lower ``density``).
    """
    path = Path(path)
    bare = path.suffix.lower() == ".npy"
    obj = read(path, resolution=resolution if bare else None)
    try:
        if isinstance(obj, PointCloud):
            if recentre:
                obj = obj.recentred()
            hm = rasterise(obj, resolution or auto_resolution(obj.density()))
            cloud = obj
        else:
            hm = obj.recentred() if recentre else obj
            if resolution is not None and not bare and abs(resolution - hm.resolution) > 1e-12:
                hm = hm.resample(resolution)
            xmin, ymin, xmax, ymax = hm.bounds
            n = density * (xmax - xmin) * (ymax - ymin)
            if n > max_points:
                raise TerrainFileError(
                    f"sampling {xmax - xmin:.0f} × {ymax - ymin:.0f} m at {density:g} pts/m² would make {n:.3g} points "
                    f"(limit {max_points:.3g}); pass a lower density"
                )
            cloud = sample_cloud(hm, density=density, seed=seed)
        if fill is not None:
            hm = hm.filled(fill)  # type: ignore[arg-type]
    except TerrainFileError as exc:
        raise _fail(path, str(exc)) from None
    return Terrain(cloud=cloud, heightmap=hm, name=path.stem)


def _validate(obj: HeightMap | PointCloud, path: Path) -> HeightMap | PointCloud:
    if isinstance(obj, PointCloud):
        if len(obj) == 0:
            raise _fail(path, "holds no points")
        bad = ~np.all(np.isfinite(obj.points), axis=1)
        if bad.any():
            raise _fail(path, f"{int(bad.sum())} of {len(obj)} points have non-finite coordinates (NaN or inf)")
    else:
        if np.isinf(obj.z).any():
            raise _fail(path, f"{int(np.isinf(obj.z).sum())} cells hold infinite elevations")
        if np.isnan(obj.z).all():
            raise _fail(path, "holds no valid elevation (every cell is no-data)")
    return obj


def _as_cloud(path: Path, pts: np.ndarray, crs: str | None = None) -> PointCloud:
    pts = np.asarray(pts, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise _fail(path, f"expected x, y, z columns, got an array of shape {pts.shape}")
    return PointCloud(pts, crs=crs)


# ====================================================================== PLY
def _read_ply(path: Path) -> PointCloud:
    from plyfile import PlyData

    data = PlyData.read(str(path))
    if "vertex" not in data:
        raise _fail(path, "PLY has no 'vertex' element")
    v = data["vertex"].data
    names = v.dtype.names or ()
    missing = [c for c in "xyz" if c not in names]
    if missing:
        raise _fail(path, f"PLY vertices lack {', '.join(missing)} (have: {', '.join(names)})")
    crs = next((c[4:].strip() for c in data.comments if c.startswith("crs ")), None)  # as `_write_ply` records it
    return _as_cloud(path, np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64), crs or None)


def _write_ply(cloud: PointCloud, path: Path, binary: bool) -> None:
    from plyfile import PlyData, PlyElement

    v = np.empty(len(cloud), dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8")])
    v["x"], v["y"], v["z"] = cloud.points.T
    comments = [f"crs {cloud.crs}"] if cloud.crs and "\n" not in cloud.crs else []
    PlyData([PlyElement.describe(v, "vertex")], text=not binary, comments=comments).write(str(path))


# ====================================================================== LAS / LAZ
def _read_las(path: Path) -> PointCloud:
    import laspy

    las = laspy.read(str(path))
    pts = np.stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)], axis=1)
    return _as_cloud(path, pts, _las_crs(las.header))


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


def _write_las(cloud: PointCloud, path: Path, binary: bool = True) -> None:
    import laspy
    from laspy.vlrs.known import WktCoordinateSystemVlr

    p = cloud.points
    header = laspy.LasHeader(point_format=6, version="1.4")
    lo, hi = p.min(axis=0), p.max(axis=0)
    offset = np.round(0.5 * (lo + hi))  # whole metres near the centre: int32 covers ±2147 km at 1 mm
    if np.any(np.maximum(hi - offset, offset - lo) / LAS_SCALE >= 2**31 - 1):
        raise _fail(path, "points span more than ±2147 km, beyond LAS int32 coordinates at 1 mm")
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


# ====================================================================== GeoTIFF
def _read_tif(path: Path) -> HeightMap:
    import rasterio

    with rasterio.open(path) as src:
        t = src.transform
        z = src.read(1).astype(np.float64)
        nodata = src.nodata
        crs = src.crs.to_string() if src.crs else None
        if src.count < 1:
            raise _fail(path, "GeoTIFF has no band")
    if abs(t.b) > 1e-12 or abs(t.d) > 1e-12:
        raise _fail(path, "rotated or sheared GeoTIFF grids are not supported")
    if not np.isclose(abs(t.a), abs(t.e), rtol=1e-9, atol=0):
        raise _fail(path, f"non-square pixels ({abs(t.a)} × {abs(t.e)} m) are not supported")
    if nodata is not None:
        z[z == nodata if np.isfinite(nodata) else np.isnan(z)] = np.nan
    h, w = z.shape
    res = abs(t.a)
    # This project's rows go +y (south → north); GeoTIFF rows usually go north → south (t.e < 0).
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
        raise _fail(path, f"GeoTIFF has {h}×{w} cells, need at least 2×2")
    return HeightMap(np.ascontiguousarray(z), res, (x0, y0), crs=crs)


def _write_tif(hm: HeightMap, path: Path) -> None:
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


# ====================================================================== XYZ / CSV / TXT
_NUM = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$|^[+-]?(nan|inf|infinity)$", re.IGNORECASE)


def _read_text(path: Path) -> PointCloud:
    head: list[str] = []
    with open(path, encoding="utf-8", errors="replace") as f:
        for _ in range(200):
            line = f.readline()
            if not line:
                break
            head.append(line)
    n_header, names, delim = 0, None, None
    for line in head:
        s = line.strip()
        if not s or s.startswith(("#", "//", "%")):
            n_header += 1
            continue
        delim = "," if "," in s else (";" if ";" in s else None)
        tokens = [t.strip() for t in (s.split(delim) if delim else s.split())]
        if _NUM.match(tokens[0]):
            break
        names = [t.strip("\"' ").lower() for t in tokens]
        n_header += 1
    else:
        raise _fail(path, "no numeric data line found")
    if names and all(c in names for c in "xyz"):
        cols: tuple[int, ...] = tuple(names.index(c) for c in "xyz")
    else:
        cols = (0, 1, 2)
    first = [t for t in (s.split(delim) if delim else s.split()) if t.strip()]
    if len(first) < 3:
        raise _fail(path, f"expected at least 3 columns (x y z), found {len(first)} in the first data line")
    data = np.loadtxt(path, delimiter=delim, skiprows=n_header, usecols=cols, comments=("#", "//"), ndmin=2,
                      dtype=np.float64)
    return _as_cloud(path, data)


def _write_text(cloud: PointCloud, path: Path, binary: bool = True) -> None:
    delim = "," if path.suffix.lower() == ".csv" else " "
    np.savetxt(path, cloud.points, fmt="%.17g", delimiter=delim, header=delim.join("xyz"), comments="")


# ====================================================================== NPY / NPZ
def _read_npy(path: Path, resolution: float | None) -> HeightMap | PointCloud:
    a = np.load(path, allow_pickle=False)
    if a.dtype.kind not in "fiu":
        raise _fail(path, f"array of dtype {a.dtype} is not numeric")
    if a.ndim != 2:
        raise _fail(path, f"expected a 2-D array ((n, 3) cloud or height map), got shape {a.shape}")
    if a.shape[1] == 3:
        return _as_cloud(path, a)
    if a.shape[0] < 2 or a.shape[1] < 2:
        raise _fail(path, f"a height map needs at least 2×2 cells, got shape {a.shape}")
    return HeightMap(a.astype(np.float64), resolution or 1.0)


def _read_npz(path: Path) -> HeightMap | PointCloud:
    with np.load(path, allow_pickle=False) as f:
        keys = set(f.files)
        kind = str(f["kind"]) if "kind" in keys else ("heightmap" if "z" in keys else "pointcloud")
        crs = str(f["crs"]) if "crs" in keys and str(f["crs"]) else None
        offset = tuple(f["offset"]) if "offset" in keys else (0.0, 0.0, 0.0)
        if kind == "heightmap":
            for key in ("z", "resolution"):
                if key not in keys:
                    raise _fail(path, f"height-map NPZ lacks the {key!r} array (has: {', '.join(sorted(keys))})")
            z = f["z"]
            if z.ndim != 2 or min(z.shape) < 2:
                raise _fail(path, f"'z' must be a 2-D array of at least 2×2 cells, got shape {z.shape}")
            origin = tuple(f["origin"]) if "origin" in keys else (0.0, 0.0)
            return HeightMap(z, float(f["resolution"]), origin, crs=crs, offset=offset)
        if kind == "pointcloud":
            if "points" not in keys:
                raise _fail(path, f"point-cloud NPZ lacks the 'points' array (has: {', '.join(sorted(keys))})")
            cloud = _as_cloud(path, f["points"])
            return PointCloud(cloud.points, crs=crs, offset=offset)
    raise _fail(path, f"unknown NPZ kind {kind!r} (expected 'heightmap' or 'pointcloud')")


def _write_npz(obj: HeightMap | PointCloud, path: Path) -> None:
    """joulepath's NPZ: a zip of .npy arrays with fixed timestamps, so equal terrains give identical bytes."""
    if isinstance(obj, HeightMap):
        arrays = {"kind": np.array("heightmap"), "z": obj.z, "resolution": np.array(obj.resolution),
                  "origin": np.array(obj.origin)}
    else:
        arrays = {"kind": np.array("pointcloud"), "points": obj.points}
    arrays["crs"] = np.array(obj.crs or "")
    arrays["offset"] = np.array(obj.offset, dtype=np.float64)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, arr in arrays.items():
            buf = _io.BytesIO()
            np.lib.format.write_array(buf, np.asarray(arr), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, buf.getvalue())


# ====================================================================== PCD (v0.7)
_PCD_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("I", 1): "i1", ("I", 2): "<i2", ("I", 4): "<i4", ("I", 8): "<i8",
              ("U", 1): "u1", ("U", 2): "<u2", ("U", 4): "<u4", ("U", 8): "<u8"}


def _read_pcd(path: Path) -> PointCloud:
    raw = path.read_bytes()
    header: dict[str, list[str]] = {}
    pos = 0
    while True:
        end = raw.find(b"\n", pos)
        if end < 0:
            raise _fail(path, "PCD header has no DATA line (not a PCD file, or truncated)")
        line = raw[pos:end].decode("ascii", errors="replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        header[key.upper()] = vals
        if key.upper() == "DATA":
            break
    for key in ("FIELDS", "SIZE", "TYPE"):
        if key not in header:
            raise _fail(path, f"PCD header lacks {key}")
    fields = [f.lower() for f in header["FIELDS"]]
    sizes = [int(v) for v in header["SIZE"]]
    types = [v.upper() for v in header["TYPE"]]
    counts = [int(v) for v in header.get("COUNT", ["1"] * len(fields))]
    if not (len(fields) == len(sizes) == len(types) == len(counts)):
        raise _fail(path, "PCD header FIELDS, SIZE, TYPE and COUNT differ in length")
    missing = [c for c in "xyz" if c not in fields]
    if missing:
        raise _fail(path, f"PCD lacks field(s) {', '.join(missing)} (has: {' '.join(fields)})")
    n = int(header["POINTS"][0]) if "POINTS" in header else int(header["WIDTH"][0]) * int(header["HEIGHT"][0])
    kind = header["DATA"][0].lower() if header["DATA"] else ""
    names = [f if f not in fields[:i] else f"{f}_{i}" for i, f in enumerate(fields)]
    try:
        dtype = np.dtype([(nm, _PCD_TYPES[(t, s)], (c,)) if c > 1 else (nm, _PCD_TYPES[(t, s)])
                          for nm, t, s, c in zip(names, types, sizes, counts, strict=True)])
    except KeyError as exc:
        raise _fail(path, f"unsupported PCD TYPE/SIZE {exc.args[0]}") from None
    body = raw[pos:]
    if kind == "ascii":
        cols = [sum(counts[:fields.index(c)]) for c in "xyz"]
        text = body.decode("ascii", errors="replace")
        pts = np.loadtxt(_io.StringIO(text), usecols=cols, ndmin=2, dtype=np.float64)
        if pts.shape[0] != n:
            raise _fail(path, f"PCD header says {n} points but the data holds {pts.shape[0]}")
    elif kind == "binary":
        need = n * dtype.itemsize
        if len(body) < need:
            raise _fail(path, f"truncated PCD: {n} points need {need} bytes of data, found {len(body)}")
        rec = np.frombuffer(body[:need], dtype=dtype, count=n)
        pts = np.stack([rec[c].astype(np.float64) for c in "xyz"], axis=1)
    elif kind == "binary_compressed":
        if len(body) < 8:
            raise _fail(path, "truncated PCD: binary_compressed data lacks its size words")
        csize, usize = (int(v) for v in np.frombuffer(body[:8], dtype="<u4"))
        if len(body) < 8 + csize:
            raise _fail(path, f"truncated PCD: compressed block of {csize} bytes, found {len(body) - 8}")
        data = _lzf_decompress(body[8 : 8 + csize], usize)
        if len(data) != n * dtype.itemsize:
            raise _fail(path, f"PCD compressed block decompresses to {len(data)} bytes, expected {n * dtype.itemsize}")
        # Fields are stored one after another (structure of arrays).
        out, off = {}, 0
        for nm, t, s, c in zip(names, types, sizes, counts, strict=True):
            size = n * s * c
            out[nm] = np.frombuffer(data[off : off + size], dtype=_PCD_TYPES[(t, s)])
            off += size
        pts = np.stack([out[names[fields.index(c)]][:: counts[fields.index(c)]].astype(np.float64) for c in "xyz"], 1)
    else:
        raise _fail(path, f"unknown PCD DATA kind {kind!r} (expected ascii, binary or binary_compressed)")
    return _as_cloud(path, pts)


def _lzf_decompress(src: bytes, size: int) -> bytes:
    """LZF decompression (liblzf format, as PCL's binary_compressed uses) of ``src`` into ``size`` bytes."""
    out = bytearray(size)
    i = o = 0
    n = len(src)
    while i < n:
        ctrl = src[i]
        i += 1
        if ctrl < 32:  # literal run of ctrl + 1 bytes
            ln = ctrl + 1
            if i + ln > n or o + ln > size:
                raise ValueError("corrupt LZF data (literal run overflows)")
            out[o : o + ln] = src[i : i + ln]
            i += ln
            o += ln
        else:  # back reference
            ln = ctrl >> 5
            if ln == 7:
                ln += src[i]
                i += 1
            ref = o - ((ctrl & 0x1F) << 8) - src[i] - 1
            i += 1
            ln += 2
            if ref < 0 or o + ln > size:
                raise ValueError("corrupt LZF data (bad back reference)")
            for _ in range(ln):  # may overlap: copy byte by byte
                out[o] = out[ref]
                o += 1
                ref += 1
    if o != size:
        raise ValueError(f"LZF data decompressed to {o} bytes, expected {size}")
    return bytes(out)


def _write_pcd(cloud: PointCloud, path: Path, binary: bool = True) -> None:
    n = len(cloud)
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\n"
        "VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {'binary' if binary else 'ascii'}\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        if binary:
            f.write(np.ascontiguousarray(cloud.points, dtype="<f8").tobytes())
        else:
            np.savetxt(f, cloud.points, fmt="%.17g")


_READERS = {
    ".ply": _read_ply,
    ".las": _read_las,
    ".laz": _read_las,
    ".tif": _read_tif,
    ".tiff": _read_tif,
    ".xyz": _read_text,
    ".csv": _read_text,
    ".txt": _read_text,
    ".npy": _read_npy,
    ".npz": _read_npz,
    ".pcd": _read_pcd,
}
_CLOUD_WRITERS = {
    ".ply": _write_ply,
    ".las": _write_las,
    ".laz": _write_las,
    ".xyz": _write_text,
    ".csv": _write_text,
    ".txt": _write_text,
    ".pcd": _write_pcd,
}
