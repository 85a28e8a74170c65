"""Terrain: point clouds, height maps, file formats, procedural families."""

from joulepath.terrain.bundle import Terrain
from joulepath.terrain.heightmap import HeightMap
from joulepath.terrain.index import GridIndex
from joulepath.terrain.pointcloud import PointCloud

__all__ = ["GridIndex", "HeightMap", "PointCloud", "Terrain"]
