"""PLY (``.ply``): a cloud of vertex x, y, z (faces ignored), binary or ASCII, via plyfile.

The CRS, when there is one, travels as a ``comment crs <text>`` header line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from joulepath.terrain.formats.registry import Format, as_cloud, fail, register
from joulepath.terrain.pointcloud import PointCloud


def read_ply(path: Path, resolution: float | None = None) -> PointCloud:
    """Vertices of a PLY file as a cloud (n, 3) [m]; ``resolution`` is ignored."""
    from plyfile import PlyData

    with open(path, "rb") as f:
        data = PlyData.read(f, mmap=False)  # raises on too little data (io.read: "cannot read as PLY")
        elements = {e.name: e.data for e in data.elements}  # read now, while the file is open
        consumed = None if data.text or f.closed else f.tell()  # plyfile closes the stream of a text PLY
    check_ply_counts(path)
    if consumed is not None and path.stat().st_size > consumed:  # binary with list properties (faces): by position
        raise fail(path, f"PLY holds more data than its header declares: its elements end at byte {consumed}, "
                         f"the file at {path.stat().st_size}")
    if "vertex" not in elements:
        raise fail(path, "PLY has no 'vertex' element")
    v = elements["vertex"]
    names = v.dtype.names or ()
    missing = [c for c in "xyz" if c not in names]
    if missing:
        raise fail(path, f"PLY vertices lack {', '.join(missing)} (have: {', '.join(names)})")
    crs = next((c[4:].strip() for c in data.comments if c.startswith("crs ")), None)  # as `write_ply` records it
    return as_cloud(path, np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64), crs or None)


_PLY_SIZES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
              "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}


def check_ply_counts(path: Path) -> None:
    """`TerrainFileError` unless the data of a PLY file is exactly what its header declares: as many data lines as
    the elements' rows (ASCII), or as many bytes as their rows need (binary, elements without list properties).
    plyfile alone stops reading where the header's counts end, so extra rows would be dropped without a word."""
    with open(path, "rb") as f:
        head = f.read(65536)
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        return  # not a PLY header: plyfile says what is wrong
    nl = head.find(b"\n", end)
    if nl < 0:
        return
    fmt, elements = "", []  # [(name, count, row size or None for lists)]
    for line in head[:end].decode("ascii", errors="replace").splitlines():
        words = line.split()
        if not words:
            continue
        if words[0] == "format" and len(words) > 1:
            fmt = words[1]
        elif words[0] == "element" and len(words) == 3 and words[2].isdigit():
            elements.append([words[1], int(words[2]), 0])
        elif words[0] == "property" and elements and elements[-1][2] is not None:
            size = _PLY_SIZES.get(words[1]) if len(words) == 3 else None  # "property list …": variable
            elements[-1][2] = None if size is None else elements[-1][2] + size
    declared = ", ".join(f"{n} {name!r}" for name, n, _ in elements)
    data_start = nl + 1
    if fmt == "ascii":
        with open(path, "rb") as f:
            f.seek(data_start)
            lines = sum(1 for line in f if line.strip())
        rows = sum(n for _, n, _ in elements)
        if lines != rows:
            raise fail(path, f"PLY header declares {rows} rows ({declared}) but the file holds {lines} data lines")
    elif fmt.startswith("binary") and all(size is not None for *_, size in elements):
        need = sum(n * size for _, n, size in elements)
        have = path.stat().st_size - data_start
        if have != need:
            what = "truncated PLY" if have < need else "PLY holds more data than its header declares"
            raise fail(path, f"{what}: the header's rows ({declared}) need {need} bytes of data, found {have}")


def write_ply(cloud: PointCloud, path: Path, binary: bool = True) -> None:
    """Write ``cloud`` as float64 vertices, binary little-endian or ASCII."""
    from plyfile import PlyData, PlyElement

    v = np.empty(len(cloud), dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8")])
    v["x"], v["y"], v["z"] = cloud.points.T
    comments = [f"crs {cloud.crs}"] if cloud.crs and "\n" not in cloud.crs else []
    PlyData([PlyElement.describe(v, "vertex")], text=not binary, comments=comments).write(str(path))


register(Format(".ply", "PLY", "cloud", read_ply, write_ply))
