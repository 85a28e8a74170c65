"""Swath extraction, the geometric safety check and the 32 × 8 wheel-trace grids of lattice edges."""

from joulepath.features.edges import EdgeBatch
from joulepath.features.grid import EdgeFeatures, edge_features
from joulepath.features.raster import raster_features

__all__ = ["EdgeBatch", "EdgeFeatures", "edge_features", "raster_features"]
