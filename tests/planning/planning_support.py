"""Simple energy models, safety checks and terrains for planner tests (no features or trained models needed).

A plain module with a name unique in the test tree (pytest's default import mode puts each test folder on
``sys.path``), so ``from planning_support import …`` can never pick up another folder's conftest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from joulepath.features.edges import EdgeBatch
from joulepath.models.base import EnergyPrediction
from joulepath.planning.terrain_query import height_at
from joulepath.terrain import HeightMap, PointCloud, Terrain

G = 9.81
MASS = 25.0
ETA_F, ETA_R = 0.83, 3.33


@dataclass
class ConstantModel:
    """Net energy = ``per_metre`` × arc length [J]; negative ``per_metre`` is reported as recovery."""

    per_metre: float = 10.0
    name: str = "constant"
    calls: int = 0

    def predict(self, edges: EdgeBatch) -> EnergyPrediction:
        self.calls += 1
        e = np.full(len(edges), self.per_metre * edges.lattice.length)
        return EnergyPrediction(np.maximum(e, 0.0), np.maximum(-e, 0.0))


@dataclass
class SlopeModel:
    """Analytic steady-state energy on the height map: W = m·g·(Δz + crr·L); E_c = W⁺/η_f, E_r = W⁻/η_r.

    Δz is the pivot's height change from the start to the end of the arc. Any closed loop has ΣΔz = 0, hence
    Σnet ≥ ΣW/η_r = m·g·crr·ΣL/η_r > 0: no negative cycles, but single downhill edges are negative when the
    grade exceeds crr.
    """

    heightmap: HeightMap
    crr: float = 0.02
    name: str = "slope"

    def predict(self, edges: EdgeBatch) -> EnergyPrediction:
        end = edges.lattice.end_poses(edges.poses, edges.primitives)
        hm = self.heightmap
        dz = height_at(hm, end[:, 0], end[:, 1]) - height_at(hm, edges.poses[:, 0], edges.poses[:, 1])
        w = MASS * G * (dz + self.crr * edges.lattice.length)
        return EnergyPrediction(np.maximum(w, 0.0) / ETA_F, np.maximum(-w, 0.0) / ETA_R)


@dataclass
class StepCheck:
    """Safety check from the height map: unsafe when consecutive samples along the swath differ by > max_step."""

    heightmap: HeightMap
    max_step: float = 0.1

    def __call__(self, edges: EdgeBatch) -> np.ndarray:
        s = np.linspace(-0.3125, edges.lattice.length + 0.3125, 33)
        c = edges.lattice.sample(edges.poses, edges.primitives, s)  # (n, 33, 3)
        ok = np.ones(len(edges), dtype=bool)
        for off in (-0.25, 0.0, 0.25):
            x = c[..., 0] - off * np.sin(c[..., 2])
            y = c[..., 1] + off * np.cos(c[..., 2])
            z = height_at(self.heightmap, x, y)
            ok &= np.all(np.abs(np.diff(z, axis=1)) <= self.max_step, axis=1)
        return ok


def grid_map(size: float = 12.0, res: float = 0.125, fn=None, origin=(0.0, 0.0)) -> HeightMap:
    n = int(round(size / res)) + 1
    x = origin[0] + np.arange(n) * res
    y = origin[1] + np.arange(n) * res
    xx, yy = np.meshgrid(x, y)
    z = np.zeros_like(xx) if fn is None else fn(xx, yy)
    return HeightMap(z, res, origin)


def make_terrain(hm: HeightMap, name: str = "test") -> Terrain:
    ny, nx = hm.z.shape
    xx, yy = np.meshgrid(hm.origin[0] + np.arange(nx) * hm.resolution, hm.origin[1] + np.arange(ny) * hm.resolution)
    pts = np.stack([xx.ravel(), yy.ravel(), hm.z.ravel()], axis=1)
    return Terrain(PointCloud(pts), hm, name)


def smooth_random_map(seed: int, size: float = 12.0, res: float = 0.125, amp: float = 0.4) -> HeightMap:
    """Sum of 6 random Gaussian bumps and dips (seeded), amplitudes up to ``amp`` m, widths 1.5–3 m."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0, size, (6, 2))
    heights = rng.uniform(-amp, amp, 6)
    widths = rng.uniform(1.5, 3.0, 6)

    def fn(xx, yy):
        z = np.zeros_like(xx)
        for (cx, cy), h, w in zip(centres, heights, widths, strict=True):
            z += h * np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * w**2))
        return z

    return grid_map(size, res, fn)


LEGACY = {"mode": "hybrid", "weight": 1.0, "clamp": False}
"""Planner options of the tests written before the bound-heuristic default: hybrid mode, plain A*, raw costs."""
