"""`PointCloud`: unordered terrain points."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class PointCloud:
    """Unordered terrain points.

    Attributes
    ----------
    points : (n, 3) float64
        x, y, z [m].
    crs : str or None
        Coordinate reference system when read from a georeferenced file.
    """

    points: np.ndarray
    crs: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        p = np.asarray(self.points, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"point cloud must have shape (n, 3), got {p.shape}")
        object.__setattr__(self, "points", p)

    def __len__(self) -> int:
        return self.points.shape[0]
