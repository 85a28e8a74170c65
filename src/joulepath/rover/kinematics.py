"""Kinematics of the centre-articulated rover: steering angle and no-skid wheel speeds for a curvature.

The reference point is the steering pivot, midway between the axles, each axle at ``a = wheelbase / 2``
from it. With articulation angle ``φ`` both axle midpoints run on a circle of radius ``a / tan(φ/2)`` and the
pivot on one of radius ``a / sin(φ/2)``, so the pivot's curvature is ``κ = sin(φ/2) / a``.
"""

from __future__ import annotations

import numpy as np

from joulepath.rover.spec import RoverSpec


def articulation_angle(curvature: np.ndarray, spec: RoverSpec) -> np.ndarray:
    """Steering angle φ [rad] (positive turns left) that makes the pivot follow ``curvature`` [1/m]."""
    a = 0.5 * spec.geometry.wheelbase
    return 2.0 * np.arcsin(np.clip(np.asarray(curvature, dtype=np.float64) * a, -1.0, 1.0))


def wheel_speeds(curvature: np.ndarray, speed: float, spec: RoverSpec) -> np.ndarray:
    """No-skid wheel angular speeds [rad/s] for the pivot moving at ``speed`` [m/s] on arcs of ``curvature``.

    Returns
    -------
    (n, 4) float
        Order: front-left, front-right, rear-left, rear-right.
    """
    k = np.atleast_1d(np.asarray(curvature, dtype=np.float64))
    half_track = 0.5 * spec.geometry.track
    phi = articulation_angle(k, spec)
    # Axle-midpoint speed relative to pivot speed: R_axle / R_pivot = cos(φ/2).
    axle = speed * np.cos(0.5 * phi)
    # Each wheel's lateral offset changes its radius by ∓ half_track; yaw rate of each axle = speed · κ.
    yaw_rate = speed * k
    left = axle - yaw_rate * half_track
    right = axle + yaw_rate * half_track
    v = np.stack([left, right, left, right], axis=1)
    return v / spec.geometry.wheel_radius
