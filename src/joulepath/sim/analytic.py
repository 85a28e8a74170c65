"""Analytic steady-state driving energy on a planar ramp: the reference the simulator is validated against.

A rover driving straight at constant surface speed ``v`` on a plane whose inclination along the path is ``pitch``
(> 0 uphill) needs, at each of its four wheels, the torque

    τ = m g sin(pitch) · r / 4 + τ_rr

(gravity along the path shared equally, plus the rolling-resistance torque `rolling_resistance_torque`). Each
motor then draws ``P = ω τ / η + (τ / (K_T g_r η))² R_a`` with ``ω = v / r`` (paper eq. 3), over the time it takes
to cover the horizontal length ``L``: ``T = L / (v cos(pitch))``. The cross slope (roll) enters only through the
pitch of the path; the model ignores load transfer between wheels, inertia and contact losses.
"""

from __future__ import annotations

import numpy as np

from joulepath.rover.mjcf import GRAVITY, rolling_resistance_torque
from joulepath.rover.spec import RoverSpec
from joulepath.sim.energy import Energy, motor_power
from joulepath.terrain.heightmap import HeightMap


def ramp_energy(pitch: np.ndarray, spec: RoverSpec, length: float, speed: float | None = None) -> Energy:
    """Steady-state E_c and E_r [J] of a straight drive over horizontal ``length`` [m] at path pitch ``pitch`` (n,).

    Parameters
    ----------
    pitch : (n,) float
        Inclination of the path [rad], > 0 uphill.
    spec : RoverSpec
    length : float
        Horizontal length of the drive [m].
    speed : float, optional
        Surface speed [m/s]; defaults to ``spec.control.speed``.
    """
    v = spec.control.speed if speed is None else float(speed)
    r = spec.geometry.wheel_radius
    pitch = np.asarray(pitch, dtype=np.float64)
    tau = spec.mass.total * GRAVITY * np.sin(pitch) * r / 4.0 + rolling_resistance_torque(spec)
    p = 4.0 * motor_power(np.full_like(tau, v / r), tau, spec)
    e = p * length / (v * np.cos(pitch))
    return Energy(np.where(e > 0, e, 0.0), np.where(e < 0, -e, 0.0))


def plane_heightmap_z(pitch: float, roll: float, heading: float, shape: tuple[int, int], resolution: float,
                      origin: tuple[float, float], centre: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """(ny, nx) heights [m] of a plane rising at ``pitch`` along ``heading`` and with the left side ``roll`` higher.

    The plane passes through height 0 at ``centre``. A rover at heading ``heading`` sees path pitch ``pitch`` and
    roll ``roll`` (both [rad]).
    """
    ny, nx = shape
    x = origin[0] + resolution * np.arange(nx) - centre[0]
    y = origin[1] + resolution * np.arange(ny) - centre[1]
    X, Y = np.meshgrid(x, y)
    along = X * np.cos(heading) + Y * np.sin(heading)
    left = -X * np.sin(heading) + Y * np.cos(heading)
    return np.tan(pitch) * along + np.tan(roll) * left


def plane_heightmap(pitch: float, roll: float = 0.0, heading: float = 0.0, half: float = 3.0,
                    resolution: float = 0.0625) -> HeightMap:
    """A square planar `HeightMap` of side ``2·half`` [m] centred on the origin (height 0 there).

    A rover at ``heading`` sees path pitch ``pitch`` and roll ``roll`` [rad] (see `plane_heightmap_z`).
    """
    n = int(round(2.0 * half / resolution)) + 1
    origin = (-half, -half)
    return HeightMap(plane_heightmap_z(pitch, roll, heading, (n, n), resolution, origin), resolution, origin)
