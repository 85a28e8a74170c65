"""`HeightMap`: elevations on a regular grid."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class HeightMap:
    """Elevations on a regular grid.

    Attributes
    ----------
    z : (ny, nx) float64
        Heights [m]; ``z[i, j]`` is the height at the centre of cell (row i, column j), i.e. at
        ``x = origin[0] + j * resolution``, ``y = origin[1] + i * resolution``. No-data cells are NaN.
    resolution : float
        Cell size [m], equal in x and y.
    origin : (2,) float
        (x, y) [m] of the centre of cell (0, 0).
    crs : str or None
        Coordinate reference system (WKT or "EPSG:…") when the map came from a georeferenced file.
    """

    z: np.ndarray
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)
    crs: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        z = np.asarray(self.z, dtype=np.float64)
        if z.ndim != 2 or z.shape[0] < 2 or z.shape[1] < 2:
            raise ValueError(f"height map must be a 2-D array of at least 2×2 cells, got shape {z.shape}")
        if not (self.resolution > 0 and np.isfinite(self.resolution)):
            raise ValueError(f"resolution must be positive, got {self.resolution}")
        object.__setattr__(self, "z", z)
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))

    @property
    def shape(self) -> tuple[int, int]:
        return self.z.shape  # type: ignore[return-value]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) [m] of the cell centres."""
        ny, nx = self.z.shape
        x0, y0 = self.origin
        return (x0, y0, x0 + (nx - 1) * self.resolution, y0 + (ny - 1) * self.resolution)
