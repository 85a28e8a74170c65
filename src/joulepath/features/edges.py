"""`EdgeBatch`: n candidate edges (start pose + primitive) on one terrain, with lazily computed features."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from joulepath.lattice import Lattice
from joulepath.rover import RoverSpec, default_spec
from joulepath.terrain.bundle import Terrain

if TYPE_CHECKING:
    from joulepath.features.grid import EdgeFeatures


class EdgeBatch:
    """n edges on one terrain, and their features (computed once, on first use, for all n edges).

    Parameters
    ----------
    poses : (n, 3) float
        Start poses (x [m], y [m], yaw [rad]).
    primitives : (n,) int
        Primitive ids into ``lattice``.
    terrain : Terrain
        Anything with a ``cloud`` (the features read only the point cloud).
    lattice : Lattice, optional
        Default ``Lattice()``.
    spec : RoverSpec, optional
        Default ``default_spec()``.
    features : EdgeFeatures, optional
        The edges' features when already known (from a dataset's feature cache, or sliced from a bigger batch);
        they must have n rows. Otherwise they are computed from ``terrain.cloud`` on first access.

    Attributes
    ----------
    poses : (n, 3) float64
    primitives : (n,) int64
    terrain, lattice, spec
    feature_path : "exact" or "raster"
        How ``features`` are computed: `edge_features` (the definition; datasets, training, evaluation) or
        `raster_features` (fast, approximate; for planning, docs/features.md).
    """

    def __init__(self, poses: np.ndarray, primitives: np.ndarray, terrain: Terrain, lattice: Lattice | None = None,
                 spec: RoverSpec | None = None, *, features: EdgeFeatures | None = None,
                 feature_path: str = "exact") -> None:
        self.poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        self.primitives = np.asarray(primitives, dtype=np.int64).reshape(-1)
        if self.poses.shape[0] != self.primitives.shape[0]:
            raise ValueError(f"{self.poses.shape[0]} poses but {self.primitives.shape[0]} primitives")
        self.terrain = terrain
        self.lattice = Lattice() if lattice is None else lattice
        self.spec = default_spec() if spec is None else spec
        if features is not None and len(features) != self.poses.shape[0]:
            raise ValueError(f"{self.poses.shape[0]} edges but features of {len(features)}")
        if feature_path not in ("exact", "raster"):
            raise ValueError(f"feature_path must be 'exact' or 'raster', got {feature_path!r}")
        self.feature_path = feature_path
        self._features = features

    def __len__(self) -> int:
        return self.poses.shape[0]

    def __repr__(self) -> str:
        state = "computed" if self._features is not None else "not computed"
        return f"EdgeBatch(n={len(self)}, terrain={getattr(self.terrain, 'name', '?')!r}, features {state})"

    @property
    def curvatures(self) -> np.ndarray:
        """(n,) float curvature [1/m] of each edge."""
        return self.lattice.curvature(self.primitives)

    @property
    def has_features(self) -> bool:
        """Whether the features are already known (``features`` will not compute anything)."""
        return self._features is not None

    @property
    def features(self) -> EdgeFeatures:
        """Wheel-trace grids and safety-check results, computed once for all n edges."""
        if self._features is None:
            from joulepath.features.grid import edge_features
            from joulepath.features.raster import raster_features

            compute = raster_features if self.feature_path == "raster" else edge_features
            self._features = compute(self.terrain.cloud, self.poses, self.primitives, self.lattice, self.spec)
        return self._features

    @property
    def grids(self) -> np.ndarray:
        """(n, 32, 8) float32 wheel-trace grids (``features.grids``)."""
        return self.features.grids

    @property
    def traversable(self) -> np.ndarray:
        """(n,) bool result of the safety check (``features.traversable``)."""
        return self.features.traversable

    def subset(self, index: np.ndarray | slice) -> EdgeBatch:
        """The edges selected by ``index`` ((m,) int array, (n,) bool mask or slice), in that order.

        Features already known are sliced along with the poses (never recomputed); features not yet computed
        stay lazy, so the subset computes only its own.
        """
        idx = np.atleast_1d(np.arange(len(self))[index])
        feats = None if self._features is None else self._features.take(idx)
        return EdgeBatch(self.poses[idx], self.primitives[idx], self.terrain, self.lattice, self.spec,
                         features=feats, feature_path=self.feature_path)
