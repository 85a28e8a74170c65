"""Edge pruning: the map-bounds test on each edge's swath and the injectable safety check."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from joulepath.features.edges import EdgeBatch
from joulepath.features.grid import SWATH_HALF_WIDTH
from joulepath.lattice import Lattice
from joulepath.planning.terrain_query import inside_bounds
from joulepath.rover import RoverSpec, default_spec
from joulepath.terrain.heightmap import HeightMap


class SafetyCheck(Protocol):
    """Anything that flags the traversable edges of a batch: ``check(edges) -> (n,) bool``."""

    def __call__(self, edges: EdgeBatch) -> np.ndarray: ...


@dataclass(frozen=True)
class FeatureSafetyCheck:
    """The features stage's geometric safety check: ``edges.features.traversable`` (plane-fit pitch, roll, residual).

    It is applied for every model, including those whose ``predict`` never reads features (e.g. the simulator),
    so all models plan over the same traversable graph. Computing the features here also caches them on the
    batch, so a learned model's ``predict`` on the same batch reuses them.
    """

    def __call__(self, edges: EdgeBatch) -> np.ndarray:
        return np.asarray(edges.features.traversable, dtype=bool)


@dataclass(frozen=True)
class NoSafetyCheck:
    """Accepts every in-bounds edge (for tests and for models that do their own checking)."""

    def __call__(self, edges: EdgeBatch) -> np.ndarray:
        return np.ones(len(edges), dtype=bool)


class SwathBounds:
    """Map-bounds test: an edge is kept only if its whole swath lies inside the height map's bounds.

    The swath is the rover's wheel-trace footprint: arc length from −wheelbase/2 (rear axle at the start) to
    length + wheelbase/2 (front axle at the end), lateral ±0.375 m. Its outline is sampled (17 stations × 2
    sides, plus the centre line) in each primitive's local frame once; per node the 9 outlines are moved to the
    node's pose and tested against the bounds, so the test is a few small numpy operations.
    """

    def __init__(self, heightmap: HeightMap, lattice: Lattice, spec: RoverSpec | None = None, stations: int = 17):
        spec = spec or default_spec()
        half_wb = 0.5 * spec.geometry.wheelbase
        s = np.linspace(-half_wb, lattice.length + half_wb, stations)
        prims = np.arange(lattice.n)
        centre = lattice.sample(np.zeros((lattice.n, 3)), prims, s)  # (9, k, 3) local frame
        nx, ny = -np.sin(centre[..., 2]), np.cos(centre[..., 2])
        pts = []
        for side in (-SWATH_HALF_WIDTH, 0.0, SWATH_HALF_WIDTH):
            pts.append(np.stack([centre[..., 0] + side * nx, centre[..., 1] + side * ny], axis=-1))
        self.local = np.concatenate(pts, axis=1)  # (9, 3k, 2)
        self.heightmap = heightmap

    def __call__(self, pose: np.ndarray, primitives: np.ndarray | None = None) -> np.ndarray:
        """(m,) bool: swath of each primitive (default all 9) from ``pose`` (3,) stays inside the map."""
        local = self.local if primitives is None else self.local[np.asarray(primitives)]
        c, s = np.cos(pose[2]), np.sin(pose[2])
        x = pose[0] + c * local[..., 0] - s * local[..., 1]
        y = pose[1] + s * local[..., 0] + c * local[..., 1]
        return np.all(inside_bounds(self.heightmap, x, y), axis=1)

    def poses_inside(self, poses: np.ndarray, primitives: np.ndarray) -> np.ndarray:
        """(m,) bool for m edges given as start poses (m, 3) and primitive ids (m,)."""
        local = self.local[np.asarray(primitives)]
        c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
        x = poses[:, 0:1] + c * local[..., 0] - s * local[..., 1]
        y = poses[:, 1:2] + s * local[..., 0] + c * local[..., 1]
        return np.all(inside_bounds(self.heightmap, x, y), axis=1)

