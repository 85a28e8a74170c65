"""EdgeBatch: lazy features computed once, and ``subset`` carrying already computed features with it."""

from __future__ import annotations

import numpy as np
import pytest

from joulepath.features.edges import EdgeBatch
from joulepath.terrain import HeightMap, PointCloud, Terrain


def _plane(size: float = 8.0, slope: float = 0.1, res: float = 0.0625) -> Terrain:
    """z = slope·x as a height map and a point cloud on the cell centres (256 pts/m²)."""
    xs = np.arange(int(round(size / res)) + 1) * res
    X, Y = np.meshgrid(xs, xs)
    cloud = PointCloud(np.stack([X.ravel(), Y.ravel(), (slope * X).ravel()], axis=1))
    return Terrain(cloud=cloud, heightmap=HeightMap(slope * X, res, (0.0, 0.0)), name="plane")


@pytest.fixture(scope="module")
def terrain() -> Terrain:
    return _plane()


def _batch(terrain: Terrain) -> EdgeBatch:
    yaw = np.linspace(-np.pi, np.pi, 9, endpoint=False)
    return EdgeBatch(np.column_stack([np.full(9, 4.0), np.full(9, 4.0), yaw]), np.arange(9), terrain)


def test_subset_slices_computed_features_without_recomputing(terrain):
    edges = _batch(terrain)
    full = edges.features
    for index in (np.array([7, 2, 5]), np.arange(9) % 2 == 0, slice(3, 6)):
        sub = edges.subset(index)
        want = np.arange(9)[index]
        assert sub.has_features
        np.testing.assert_array_equal(sub.primitives, want)
        np.testing.assert_array_equal(sub.poses, edges.poses[want])
        assert sub.features.grids is not full.grids  # a slice of the cache, not the same array
        np.testing.assert_array_equal(sub.features.grids, full.grids[want])
        np.testing.assert_array_equal(sub.features.pitch, full.pitch[want])
        np.testing.assert_array_equal(sub.features.flags, full.flags[want])


def test_subset_of_a_lazy_batch_computes_the_same_features(terrain):
    """Before features exist, a subset stays lazy and computes exactly the rows the full batch would give."""
    lazy = _batch(terrain).subset(np.array([1, 4]))
    assert not lazy.has_features
    full = _batch(terrain).features
    np.testing.assert_allclose(lazy.features.grids, full.grids[[1, 4]], atol=1e-6)
    # On a 10 % plane the pitch of an edge heading along +x is atan(0.1) up to its heading: |pitch| ≤ atan(0.1).
    assert np.all(np.abs(lazy.features.pitch) <= np.arctan(0.1) + 1e-3)


def test_empty_subset_and_given_features(terrain):
    edges = _batch(terrain)
    empty = edges.subset(slice(0, 0))
    assert len(empty) == 0 and empty.poses.shape == (0, 3)
    again = EdgeBatch(edges.poses, edges.primitives, terrain, features=edges.features)
    assert again.has_features and again.features is edges.features
    with pytest.raises(ValueError, match="9 edges but features of 2"):
        EdgeBatch(edges.poses, edges.primitives, terrain, features=edges.features.take(np.array([0, 1])))
