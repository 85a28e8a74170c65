"""A physics lower bound on an edge's net driving energy, one function shared by planning and the models' checks.

The four wheel motors do the mechanical work W = m·g·Δz + D over an edge, with Δz the rise of the rover's mass
and D ≥ 0 the dissipation (rolling resistance, slip, wheel fights). Paper eq. (3) charges ω·τ/η_motor for
positive and ω·τ/η_reverse (η_reverse = 3.33, i.e. a regeneration efficiency η_regen = 1/3.33 = 0.30) for
negative wheel power, plus copper losses ≥ 0. Because f(w) = max(w/η_motor, η_regen·w) is convex with f(0) = 0
it is subadditive, so the metered net energy of all wheels over all steps is ≥ f(W):

    net ≥ (m·g·Δz + D)/η_motor   where m·g·Δz + D ≥ 0,   else   net ≥ η_regen·(m·g·Δz + D).

D is floored by the rolling resistance the simulator applies (Coulomb torque ``rolling_friction``·m·g/4 per
wheel, so D ≥ (rolling_friction / wheel_radius)·m·g·length), and Δz is taken as the rise of the mean ground
height under the four wheels between the edge's nominal start and end poses (`wheel_height`). That Δz is not
the rise of the simulated body (the rover settles, drifts off the nominal arc and its suspension moves), so the
bound subtracts a slack ``slack_j`` validated against simulated edges (`benchmarks/bounds.py`, docs/planning.md).

The simulated rover also climbs less than the nominal poses' rise (it drifts down-slope off the arc), so a
rise Δz > 0 counts as r·Δz with a validated ``rise_factor`` r < 1.

Johnson's reweighting: with the potential φ(pose) = a·m·g·z̄(pose) (z̄ = `wheel_height`) and any
a ∈ [max(η_regen, slack/D), r/η_motor], every edge whose cost is ≥ the bound has a reduced cost
c + φ(u) − φ(v) ≥ a·D − slack ≥ 0 (`EnergyBound.reduced_floor`), the minimum being reached where
m·g·Δz = −D.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from joulepath.rover.spec import RoverSpec, default_spec
from joulepath.terrain.heightmap import HeightMap

GRAVITY = 9.81
"""Gravitational acceleration [m/s²] (the simulator's MuJoCo default)."""

BOUND_SLACK_J = 3.0
"""Validated slack [J] per edge subtracted from the physics floor (see `benchmarks/bounds.py`)."""

BOUND_RISE_FACTOR = 0.85
"""Share of a nominal *rise* the bound counts (validated, `benchmarks/bounds.py`): the simulated rover drifts
off the nominal arc (down-slope on turns across a ramp), so it climbs less than the terrain under the nominal
poses rises; descents are counted in full (a smaller real descent only recovers less)."""


@dataclass(frozen=True)
class EnergyBound:
    """Lower bound on one edge's net energy [J] from its rise and length (see the module docstring).

    Attributes
    ----------
    weight : float
        m·g [N], the rover's total weight.
    eta_motor : float
        Motoring efficiency (0.83).
    eta_regen : float
        Regeneration efficiency 1/η_reverse (1/3.33 ≈ 0.30).
    rolling : float
        Rolling-resistance coefficient Crr = rolling_friction / wheel_radius (dimensionless).
    slack_j : float
        Slack [J] subtracted from the floor of every edge.
    rise_factor : float
        r ∈ (0, 1]: a rise Δz > 0 counts as r·Δz.
    """

    weight: float
    eta_motor: float
    eta_regen: float
    rolling: float
    slack_j: float = BOUND_SLACK_J
    rise_factor: float = BOUND_RISE_FACTOR

    @classmethod
    def from_spec(
        cls, spec: RoverSpec | None = None, slack_j: float = BOUND_SLACK_J, rise_factor: float = BOUND_RISE_FACTOR
    ) -> EnergyBound:
        """The bound for ``spec`` (default: the shipped rover)."""
        spec = spec or default_spec()
        m = spec.mass
        return cls(
            weight=float(m.total) * GRAVITY,
            eta_motor=float(spec.motor.efficiency_forward),
            eta_regen=1.0 / float(spec.motor.efficiency_reverse),
            rolling=float(spec.contact.rolling_friction) / float(spec.geometry.wheel_radius),
            slack_j=float(slack_j),
            rise_factor=float(rise_factor),
        )

    def dissipation(self, length: np.ndarray | float) -> np.ndarray:
        """Dissipation floor D [J] over path ``length`` [m]: Crr·m·g·length."""
        return self.rolling * self.weight * np.asarray(length, dtype=np.float64)

    def net(self, rise: np.ndarray, length: np.ndarray | float) -> np.ndarray:
        """Lower bound [J] on net energy E_c − E_r of edges with mass ``rise`` [m] and ``length`` [m] (broadcast)."""
        rise = np.asarray(rise, dtype=np.float64)
        w = self.weight * np.where(rise > 0.0, self.rise_factor * rise, rise) + self.dissipation(length)
        return np.where(w >= 0.0, w / self.eta_motor, self.eta_regen * w) - self.slack_j

    @property
    def max_potential_factor(self) -> float:
        """Largest admissible factor a of the potential a·m·g·z: r/η_motor (r = ``rise_factor``)."""
        return self.rise_factor / self.eta_motor

    def reduced_floor(self, length: float, a: float | None = None) -> float:
        """Least reduced cost [J] of an edge of ``length`` [m] under potential a·m·g·z: a·D − slack.

        Valid for a ∈ [η_regen, r/η_motor] (default: the largest, `max_potential_factor`); a negative value
        means that potential does not make every bounded edge non-negative.
        """
        a = self.max_potential_factor if a is None else float(a)
        if not self.eta_regen - 1e-12 <= a <= self.max_potential_factor + 1e-12:
            raise ValueError(f"potential factor {a} outside [{self.eta_regen:.3f}, {self.max_potential_factor:.3f}]")
        return a * float(self.dissipation(length)) - self.slack_j


def wheel_height(heightmap: HeightMap, poses: np.ndarray, spec: RoverSpec | None = None) -> np.ndarray:
    """(n,) mean ground height [m] under the four nominal wheel contacts of pivot poses (n, 3) (NaN off the map).

    Wheels sit ± wheelbase/2 along the heading and ± track/2 across it from the pivot.
    """
    spec = spec or default_spec()
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    half_wb, half_tr = 0.5 * spec.geometry.wheelbase, 0.5 * spec.geometry.track
    c, s = np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])
    along = np.array([[half_wb, half_wb, -half_wb, -half_wb]])
    across = np.array([[half_tr, -half_tr, half_tr, -half_tr]])
    x = poses[:, 0:1] + c * along - s * across
    y = poses[:, 1:2] + s * along + c * across
    return np.mean(heightmap.height(x, y), axis=1)


def net_energy_lower_bound(
    heightmap: HeightMap,
    start_poses: np.ndarray,
    end_poses: np.ndarray,
    length: float,
    spec: RoverSpec | None = None,
    slack_j: float = BOUND_SLACK_J,
    rise_factor: float = BOUND_RISE_FACTOR,
) -> np.ndarray:
    """(n,) lower bound [J] on the net energy of edges from ``start_poses`` (n, 3) to ``end_poses`` (n, 3).

    The one bound function: the rise is the change of `wheel_height` between the nominal poses, the length the
    arc length [m]; see the module docstring for the physics and the slack.
    """
    spec = spec or default_spec()
    rise = wheel_height(heightmap, end_poses, spec) - wheel_height(heightmap, start_poses, spec)
    return EnergyBound.from_spec(spec, slack_j, rise_factor).net(rise, length)
