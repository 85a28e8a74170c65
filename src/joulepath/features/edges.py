"""`EdgeBatch`: n candidate edges (start pose + primitive) on one terrain, with lazily computed features."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from joulepath.lattice import Lattice
from joulepath.rover import RoverSpec, default_spec
from joulepath.terrain.bundle import Terrain

if TYPE_CHECKING:
    from joulepath.features.grid import EdgeFeatures


@dataclass(eq=False)
class EdgeBatch:
    """n edges on one terrain.

    Attributes
    ----------
    poses : (n, 3) float64
        Start poses (x [m], y [m], yaw [rad]).
    primitives : (n,) int64
        Primitive ids into ``lattice``.
    terrain : Terrain
    lattice : Lattice
    spec : RoverSpec
    feature_path : "exact" or "raster"
        How ``features`` are computed: `edge_features` (the definition; datasets, training, evaluation) or
        `raster_features` (fast, approximate; for planning, docs/features.md).
    """

    poses: np.ndarray
    primitives: np.ndarray
    terrain: Terrain
    lattice: Lattice = field(default_factory=Lattice)
    spec: RoverSpec = field(default_factory=default_spec)
    feature_path: str = "exact"

    def __post_init__(self) -> None:
        self.poses = np.asarray(self.poses, dtype=np.float64).reshape(-1, 3)
        self.primitives = np.asarray(self.primitives, dtype=np.int64).reshape(-1)
        if self.poses.shape[0] != self.primitives.shape[0]:
            raise ValueError(f"{self.poses.shape[0]} poses but {self.primitives.shape[0]} primitives")
        if self.feature_path not in ("exact", "raster"):
            raise ValueError(f"feature_path must be 'exact' or 'raster', got {self.feature_path!r}")

    def __len__(self) -> int:
        return self.poses.shape[0]

    @property
    def curvatures(self) -> np.ndarray:
        """(n,) float curvature [1/m] of each edge."""
        return self.lattice.curvature(self.primitives)

    @cached_property
    def features(self) -> EdgeFeatures:
        """Wheel-trace grids and safety-check results, computed once for all n edges."""
        from joulepath.features.grid import edge_features
        from joulepath.features.raster import raster_features

        compute = raster_features if self.feature_path == "raster" else edge_features
        return compute(self.terrain.cloud, self.poses, self.primitives, self.lattice, self.spec)

    @property
    def grids(self) -> np.ndarray:
        """(n, 32, 8) float32 wheel-trace grids (``features.grids``)."""
        return self.features.grids

    @property
    def traversable(self) -> np.ndarray:
        """(n,) bool result of the safety check (``features.traversable``)."""
        return self.features.traversable
