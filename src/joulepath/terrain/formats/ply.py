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

    data = PlyData.read(str(path))
    if "vertex" not in data:
        raise fail(path, "PLY has no 'vertex' element")
    v = data["vertex"].data
    names = v.dtype.names or ()
    missing = [c for c in "xyz" if c not in names]
    if missing:
        raise fail(path, f"PLY vertices lack {', '.join(missing)} (have: {', '.join(names)})")
    crs = next((c[4:].strip() for c in data.comments if c.startswith("crs ")), None)  # as `write_ply` records it
    return as_cloud(path, np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64), crs or None)


def write_ply(cloud: PointCloud, path: Path, binary: bool = True) -> None:
    """Write ``cloud`` as float64 vertices, binary little-endian or ASCII."""
    from plyfile import PlyData, PlyElement

    v = np.empty(len(cloud), dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8")])
    v["x"], v["y"], v["z"] = cloud.points.T
    comments = [f"crs {cloud.crs}"] if cloud.crs and "\n" not in cloud.crs else []
    PlyData([PlyElement.describe(v, "vertex")], text=not binary, comments=comments).write(str(path))


register(Format(".ply", "PLY", "cloud", read_ply, write_ply))
