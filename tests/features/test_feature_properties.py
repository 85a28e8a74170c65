"""Property: any pose and primitive whose swath lies inside the map gives a finite 32×8 wheel-trace grid."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from joulepath.features.grid import edge_features
from joulepath.lattice import Lattice
from joulepath.planning.collision import SwathBounds
from joulepath.rover import default_spec
from joulepath.terrain import Terrain, sample_cloud
from joulepath.terrain.families import generate

SIZE = 8.0
HM = generate("met", size=SIZE, seed=7)
TERRAIN = Terrain(sample_cloud(HM, density=256.0, seed=7), HM, "met-7")
LATTICE = Lattice()
SPEC = default_spec()
BOUNDS = SwathBounds(HM, LATTICE, SPEC)

poses = st.lists(
    st.tuples(st.floats(0.0, SIZE), st.floats(0.0, SIZE), st.floats(-np.pi, np.pi), st.integers(0, 8)),
    min_size=1, max_size=12,
)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(poses)
def test_inside_map_gives_finite_grid(rows):
    arr = np.array(rows, dtype=np.float64)
    p, prim = arr[:, :3], arr[:, 3].astype(np.int64)
    inside = BOUNDS.poses_inside(p, prim)
    p, prim = p[inside], prim[inside]
    assume(len(prim) > 0)
    f = edge_features(TERRAIN.cloud, p, prim, LATTICE, SPEC)
    assert f.grids.shape == (len(prim), 32, 8) and f.grids.dtype == np.float32
    assert np.isfinite(f.grids).all()
    assert np.isfinite(f.pitch).all() and np.isfinite(f.roll).all()
    # relative to the terrain under the start pivot: the grid's heights stay within the map's relief
    relief = float(np.nanmax(HM.z) - np.nanmin(HM.z))
    assert np.abs(f.grids).max() <= relief + 0.05


def test_some_inside_poses_exist():
    """The strategy is not vacuous: a pose at the map centre is inside for every primitive."""
    p = np.tile([SIZE / 2, SIZE / 2, 0.3], (9, 1))
    assert BOUNDS.poses_inside(p, np.arange(9)).all()
