"""Rover description (`RoverSpec`) and its MuJoCo model builder."""

from joulepath.rover.spec import RoverSpec, default_spec

__all__ = ["RoverSpec", "default_spec"]
