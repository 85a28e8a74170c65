"""The registry of terrain file formats, keyed by file extension.

Each format module (`ply`, `pcd`, `las`, `geotiff`, `text`, `npy`) calls `register` once per extension it
handles, the way trimesh's ``exchange/`` modules feed ``exchange/load.py``; `joulepath.terrain.io` looks formats up
here and adds what every format shares (existence and emptiness checks, one-line errors, validation, coordinate
restoring, cloud ↔ map conversion).

A reader takes ``(path, resolution)`` — ``resolution`` [m] is the cell size of a file that has none of its own
(only a bare 2-D ``.npy``), other readers ignore it — and returns a `HeightMap` or `PointCloud`. A writer takes
``(obj, path, binary)``: a format that ``holds="cloud"`` gets a `PointCloud` in world coordinates, ``"map"`` a
`HeightMap` in world coordinates, ``"either"`` the object as given (it restores world coordinates itself, or keeps
the offset). ``binary`` picks binary or ASCII where the format has both. `joulepath.terrain.io.write` hands every
writer a temporary path beside the destination, ending in the destination's own suffix, and renames it onto the
destination only once the writer has returned (atomic replacement); a writer need not take care of that itself.
A reader compares what the file declares (counts, shapes, sizes) with the data it holds and raises on a mismatch.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from joulepath.errors import TerrainFileError
from joulepath.terrain.heightmap import HeightMap
from joulepath.terrain.pointcloud import PointCloud

Holds = Literal["cloud", "map", "either"]
Reader = Callable[[Path, float | None], HeightMap | PointCloud]
Writer = Callable[[HeightMap | PointCloud, Path, bool], None]


@dataclass(frozen=True)
class Format:
    """One file extension's reader and writer.

    Attributes
    ----------
    extension : str
        Lower-case, with the dot (``".ply"``).
    name : str
        What error messages call it (``"PLY"``).
    holds : {"cloud", "map", "either"}
        What the file stores, which decides what `write` hands the writer (see the module docstring).
    read : Reader
    write : Writer
    takes_topic : bool
        The reader takes a ``topic=`` keyword (ROS bags: which recorded topic holds the terrain).
    """

    extension: str
    name: str
    holds: Holds
    read: Reader
    write: Writer
    takes_topic: bool = False


_FORMATS: dict[str, Format] = {}
_DIRECTORIES: dict[str, Format] = {}  # marker file name → format of a directory holding it (ROS 2 bags)


def register(fmt: Format) -> Format:
    """Add ``fmt`` to the registry (a later registration of the same extension replaces it); returns it."""
    ext = fmt.extension.lower()
    if not ext.startswith("."):
        raise ValueError(f"extension must start with a dot, got {fmt.extension!r}")
    _FORMATS[ext] = fmt
    return fmt


def register_directory(marker: str, fmt: Format) -> Format:
    """Make a directory holding a file named ``marker`` read as ``fmt`` (a ROS 2 bag: ``metadata.yaml``).

    By convention such a format's ``extension`` is ``"/"``, which is how `joulepath.terrain.io.read` tells it
    accepts a directory."""
    _DIRECTORIES[marker] = fmt
    return fmt


def extensions() -> tuple[str, ...]:
    """Registered extensions, in registration order."""
    return tuple(_FORMATS)


def lookup(path: Path | str) -> Format:
    """The format of ``path`` by its (case-insensitive) extension; `TerrainFileError` naming the file if unknown."""
    if Path(path).is_dir():
        for marker, dir_fmt in _DIRECTORIES.items():
            if (Path(path) / marker).is_file():
                return dir_fmt
    ext = Path(path).suffix.lower()
    fmt = _FORMATS.get(ext)
    if fmt is None:
        raise fail(path, f"unknown terrain format {ext or '(no extension)'!r} (supported: {' '.join(_FORMATS)})")
    return fmt


def fail(path: Path | str, problem: str) -> TerrainFileError:
    """The one-line error every format raises: ``"<path>: <problem>"``."""
    return TerrainFileError(f"{path}: {problem}")


def one_line(exc: BaseException) -> str:
    """The first line of an exception's message (at most 200 characters), or its type name."""
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__)[:200]


def as_cloud(path: Path, pts: np.ndarray, crs: str | None = None) -> PointCloud:
    """A `PointCloud` of ``pts`` (n, 3) [m]; `TerrainFileError` naming ``path`` for any other shape."""
    pts = np.asarray(pts, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise fail(path, f"expected x, y, z columns, got an array of shape {pts.shape}")
    return PointCloud(pts, crs=crs)
