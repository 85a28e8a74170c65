"""Terrain: point clouds, height maps, file formats, procedural families."""

from joulepath.terrain.heightmap import HeightMap
from joulepath.terrain.pointcloud import PointCloud

__all__ = ["HeightMap", "PointCloud"]
