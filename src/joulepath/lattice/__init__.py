"""Motion primitives (constant-curvature arcs), pose sampling along them, state discretisation."""

from joulepath.lattice.discretisation import StateGrid
from joulepath.lattice.primitives import (
    ARC_LENGTH,
    MAX_CURVATURE,
    N_PRIMITIVES,
    Lattice,
    arc_poses,
    wrap_angle,
)

__all__ = ["ARC_LENGTH", "MAX_CURVATURE", "N_PRIMITIVES", "Lattice", "StateGrid", "arc_poses", "wrap_angle"]
