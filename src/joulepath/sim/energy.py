"""DC-motor energy meter (paper eq. 3), a pure function of sampled wheel speeds and torques.

Per wheel motor, with ``ω`` the wheel joint's angular speed [rad/s] and ``τ`` the wheel-side actuator torque
[N·m] sampled every ``dt``::

    P = ω·τ/η + (τ / (K_T·g_r·η))² · R_a,   η = η_forward if ω·τ ≥ 0 else η_reverse

``E_c`` is the sum of the positive ``P·dt``, ``E_r`` the magnitude of the sum of the negative ones, over all
wheel motors and samples. The steering motor is metered with the same model and its own constants
(``spec.steering_motor``, ``motor=`` argument); `Simulator.drive_path` reports it separately.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from joulepath.rover.spec import Motor, RoverSpec, SteeringMotor


class Energy(NamedTuple):
    """Energies [J]: ``consumed`` ≥ 0 and ``recovered`` ≥ 0 (magnitude), each of the batch shape."""

    consumed: np.ndarray
    recovered: np.ndarray

    @property
    def net(self) -> np.ndarray:
        return self.consumed - self.recovered


def motor_power(omega: np.ndarray, tau: np.ndarray, spec: RoverSpec,
                motor: Motor | SteeringMotor | None = None) -> np.ndarray:
    """Electrical power [W] of each motor sample (paper eq. 3).

    Parameters
    ----------
    omega : (...) float
        Joint (wheel or pivot) angular speed [rad/s].
    tau : (...) float
        Joint-side actuator torque [N·m], same shape as ``omega``.
    motor : Motor or SteeringMotor, optional
        Motor constants; default ``spec.motor`` (the wheel motors).

    Returns
    -------
    (...) float
        Power drawn (> 0) or fed back (< 0) [W].
    """
    m = spec.motor if motor is None else motor
    omega = np.asarray(omega, dtype=np.float64)
    tau = np.asarray(tau, dtype=np.float64)
    mech = omega * tau
    eta = np.where(mech >= 0.0, m.efficiency_forward, m.efficiency_reverse)
    current = tau / (m.torque_constant * m.gear_ratio * eta)
    return mech / eta + current**2 * m.armature_resistance


def meter(omega: np.ndarray, tau: np.ndarray, dt: float, spec: RoverSpec) -> Energy:
    """Consumed and recovered energy over a trace.

    Parameters
    ----------
    omega, tau : (..., steps, wheels) float
        Wheel speeds [rad/s] and torques [N·m] sampled every ``dt`` [s].
    dt : float
        Sampling interval [s].

    Returns
    -------
    Energy
        ``consumed`` and ``recovered`` [J] of shape ``(...)`` (summed over steps and wheels).
    """
    energy = motor_power(omega, tau, spec) * float(dt)
    consumed = np.where(energy > 0.0, energy, 0.0).sum(axis=(-2, -1))
    recovered = -np.where(energy < 0.0, energy, 0.0).sum(axis=(-2, -1))
    return Energy(consumed, recovered)
