"""`RoverSpec`: the single source of every number describing the rover."""

from __future__ import annotations

import hashlib
import json
import tomllib
from dataclasses import asdict, dataclass, fields
from functools import cache
from importlib import resources
from pathlib import Path


@dataclass(frozen=True)
class Geometry:
    wheelbase: float
    track: float
    wheel_radius: float
    belly_clearance: float
    body_height: float


@dataclass(frozen=True)
class Mass:
    front_axle: float
    rear_axle: float
    rocker: float
    wheel: float

    @property
    def total(self) -> float:
        """Total mass [kg] (two axle bodies, rocker, four wheels)."""
        return self.front_axle + self.rear_axle + self.rocker + 4 * self.wheel


@dataclass(frozen=True)
class Contact:
    sliding_friction: float
    rolling_friction: float
    torsional_friction: float


@dataclass(frozen=True)
class Motor:
    efficiency_forward: float
    efficiency_reverse: float
    armature_resistance: float
    torque_constant: float
    gear_ratio: float
    max_wheel_torque: float
    max_steer_torque: float


@dataclass(frozen=True)
class SteeringMotor:
    """DC motor of the steering pivot, metered with the wheels' model (paper eq. 3); see ``rover/marcel.toml``."""

    efficiency_forward: float
    efficiency_reverse: float
    armature_resistance: float
    torque_constant: float
    gear_ratio: float


@dataclass(frozen=True)
class Control:
    speed: float
    wheel_kp: float
    wheel_ki: float
    steer_kp: float
    steer_kd: float
    steer_ki: float
    timestep: float


@dataclass(frozen=True)
class Limits:
    max_pitch: float
    max_roll: float
    max_residual: float


UNHASHED = ("steering_motor",)
"""Spec sections `RoverSpec.hash` leaves out: they change no wheel energy (the only thing models are trained on)."""


@dataclass(frozen=True)
class RoverSpec:
    """Frozen description of a rover, loaded from TOML (see ``rover/marcel.toml``)."""

    name: str
    geometry: Geometry
    mass: Mass
    contact: Contact
    motor: Motor
    control: Control
    limits: Limits
    steering_motor: SteeringMotor

    @classmethod
    def from_toml(cls, path: str | Path) -> RoverSpec:
        with open(path, "rb") as f:
            return cls.from_dict(tomllib.load(f))

    @classmethod
    def from_dict(cls, data: dict) -> RoverSpec:
        parts = {f.name: f.type for f in fields(cls)}
        kwargs: dict = {"name": str(data["name"])}
        sections = {"geometry": Geometry, "mass": Mass, "contact": Contact, "motor": Motor,
                    "control": Control, "limits": Limits, "steering_motor": SteeringMotor}
        for key, typ in sections.items():
            section = data.get(key)
            if section is None:
                raise ValueError(f"rover spec is missing section [{key}]")
            names = {f.name for f in fields(typ)}
            missing = names - set(section)
            unknown = set(section) - names
            if missing or unknown:
                raise ValueError(f"rover spec section [{key}]: missing {sorted(missing)}, unknown {sorted(unknown)}")
            kwargs[key] = typ(**{k: float(v) for k, v in section.items()})
        assert set(kwargs) == set(parts)
        return cls(**kwargs)

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def hash(self) -> str:
        """Stable short hash of what the wheel-energy models depend on (checkpoints and datasets record it).

        It covers every section except `UNHASHED` (``steering_motor``): the collected wheel energies (and so the
        trained models) do not depend on how the steering motor is metered, which `Simulator.drive_path` reports
        separately and adds to the driven total. Any change to geometry, masses, contact, the wheel motors,
        control or limits changes the hash.
        """
        d = {k: v for k, v in self.to_dict().items() if k not in UNHASHED}
        blob = json.dumps(d, sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


@cache
def default_spec() -> RoverSpec:
    """The MARCEL-like rover shipped with joulepath (parsed once; `RoverSpec` is frozen)."""
    with resources.files("joulepath.rover").joinpath("marcel.toml").open("rb") as f:
        return RoverSpec.from_dict(tomllib.load(f))
