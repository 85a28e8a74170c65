"""Arc motion primitives of the state lattice and pose sampling along them.

Poses are ``(x, y, yaw)`` of the rover's reference point (the steering pivot, midway between the axles), with
``yaw`` measured counter-clockwise from +x [rad]. Positive curvature turns left.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from joulepath.terrain.arcs import arc_poses

ARC_LENGTH = 1.375
"""Length of every primitive [m] (paper section III-C)."""
MAX_CURVATURE = 1.14
"""Largest curvature magnitude [1/m]."""
N_PRIMITIVES = 9


@dataclass(frozen=True)
class Lattice:
    """The set of arc primitives: ``n`` arcs of ``length`` with curvatures evenly spaced in ±``max_curvature``."""

    length: float = ARC_LENGTH
    max_curvature: float = MAX_CURVATURE
    n: int = N_PRIMITIVES

    @property
    def curvatures(self) -> np.ndarray:
        """(n,) float: curvature of each primitive id [1/m], from most right (negative) to most left."""
        return np.linspace(-self.max_curvature, self.max_curvature, self.n)

    def curvature(self, primitives: np.ndarray) -> np.ndarray:
        """(m,) float curvature [1/m] of primitive ids ``primitives`` (m,) int."""
        return self.curvatures[np.asarray(primitives, dtype=np.int64)]

    def end_poses(self, poses: np.ndarray, primitives: np.ndarray) -> np.ndarray:
        """(m, 3) end poses of primitives ``primitives`` (m,) driven from ``poses`` (m, 3). Yaw wrapped to (-π, π]."""
        end = arc_poses(poses, self.curvature(primitives), np.array([self.length]))[:, 0, :]
        end[:, 2] = wrap_angle(end[:, 2])
        return end

    def sample(self, poses: np.ndarray, primitives: np.ndarray, s: np.ndarray) -> np.ndarray:
        """(m, k, 3) poses at arc lengths ``s`` (k,) [m] along each primitive (s may extend past [0, length])."""
        return arc_poses(poses, self.curvature(primitives), s)

    def successors(self, pose: np.ndarray) -> np.ndarray:
        """(n, 3) end poses of all primitives from one pose (3,)."""
        starts = np.repeat(np.asarray(pose, dtype=np.float64).reshape(1, 3), self.n, axis=0)
        return self.end_poses(starts, np.arange(self.n))


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles [rad] to (-π, π]."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=np.float64), 2.0 * np.pi)
