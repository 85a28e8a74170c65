"""Terrain: point clouds, height maps, file formats, procedural families."""

from joulepath.terrain.bundle import Terrain
from joulepath.terrain.convert import auto_resolution, rasterise, sample_cloud
from joulepath.terrain.heightmap import HeightMap, TerrainStats
from joulepath.terrain.index import GridIndex
from joulepath.terrain.io import load_terrain
from joulepath.terrain.pointcloud import BandPoints, PointCloud
from joulepath.terrain.stats import TerrainInfo, terrain_info

__all__ = [
    "BandPoints",
    "GridIndex",
    "HeightMap",
    "PointCloud",
    "Terrain",
    "TerrainInfo",
    "TerrainStats",
    "auto_resolution",
    "load_terrain",
    "rasterise",
    "sample_cloud",
    "terrain_info",
]
