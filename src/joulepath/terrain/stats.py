"""What `joulepath terrain info` reports about a terrain: extent, size, resolution or density, slope, roughness.

`terrain_info` computes it as a `TerrainInfo`; `TerrainInfo.to_json` is the ``terrain info --json`` text. Slope and
roughness come from `HeightMap.stats` on `stats_map`: a height map itself, or a cloud rasterised at its automatic
resolution (`auto_resolution` of its density).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from joulepath.errors import JoulepathError
from joulepath.terrain.convert import auto_resolution, rasterise
from joulepath.terrain.heightmap import HeightMap, TerrainStats
from joulepath.terrain.io import read
from joulepath.terrain.pointcloud import PointCloud


def stats_map(obj: HeightMap | PointCloud) -> HeightMap:
    """The height map the statistics of ``obj`` are computed on: ``obj`` itself for a map; for a cloud, its
    re-centred raster at `auto_resolution` of its density [m] (re-centred: UTM-sized coordinates lose no digits)."""
    if isinstance(obj, PointCloud):
        return rasterise(obj.recentred(), auto_resolution(obj.density()))
    return obj


@dataclass(frozen=True)
class TerrainInfo:
    """Summary of one terrain (a file's contents).

    Attributes
    ----------
    file : str
        Where it came from (the path as given; empty for an object passed directly).
    kind : {"heightmap", "pointcloud"}
    crs : str or None
    bounds : (4,) float
        (xmin, ymin, xmax, ymax) [m]: of the cell centres for a map, of the points for a cloud.
    zmin, zmax : float
        Elevation range [m] (no-data cells ignored).
    stats : TerrainStats
        Slope [rad] and roughness [m] of `stats_map`.
    resolution : float
        Cell size [m] of the map, or of the raster the cloud's statistics use.
    n_points : int or None
        Cloud size (None for a map).
    density : float or None
        Cloud density [pts/m²] (`PointCloud.density`; None for a map).
    shape : (ny, nx) or None
        Map cells (None for a cloud).
    """

    file: str
    kind: Literal["heightmap", "pointcloud"]
    crs: str | None
    bounds: tuple[float, float, float, float]
    zmin: float
    zmax: float
    stats: TerrainStats
    resolution: float
    n_points: int | None = None
    density: float | None = None
    shape: tuple[int, int] | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict, keys in the order ``terrain info --json`` prints them; slopes in degrees there."""
        xmin, ymin, xmax, ymax = self.bounds
        st = self.stats
        info: dict[str, Any] = {
            "file": self.file,
            "kind": self.kind,
            "crs": self.crs,
            "extent": {"xmin": xmin, "ymin": ymin, "xmax": xmax, "ymax": ymax, "width": xmax - xmin,
                       "height": ymax - ymin},
        }
        if self.kind == "pointcloud":
            info.update(n_points=self.n_points, density=self.density, zmin=self.zmin, zmax=self.zmax,
                        stats_resolution=self.resolution)
        else:
            ny, nx = self.shape or (0, 0)
            info.update(resolution=self.resolution, n_cells=int(ny * nx), shape=[ny, nx],
                        nodata_fraction=st.nodata_fraction, zmin=self.zmin, zmax=self.zmax)
        info.update(
            slope_mean_deg=float(np.degrees(st.slope_mean)),
            slope_p95_deg=float(np.degrees(st.slope_p95)),
            slope_max_deg=float(np.degrees(st.slope_max)),
            roughness_mean=st.roughness_mean,
            roughness_p95=st.roughness_p95,
            roughness_window=st.window,
        )
        return info

    def to_json(self, indent: int | None = 2) -> str:
        """`to_dict` as JSON text (what ``terrain info --json`` prints)."""
        return json.dumps(self.to_dict(), indent=indent)


def terrain_info(source: str | Path | HeightMap | PointCloud, *, file: str | None = None) -> TerrainInfo:
    """Summarise a terrain file (any format `joulepath.terrain.io.read` reads) or an object already read.

    ``file`` names the source in the result (default: the path, or ``""`` for an object). Raises
    `TerrainFileError` (or another `JoulepathError`) with one line that names the file.
    """
    if isinstance(source, HeightMap | PointCloud):
        obj, name = source, file or ""
    else:
        obj, name = read(source), file if file is not None else str(source)
    try:
        hm = stats_map(obj)
    except JoulepathError as exc:
        raise JoulepathError(f"{name}: {exc}" if name else str(exc)) from None
    st = hm.stats()
    if isinstance(obj, PointCloud):
        zmin, zmax = obj.zrange
        return TerrainInfo(name, "pointcloud", obj.crs, obj.bounds, zmin, zmax, st, hm.resolution,
                           n_points=len(obj), density=obj.density())
    return TerrainInfo(name, "heightmap", obj.crs, obj.bounds, float(np.nanmin(hm.z)), float(np.nanmax(hm.z)), st,
                       hm.resolution, shape=hm.shape)
