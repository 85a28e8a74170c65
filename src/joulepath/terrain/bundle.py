"""`Terrain`: one terrain in both representations the pipeline needs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from joulepath.terrain.heightmap import HeightMap
from joulepath.terrain.pointcloud import PointCloud


@dataclass(frozen=True)
class Terrain:
    """The cloud (for features, as a robot perceives it) and the height map (for physics) of one terrain."""

    cloud: PointCloud
    heightmap: HeightMap
    name: str = "terrain"

    @classmethod
    def from_heightmap(
        cls,
        hm: HeightMap,
        *,
        density: float = 256.0,
        noise: float = 0.0,
        seed: int | np.random.Generator = 0,
        name: str = "terrain",
    ) -> Terrain:
        """The map itself for the physics and a cloud sampled from it (`sample_cloud`) for the features."""
        from joulepath.terrain.convert import sample_cloud

        return cls(sample_cloud(hm, density=density, noise=noise, seed=seed), hm, name)

    @classmethod
    def from_cloud(cls, cloud: PointCloud, *, resolution: float | None = None, name: str = "terrain") -> Terrain:
        """The cloud itself for the features and its raster (`rasterise`, default `auto_resolution`) for the
        physics."""
        from joulepath.terrain.convert import auto_resolution, rasterise

        return cls(cloud, rasterise(cloud, resolution or auto_resolution(cloud.density())), name)
