"""State discretisation for the planner's closed set and the edge-cost cache."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StateGrid:
    """Maps continuous poses to integer cells: ``cell`` [m] in x and y, ``heading_bins`` bins of yaw.

    Defaults: 0.25 m cells (a quarter of a wheelbase-plus-wheel, finer than the 1.375 m primitives so distinct
    lattice states do not collide) and 32 heading bins (11.25°, finer than the 9 primitives' 4.5°–90°
    heading changes mod the bins' aliasing).
    """

    cell: float = 0.25
    heading_bins: int = 32

    def key(self, poses: np.ndarray) -> np.ndarray:
        """(n, 3) int64 keys (ix, iy, iyaw) of poses (n, 3)."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        ix = np.floor(poses[:, 0] / self.cell + 0.5).astype(np.int64)
        iy = np.floor(poses[:, 1] / self.cell + 0.5).astype(np.int64)
        width = 2.0 * np.pi / self.heading_bins
        iyaw = np.mod(np.floor(poses[:, 2] / width + 0.5), self.heading_bins).astype(np.int64)
        return np.stack([ix, iy, iyaw], axis=1)

    def center(self, keys: np.ndarray) -> np.ndarray:
        """(n, 3) float canonical poses (cell centre x, y [m]; bin centre yaw in (-π, π]) of keys (n, 3) int.

        ``key(center(k)) == k`` for every key; the planner's lattice mode snaps successor poses to these.
        """
        keys = np.asarray(keys, dtype=np.int64).reshape(-1, 3)
        width = 2.0 * np.pi / self.heading_bins
        yaw = np.mod(keys[:, 2], self.heading_bins) * width
        yaw = np.where(yaw > np.pi, yaw - 2.0 * np.pi, yaw)
        return np.stack([keys[:, 0] * self.cell, keys[:, 1] * self.cell, yaw], axis=1)
