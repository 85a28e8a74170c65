"""`Terrain`: one terrain in both representations the pipeline needs."""

from __future__ import annotations

from dataclasses import dataclass

from joulepath.terrain.heightmap import HeightMap
from joulepath.terrain.pointcloud import PointCloud


@dataclass(frozen=True)
class Terrain:
    """The cloud (for features, as a robot perceives it) and the height map (for physics) of one terrain."""

    cloud: PointCloud
    heightmap: HeightMap
    name: str = "terrain"
