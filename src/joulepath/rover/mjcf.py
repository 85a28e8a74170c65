"""MuJoCo model (MJCF) of the rover, generated from a `RoverSpec`, optionally on a heightfield terrain.

Kinematic tree (all numbers from the spec; ``a = wheelbase/2``, ``t = track``, ``r = wheel_radius``)::

    world ── terrain (hfield, or a plane when no terrain is given)
    front  (free joint; frame origin = steering pivot, the rover's reference point)
     ├─ front axle box, 2 front wheels at (+a, ±t/2, 0)   (hinge about +y each)
     └─ steer (hinge about −z at the pivot: joint angle = articulation angle φ, > 0 turns left; holds the rocker mass)
         └─ rear (passive roll hinge about +x at the pivot: the rocker keeps all four wheels on the ground)
             └─ rear axle box, 2 rear wheels at (−a, ±t/2, 0)

Wheels are spheres (spheres collide robustly with heightfields; cylinders jitter) with condim 3 (sliding
friction ``spec.contact.sliding_friction``) and stiff contacts (`CONTACT_SOLREF`). Rolling resistance is a
Coulomb friction torque on each wheel joint, ``μ_r · m g / 4`` with ``μ_r = spec.contact.rolling_friction``
(Crr = μ_r / r), see `rolling_resistance_torque`: MuJoCo's own rolling friction (condim 6) was measured to give
heading-dependent flat-ground energies 15–35 % above Crr·m·g on heightfields, and stick-slip chatter with stiff
contacts (docs/sim.md). Torsional friction is not modelled (condim 4 doubled the simulation cost).
Axle boxes collide with the terrain (belly contact on obstacles) but never with the rover itself.

Actuators (all control runs inside MuJoCo at the physics rate):

* wheel PI speed control: ``wp_*`` a ``velocity`` actuator per wheel, τ_P = K_p (ω*_i − ω_i), on each wheel's own
  set-point, and one integral term shared by the four wheels, ``wi``: a ``general`` integrator actuator on the
  fixed tendon ``mean_wheel`` (the mean wheel angle, coefficients 1/4) whose activation integrates the mean
  set-point, F = 4 K_i (∫ mean ω* dt − mean q), i.e. τ_I = K_i ∫(mean ω* − mean ω) dt on every wheel. With
  four independent integrators the over-constrained drive (4 wheel angles, 1 forward degree of freedom) stores
  every kinematic mismatch as a lasting torque fight between wheels (measured: 3–4× the energy after a steering
  change, 2× on cross slopes; docs/sim.md); the shared integral removes the steady-state speed error without
  that. Each wheel joint's ``actuatorfrcrange`` clamps its total to ±``max_wheel_torque``.
* steering: a ``position`` actuator (PD: K_p, K_d) on the articulation angle, clamped to ±``max_steer_torque``.

Control vector layout (`NU` = 6): ``[wp_fl, wp_fr, wp_rl, wp_rr, wi, steer]`` (`CTRL_P`, `CTRL_I`, `CTRL_STEER`);
the wheel order is that of `joulepath.rover.kinematics.wheel_speeds` (front-left, front-right, rear-left,
rear-right); ``wi`` takes the mean of the four wheel set-points.
See `SENSORS` for the sensor layout.
"""

from __future__ import annotations

from dataclasses import dataclass

from joulepath.rover.spec import RoverSpec

WHEELS = ("fl", "fr", "rl", "rr")
"""Wheel names in kinematics order: front-left, front-right, rear-left, rear-right."""

SENSORS = (
    ("omega", 4),  # wheel joint velocities [rad/s]
    ("tau", 4),  # total actuator torque on each wheel joint [N·m] (after the torque clamp)
    ("pivot", 3),  # world position of the steering pivot [m]
    ("front_quat", 4),  # orientation of the front axle frame (w, x, y, z)
    ("rear_quat", 4),  # orientation of the rear axle frame
    ("wheel_pos", 12),  # world positions of the four wheel centres [m]
    ("steer", 1),  # articulation angle φ [rad]
    ("steer_omega", 1),  # articulation rate dφ/dt [rad/s]
    ("steer_tau", 1),  # steering actuator torque on the pivot joint [N·m] (after its clamp)
)
"""Sensor layout: (name, width) in ``sensordata`` order."""

NU = 6
"""Number of controls."""
CTRL_P = slice(0, 4)
"""Controls of the per-wheel proportional speed actuators (set-points ω*_i [rad/s])."""
CTRL_I = 4
"""Control of the shared integral actuator (mean wheel set-point [rad/s])."""
CTRL_STEER = 5
"""Control of the steering actuator (articulation angle [rad])."""

GRAVITY = 9.81
"""Gravitational acceleration [m/s²]."""

# Numerical (not physical) model constants; documented in docs/sim.md.
# Reflected rotor inertia on each wheel joint [kg·m²] (a 1.3e-5 kg·m² rotor × g_r²). Also numerical: MuJoCo's
# implicit integration does not see the joint torque clamp, so a clamped wheel (in the air, stalled) is stable
# only while K_p·Δt / J < 2; 0.05 keeps that at Δt = 2 ms (0.002 oscillated ±25 N·m in the air).
WHEEL_ARMATURE = 0.05
STEER_ARMATURE = 0.01  # [kg·m²]
ROLL_DAMPING = 2.0  # passive rocker damping [N·m·s/rad]
ROLL_RANGE = 0.6  # rocker travel ± [rad]
STEER_RANGE = 1.2  # articulation travel ± [rad]
CONTACT_SOLREF = (0.004, 1.0)  # wheel/terrain contact time constant [s] and damping ratio: stiff contacts keep
# the sphere's penetration small, which suppresses the energy lost at heightfield triangle edges


def rolling_resistance_torque(spec: RoverSpec) -> float:
    """Rolling-resistance torque per wheel [N·m]: ``μ_r · m g / 4`` (Crr · load · r with Crr = μ_r / r).

    Applied as Coulomb friction (``frictionloss``) on each wheel joint, with the static load of a quarter of the
    rover's weight (the axles weigh the same).
    """
    return spec.contact.rolling_friction * spec.mass.total * GRAVITY / 4.0


def sensor_slices() -> dict[str, slice]:
    """Slices of each named sensor block in ``sensordata``."""
    out, start = {}, 0
    for name, width in SENSORS:
        out[name] = slice(start, start + width)
        start += width
    return out


@dataclass(frozen=True)
class HField:
    """Placement of a MuJoCo heightfield (the elevation data are written into the compiled model later).

    Attributes
    ----------
    nrow, ncol : int
        Samples along y (rows) and x (columns).
    size : (4,) float
        MuJoCo ``size``: (x half-extent, y half-extent, elevation range, base thickness) [m].
    pos : (3,) float
        World position of the heightfield geom's centre; its z is the height of normalised elevation 0 [m].
    """

    nrow: int
    ncol: int
    size: tuple[float, float, float, float]
    pos: tuple[float, float, float]


def _f(*values: float) -> str:
    return " ".join(f"{v:.9g}" for v in values)


def rover_mjcf(spec: RoverSpec, hfield: HField | None = None, timestep: float | None = None) -> str:
    """MJCF text of the rover, on ``hfield`` (or on a flat plane at z = 0 when None).

    Parameters
    ----------
    spec : RoverSpec
    hfield : HField or None
        Terrain heightfield placement; the asset is named ``terrain``.
    timestep : float or None
        Physics step [s]; defaults to ``spec.control.timestep``.
    """
    g, m, c, mo, ctl = spec.geometry, spec.mass, spec.contact, spec.motor, spec.control
    if ctl.steer_ki != 0.0:
        raise ValueError("rover spec: [control] steer_ki must be 0 (the steering controller is PD in MuJoCo)")
    dt = ctl.timestep if timestep is None else float(timestep)
    a, t, r = 0.5 * g.wheelbase, g.track, g.wheel_radius
    friction = _f(c.sliding_friction, c.torsional_friction, c.rolling_friction)
    rolling_torque = rolling_resistance_torque(spec)
    # Axle boxes: from the pivot to just short of the axle, inside the wheels, bottom at belly clearance.
    box_hz = 0.5 * (2.0 * (g.body_height + r) - 2.0 * g.belly_clearance)
    box_hz = max(box_hz, 0.01)
    box_hx = 0.5 * (a - r * 0.5)
    box_hy = 0.5 * t - r - 0.01
    box_z = g.belly_clearance - r + box_hz
    box_x = a - box_hx - 0.5 * r
    sol = _f(*CONTACT_SOLREF)
    steer_range = _f(-STEER_RANGE, STEER_RANGE)
    roll_range = _f(-ROLL_RANGE, ROLL_RANGE)

    def wheel(name: str, x: float, y: float) -> str:
        return (
            f'<body name="wheel_{name}" pos="{_f(x, y, 0.0)}">'
            f'<joint name="wheel_{name}" type="hinge" axis="0 1 0" armature="{WHEEL_ARMATURE}" '
            f'frictionloss="{_f(rolling_torque)}" '
            f'actuatorfrcrange="{_f(-mo.max_wheel_torque, mo.max_wheel_torque)}"/>'
            f'<geom name="wheel_{name}" type="sphere" size="{_f(r)}" mass="{_f(m.wheel)}" class="wheel"/>'
            f'<site name="wheel_{name}" pos="0 0 0"/></body>'
        )

    if hfield is None:
        terrain_asset = ""
        terrain_geom = '<geom name="terrain" type="plane" size="0 0 1" class="terrain"/>'
    else:
        terrain_asset = (
            f'<asset><hfield name="terrain" nrow="{hfield.nrow}" ncol="{hfield.ncol}" '
            f'size="{_f(*hfield.size)}"/></asset>'
        )
        terrain_geom = f'<geom name="terrain" type="hfield" hfield="terrain" pos="{_f(*hfield.pos)}" class="terrain"/>'

    wheel_act = []
    for w in WHEELS:
        wheel_act.append(f'<velocity name="wp_{w}" joint="wheel_{w}" kv="{_f(ctl.wheel_kp)}"/>')
    wheel_act.append(
        f'<general name="wi" tendon="mean_wheel" dyntype="integrator" gaintype="fixed" '
        f'gainprm="{_f(4.0 * ctl.wheel_ki)}" biastype="affine" biasprm="{_f(0.0, -4.0 * ctl.wheel_ki, 0.0)}"/>'
    )
    tendon = "".join(f'<joint joint="wheel_{w}" coef="0.25"/>' for w in WHEELS)
    sensors = (
        [f'<jointvel joint="wheel_{w}"/>' for w in WHEELS]
        + [f'<jointactuatorfrc joint="wheel_{w}"/>' for w in WHEELS]
        + ['<framepos objtype="site" objname="pivot"/>',
           '<framequat objtype="site" objname="front_frame"/>',
           '<framequat objtype="site" objname="rear_frame"/>']
        + [f'<framepos objtype="site" objname="wheel_{w}"/>' for w in WHEELS]
        + ['<jointpos joint="steer"/>', '<jointvel joint="steer"/>', '<jointactuatorfrc joint="steer"/>']
    )
    return f"""<mujoco model="{spec.name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{_f(dt)}" integrator="implicitfast" cone="elliptic" gravity="0 0 {-GRAVITY:g}"/>
  <default>
    <default class="wheel"><geom condim="3" friction="{friction}" solref="{sol}" contype="2" conaffinity="1"/></default>
    <default class="body"><geom condim="3" friction="{friction}" contype="2" conaffinity="1"/></default>
    <default class="terrain">
      <geom condim="3" friction="{friction}" solref="{sol}" contype="1" conaffinity="2"/>
    </default>
  </default>
  {terrain_asset}
  <worldbody>
    {terrain_geom}
    <body name="front" pos="{_f(0.0, 0.0, r)}">
      <freejoint name="root"/>
      <site name="pivot" pos="0 0 0"/>
      <site name="front_frame" pos="0 0 0"/>
      <geom name="front_body" type="box" size="{_f(box_hx, box_hy, box_hz)}" pos="{_f(box_x, 0, box_z)}"
            mass="{_f(m.front_axle)}" class="body"/>
      {wheel("fl", a, 0.5 * t)}
      {wheel("fr", a, -0.5 * t)}
      <body name="steer" pos="0 0 0">
        <joint name="steer" type="hinge" axis="0 0 -1" range="{steer_range}" armature="{STEER_ARMATURE}"/>
        <geom name="rocker" type="sphere" size="0.04" pos="{_f(0, 0, box_z)}" mass="{m.rocker:g}"
              contype="0" conaffinity="0"/>
        <body name="rear" pos="0 0 0">
          <joint name="roll" type="hinge" axis="1 0 0" range="{roll_range}" damping="{ROLL_DAMPING:g}"/>
          <site name="rear_frame" pos="0 0 0"/>
          <geom name="rear_body" type="box" size="{_f(box_hx, box_hy, box_hz)}" pos="{_f(-box_x, 0, box_z)}"
                mass="{_f(m.rear_axle)}" class="body"/>
          {wheel("rl", -a, 0.5 * t)}
          {wheel("rr", -a, -0.5 * t)}
        </body>
      </body>
    </body>
  </worldbody>
  <tendon><fixed name="mean_wheel">{tendon}</fixed></tendon>
  <actuator>
    {"".join(wheel_act)}
    <position name="steer" joint="steer" kp="{_f(ctl.steer_kp)}" kv="{_f(ctl.steer_kd)}"
              forcerange="{_f(-mo.max_steer_torque, mo.max_steer_torque)}" ctrlrange="{steer_range}"/>
  </actuator>
  <sensor>
    {"".join(sensors)}
  </sensor>
</mujoco>
"""
