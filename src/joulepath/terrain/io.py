"""Read and write terrain files, the format chosen by the file extension (trimesh's ``exchange/load.py`` role).

Each format lives in its own module under `joulepath.terrain.formats` and registers its reader and writer there:

| extension | holds | library |
| --- | --- | --- |
| ``.ply`` | cloud (vertex x, y, z; faces ignored) | plyfile |
| ``.las`` ``.laz`` | cloud, CRS (GeoKeys or WKT) | laspy + lazrs |
| ``.tif`` ``.tiff`` | height map (band 1), georeferencing, CRS, nodata → NaN | rasterio |
| ``.xyz`` ``.csv`` ``.txt`` | cloud: 3+ numeric columns, `,` `;` or blank separated, header lines skipped | numpy |
| ``.npy`` | (n, 3) array = cloud; any other 2-D array = height map (resolution 1 m unless given) | numpy |
| ``.npz`` | joulepath's own format: a height map or a cloud with resolution, origin, crs and offset | numpy |
| ``.pcd`` | cloud (fields x y z; DATA ascii, binary or binary_compressed) | own, PCD v0.7 |
| ``.bag`` ``.mcap`` ``.db3``, ROS 2 bag directory | cloud: one ``sensor_msgs/PointCloud2`` topic merged | rosbags |

Files always hold world coordinates (a re-centred object is written restored); ``.npz`` also records the offset so
reading gives the re-centred object back. Every problem with a file raises `TerrainFileError` with one line that
names the file and the problem.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from joulepath.errors import TerrainFileError
from joulepath.fileio import atomic_path, check_writable_dir
from joulepath.terrain.bundle import Terrain
from joulepath.terrain.convert import auto_resolution, rasterise, sample_cloud
from joulepath.terrain.formats import lookup
from joulepath.terrain.formats.registry import Writer, fail, one_line
from joulepath.terrain.heightmap import HeightMap
from joulepath.terrain.pointcloud import PointCloud

MAX_SAMPLED_POINTS = 20_000_000
"""Largest cloud `load_terrain` samples from a height map (20 M points ≈ 480 MB)."""


# ====================================================================== public API
def read(path: str | Path, *, resolution: float | None = None, topic: str | None = None) -> HeightMap | PointCloud:
    """Read a terrain file; the format follows the extension (see the module docstring).

    Parameters
    ----------
    path : str or Path
    resolution : float or None
        Cell size [m] for a bare 2-D ``.npy`` array (default 1 m); ignored for other formats.
    topic : str or None
        The PointCloud2 topic of a ROS bag (default: its only one); `TerrainFileError` for other formats.

    Returns
    -------
    HeightMap or PointCloud

    Raises
    ------
    TerrainFileError
        Missing, empty, corrupt or truncated file, unknown extension, wrong columns, non-finite values.
    """
    path = Path(path)
    fmt = lookup(path)
    if not path.exists():
        raise fail(path, "no such file")
    if path.is_dir() and fmt.extension != "/":  # "/": a directory format (a ROS 2 bag)
        raise fail(path, "is a directory, not a terrain file")
    if path.is_file() and path.stat().st_size == 0:
        raise fail(path, "empty file")
    if topic is not None and not fmt.takes_topic:
        raise fail(path, f"a topic ({topic!r}) selects data in ROS bags only, not in {fmt.name} files")
    try:
        obj = fmt.read(path, resolution) if topic is None else fmt.read(path, resolution, topic=topic)
    except TerrainFileError:
        raise
    except MemoryError:
        raise fail(path, f"not enough memory to read it as {fmt.name}") from None
    except Exception as exc:  # library errors: corrupt or truncated files
        raise fail(path, f"cannot read as {fmt.name} ({type(exc).__name__}: {one_line(exc)})") from exc
    return _validate(obj, path)


def write(obj: HeightMap | PointCloud | Terrain, path: str | Path, *, binary: bool = True,
          resolution: float | None = None) -> Path:
    """Write a height map or cloud; the format follows the extension.

    A height map written to a point format writes its cell centres (no-data cells dropped); a cloud written to
    ``.tif`` is rasterised (at ``resolution`` [m], default `auto_resolution` of its density). ``binary`` picks
    binary or ASCII PLY/PCD. A `Terrain` writes its height map to map formats and its cloud to point formats.
    Parent directories are created. The file is replaced atomically: a writer that fails or is killed part-way
    leaves the previous file untouched (`OutputError` when ``path`` cannot be written). Returns the path.
    """
    path = Path(path)
    fmt = lookup(path)
    if isinstance(obj, Terrain):
        obj = obj.heightmap if fmt.holds in ("map", "either") else obj.cloud
    if not isinstance(obj, HeightMap | PointCloud):
        raise TypeError(f"cannot write a {type(obj).__name__} as a terrain")
    check_writable_dir(path.parent)
    path.parent.mkdir(parents=True, exist_ok=True)
    if fmt.holds != "either":
        world = obj.restored()
        if fmt.holds == "map":
            if isinstance(world, PointCloud):
                world = rasterise(world, resolution or auto_resolution(world.density()))
        elif isinstance(world, HeightMap):
            world = PointCloud(world.cell_centres(), crs=world.crs)
        obj = world
    _write_atomically(fmt.write, obj, path, binary)
    return path


def _write_atomically(writer: Writer, obj: HeightMap | PointCloud, path: Path, binary: bool) -> None:
    """Run ``writer`` on a temporary file beside ``path`` whose name ends in ``path``'s own suffix (writers and
    their libraries choose the format by it: ``np.save`` adds ``.npy`` otherwise, laspy compresses ``.laz``), then
    rename it onto ``path`` (`joulepath.fileio.atomic_path`: fsynced; on any failure ``path`` keeps its old
    contents and no temporary file stays behind; OSError becomes `OutputError`)."""
    with atomic_path(path) as tmp:
        named = tmp.with_name(tmp.name.removesuffix(".tmp"))  # ".<name>.<random><suffix>", beside ``path``
        try:
            writer(obj, named, binary)
            os.replace(named, tmp)
        finally:
            named.unlink(missing_ok=True)


def load_terrain(
    path: str | Path,
    *,
    resolution: float | None = None,
    density: float = 256.0,
    seed: int = 0,
    fill: str | None = None,
    recentre: bool = False,
    max_points: int = MAX_SAMPLED_POINTS,
    topic: str | None = None,
) -> Terrain:
    """Read any supported file as a `Terrain` (cloud + height map).

    A cloud is rasterised for the physics at ``resolution`` [m] (default `auto_resolution` of its density, 6.25 cm
    for ≥ 256 pts/m²); a height map is resampled to ``resolution`` when given, and sampled into a cloud at
    ``density`` pts/m² (no noise) with ``seed``. For a bare 2-D ``.npy`` array, which has no cell size of its own,
    ``resolution`` is its cell size (default 1 m) rather than a resampling target. No-data cells stay NaN unless
    ``fill`` names a policy ("linear", "nearest", "raise"). ``recentre`` moves both into local coordinates (see
    `PointCloud.recentred`).
    A map whose sampled cloud would exceed ``max_points`` raises `TerrainFileError` (pass a lower ``density``).
    ``topic`` picks the PointCloud2 topic of a ROS bag (see `read`).
    """
    path = Path(path)
    bare = path.suffix.lower() == ".npy"
    obj = read(path, resolution=resolution if bare else None, topic=topic)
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
        raise fail(path, str(exc)) from None
    return Terrain(cloud=cloud, heightmap=hm, name=path.stem)


def _validate(obj: HeightMap | PointCloud, path: Path) -> HeightMap | PointCloud:
    if isinstance(obj, PointCloud):
        if len(obj) == 0:
            raise fail(path, "holds no points")
        bad = ~np.all(np.isfinite(obj.points), axis=1)
        if bad.any():
            raise fail(path, f"{int(bad.sum())} of {len(obj)} points have non-finite coordinates (NaN or inf)")
    else:
        if np.isinf(obj.z).any():
            raise fail(path, f"{int(np.isinf(obj.z).sum())} cells hold infinite elevations")
        if np.isnan(obj.z).all():
            raise fail(path, "holds no valid elevation (every cell is no-data)")
    return obj
