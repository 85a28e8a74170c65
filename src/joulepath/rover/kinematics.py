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


def articulating_wheel_speeds(phi: np.ndarray, phi_rate: np.ndarray, speed: float, spec: RoverSpec) -> np.ndarray:
    """No-skid wheel angular speeds [rad/s] while the articulation angle ``phi`` [rad] changes at ``phi_rate``.

    The pivot moves at ``speed`` [m/s] along its heading. With ``a = wheelbase / 2`` and no lateral slip at either
    axle, the pivot also moves sideways at ``w = −a·φ̇ / (2 cos(φ/2))``; each axle midpoint moves along its axle's
    heading at ``speed·cos(φ/2) ± w·sin(φ/2)`` (front +, rear −) and turns at ``speed·sin(φ/2)/a ± φ̇/2``; each
    wheel adds ∓ yaw rate × half track. With ``phi_rate = 0`` this is `wheel_speeds` of the curvature
    ``sin(φ/2)/a``.

    Returns
    -------
    (n, 4) float
        Order: front-left, front-right, rear-left, rear-right.
    """
    phi = np.atleast_1d(np.asarray(phi, dtype=np.float64))
    rate = np.broadcast_to(np.asarray(phi_rate, dtype=np.float64), phi.shape)
    a = 0.5 * spec.geometry.wheelbase
    half_track = 0.5 * spec.geometry.track
    c, s = np.cos(0.5 * phi), np.sin(0.5 * phi)
    w = -a * rate / (2.0 * c)
    yaw = speed * s / a
    u_f, u_r = speed * c + w * s, speed * c - w * s
    yf, yr = yaw + 0.5 * rate, yaw - 0.5 * rate
    v = np.stack([u_f - yf * half_track, u_f + yf * half_track, u_r - yr * half_track, u_r + yr * half_track], axis=1)
    return v / spec.geometry.wheel_radius
