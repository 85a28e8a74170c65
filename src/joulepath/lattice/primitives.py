"""Arc motion primitives of the state lattice and pose sampling along them.

Poses are ``(x, y, yaw)`` of the rover's reference point (the steering pivot, midway between the axles), with
``yaw`` measured counter-clockwise from +x [rad]. Positive curvature turns left.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ARC_LENGTH = 1.375
"""Length of every primitive [m] (paper section III-C)."""
MAX_CURVATURE = 1.14
"""Largest curvature magnitude [1/m]."""
N_PRIMITIVES = 9


def arc_poses(poses: np.ndarray, curvatures: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Poses reached after driving arc length ``s`` along constant-curvature arcs.

    Parameters
    ----------
    poses : (n, 3) float
        Start poses (x [m], y [m], yaw [rad]).
    curvatures : (n,) float
        Signed curvature of each arc [1/m].
    s : (m,) or (n, m) float
        Arc lengths [m]; negative values extend the arc backwards.

    Returns
    -------
    (n, m, 3) float
        Poses along each arc.
    """
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    k = np.asarray(curvatures, dtype=np.float64).reshape(-1, 1)
    s = np.asarray(s, dtype=np.float64)
    s = np.broadcast_to(s, (poses.shape[0], s.shape[-1]))
    x0, y0, th0 = poses[:, 0:1], poses[:, 1:2], poses[:, 2:3]
    dth = k * s
    # sin(ks)/k and (1-cos(ks))/k, with their straight-line limits where k → 0.
    small = np.abs(k) < 1e-9
    safe_k = np.where(small, 1.0, k)
    a = np.where(small, s, np.sin(dth) / safe_k)
    b = np.where(small, 0.5 * k * s**2, (1.0 - np.cos(dth)) / safe_k)
    c, sn = np.cos(th0), np.sin(th0)
    x = x0 + a * c - b * sn
    y = y0 + a * sn + b * c
    yaw = th0 + dth
    return np.stack([x, y, yaw], axis=-1)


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
