"""NumPy (``.npy``, ``.npz``).

``.npy``: a bare array — (n, 3) is a cloud, any other 2-D array a height map with its origin at (0, 0) and the
cell size the caller gives (default 1 m). Written in world coordinates.

``.npz``: joulepath's own format, a height map (``z``, ``resolution``, ``origin``) or a cloud (``points``), with
``kind``, ``crs`` and the re-centring ``offset``, so reading gives the re-centred object back. Written with fixed
zip timestamps: equal terrains give identical bytes.
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np

from joulepath.terrain.formats.registry import Format, as_cloud, fail, register
from joulepath.terrain.heightmap import HeightMap
from joulepath.terrain.pointcloud import PointCloud


def read_npy(path: Path, resolution: float | None = None) -> HeightMap | PointCloud:
    """A cloud for an (n, 3) array, else a height map of cell size ``resolution`` [m] (default 1 m)."""
    check_npy_size(path)
    a = np.load(path, allow_pickle=False)
    if a.dtype.kind not in "fiu":
        raise fail(path, f"array of dtype {a.dtype} is not numeric")
    if a.ndim != 2:
        raise fail(path, f"expected a 2-D array ((n, 3) cloud or height map), got shape {a.shape}")
    if a.shape[1] == 3:
        return as_cloud(path, a)
    if a.shape[0] < 2 or a.shape[1] < 2:
        raise fail(path, f"a height map needs at least 2×2 cells, got shape {a.shape}")
    return HeightMap(a.astype(np.float64), resolution or 1.0)


def check_npy_size(path: Path) -> None:
    """`TerrainFileError` unless a ``.npy`` file holds exactly the bytes its header's shape and dtype declare
    (``np.load`` reads that many and ignores anything after them)."""
    with open(path, "rb") as f:
        try:
            version = np.lib.format.read_magic(f)
            read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape, _fortran, dtype = read(f)
        except (ValueError, OSError):
            return  # not an NPY header: np.load says what is wrong
        start = f.tell()
    need = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    have = path.stat().st_size - start
    if have != need and not dtype.hasobject:
        what = "truncated NPY" if have < need else "NPY holds more data than its header declares"
        raise fail(path, f"{what}: shape {tuple(shape)} of {dtype} needs {need} bytes, found {have}")


def write_npy(obj: HeightMap | PointCloud, path: Path, binary: bool = True) -> None:
    """Write the world-coordinate heights (ny, nx) or points (n, 3) as a bare array; ``binary`` is ignored."""
    world = obj.restored()
    if isinstance(world, HeightMap):
        if world.z.shape[1] == 3:
            raise fail(path, "a height map 3 cells wide would read back as a point cloud; use .npz")
        np.save(path, world.z)
    else:
        np.save(path, world.points)


def read_npz(path: Path, resolution: float | None = None) -> HeightMap | PointCloud:
    """The height map or cloud of a joulepath NPZ, re-centring offset included; ``resolution`` is ignored."""
    with np.load(path, allow_pickle=False) as f:
        keys = set(f.files)
        kind = str(f["kind"]) if "kind" in keys else ("heightmap" if "z" in keys else "pointcloud")
        crs = str(f["crs"]) if "crs" in keys and str(f["crs"]) else None
        offset = tuple(_vector(path, f["offset"], "offset", (3,))) if "offset" in keys else (0.0, 0.0, 0.0)
        if kind == "heightmap":
            for key in ("z", "resolution"):
                if key not in keys:
                    raise fail(path, f"height-map NPZ lacks the {key!r} array (has: {', '.join(sorted(keys))})")
            z = f["z"]
            if z.ndim != 2 or min(z.shape) < 2:
                raise fail(path, f"'z' must be a 2-D array of at least 2×2 cells, got shape {z.shape}")
            res = _vector(path, f["resolution"], "resolution", ())
            if not (res > 0 and np.isfinite(res)):
                raise fail(path, f"'resolution' must be a positive cell size [m], got {float(res)}")
            origin = tuple(_vector(path, f["origin"], "origin", (2,))) if "origin" in keys else (0.0, 0.0)
            return HeightMap(z, float(res), origin, crs=crs, offset=offset)
        if kind == "pointcloud":
            if "points" not in keys:
                raise fail(path, f"point-cloud NPZ lacks the 'points' array (has: {', '.join(sorted(keys))})")
            cloud = as_cloud(path, f["points"])
            return PointCloud(cloud.points, crs=crs, offset=offset)
    raise fail(path, f"unknown NPZ kind {kind!r} (expected 'heightmap' or 'pointcloud')")


def _vector(path: Path, a: np.ndarray, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """``a`` as finite float64 of ``shape``; `TerrainFileError` naming the file and the array otherwise."""
    if a.shape != shape or a.dtype.kind not in "fiu":
        want = "a number" if shape == () else f"{shape[0]} numbers"
        raise fail(path, f"{name!r} must be {want}, got an array of shape {a.shape} and dtype {a.dtype}")
    a = a.astype(np.float64)
    if not np.all(np.isfinite(a)):
        raise fail(path, f"{name!r} holds a non-finite value: {a.tolist()}")
    return a


def write_npz(obj: HeightMap | PointCloud, path: Path, binary: bool = True) -> None:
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
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asarray(arr), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, buf.getvalue())


register(Format(".npy", "NPY", "either", read_npy, write_npy))
register(Format(".npz", "NPZ", "either", read_npz, write_npz))
