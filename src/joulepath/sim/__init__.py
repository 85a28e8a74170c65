"""MuJoCo ground truth: rover on a heightfield, per-primitive rollouts, energy meter, faults."""

from joulepath.sim.energy import Energy, meter, motor_power
from joulepath.sim.simulator import DriveResult, PathDriveResult, Protocol, Simulator

__all__ = ["DriveResult", "Energy", "PathDriveResult", "Protocol", "Simulator", "meter", "motor_power"]
