"""Synthetic data for the model tests: wheel-trace grids of planar ramps plus bumps, analytic energies.

Helpers only; the fixtures are in conftest.py.
"""

from __future__ import annotations

import numpy as np

from joulepath.features.edges import EdgeBatch
from joulepath.features.grid import EdgeFeatures
from joulepath.lattice import Lattice
from joulepath.terrain import HeightMap, PointCloud, Terrain

ROW_S = -0.3125 + (np.arange(32) + 0.5) * 0.0625
"""Arc length [m] of each grid row's centre (rear axle at the start → front axle at the end)."""
COL_LAT = np.array([0.34375, 0.28125, 0.21875, 0.15625, -0.15625, -0.21875, -0.28125, -0.34375])
"""Lateral offset [m] of each grid column's centre (left band outermost first, then the right band)."""
MG = 25.0 * 9.81


def synthetic(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """n synthetic edges: a plane (pitch ±12°, roll ±8°) plus 0–3 Gaussian bumps of up to 6 cm per band.

    Energy target (analytic, J): net = m·g·Δz + 7 J rolling + 40 J/m × (summed rises along the wheel bands)/2,
    consumption = max(net, 0) + 0.5·bumps, recovery = 0.3·max(−net, 0). It depends on the relief in physical
    units (climb, bump height), which is what the model must see.
    """
    rng = np.random.default_rng(seed)
    pitch = rng.uniform(-0.21, 0.21, n)
    roll = rng.uniform(-0.14, 0.14, n)
    curvature = Lattice().curvatures[rng.integers(0, 9, n)]
    grids = np.tan(pitch)[:, None, None] * ROW_S[None, :, None] + np.tan(roll)[:, None, None] * COL_LAT[None, None, :]
    n_bumps = rng.integers(0, 4, n)
    for b in range(3):
        on = (n_bumps > b)[:, None, None]
        centre = rng.uniform(0.0, 1.6, n)[:, None, None]
        height = rng.uniform(0.01, 0.06, n)[:, None, None]
        band = rng.integers(0, 2, n)
        cols = np.where(band[:, None] == 0, np.arange(8)[None] < 4, np.arange(8)[None] >= 4)[:, None, :]
        grids = grids + on * cols * height * np.exp(-((ROW_S[None, :, None] - centre) / 0.08) ** 2)
    grids = grids.astype(np.float32)
    bands = np.stack([grids[:, :, :4].mean(axis=2), grids[:, :, 4:].mean(axis=2)], axis=2)
    plane = np.tan(pitch)[:, None, None] * ROW_S[None, :, None]
    rises = np.clip(np.diff(bands - plane, axis=1), 0, None).sum(axis=(1, 2)) / 2
    dz = np.tan(pitch) * 1.375
    net = MG * dz + 7.0 + 40.0 * rises * 10
    ec = np.maximum(net, 0) + 0.5 * rises * 10
    er = 0.3 * np.maximum(-net, 0)
    return {"grids": grids, "pitch": pitch, "roll": roll, "curvature": curvature, "ec": ec, "er": er,
            "speed": np.full(n, 0.2)}


def plane_terrain(size: float = 8.0, slope: float = 0.1, res: float = 0.0625) -> Terrain:
    """A tilted plane z = slope·x as a height map and a 256 pts/m² point cloud (points on the cell centres)."""
    n = int(round(size / res)) + 1
    xs = np.arange(n) * res
    X, Y = np.meshgrid(xs, xs)
    Z = slope * X
    hm = HeightMap(Z, res, (0.0, 0.0))
    cloud = PointCloud(np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1))
    return Terrain(cloud=cloud, heightmap=hm, name="plane")


def synthetic_edges(d: dict[str, np.ndarray], terrain: Terrain, idx: np.ndarray):
    """EdgeBatch of synthetic rows ``idx`` with their synthetic features filled in (poses are placeholders)."""
    idx = np.asarray(idx)
    lat = Lattice()
    prims = np.searchsorted(lat.curvatures, d["curvature"][idx] - 1e-9)
    poses = np.tile([4.0, 4.0, 0.0], (idx.size, 1))
    m = idx.size
    feats = EdgeFeatures(grids=d["grids"][idx], pitch=d["pitch"][idx], roll=d["roll"][idx], residual=np.zeros(m),
                         n_points=np.full(m, 100), traversable=np.ones(m, bool), flags=np.zeros(m, np.int64),
                         reference_z=np.zeros(m), coverage=np.ones(m), max_belly=np.zeros(m), max_step=np.zeros(m))
    return EdgeBatch(poses, prims, terrain, lat, features=feats)
