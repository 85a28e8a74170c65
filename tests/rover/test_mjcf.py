"""The MJCF builder reproduces the spec's numbers in the compiled MuJoCo model."""

import mujoco
import numpy as np
import pytest

from joulepath.rover import default_spec
from joulepath.rover.mjcf import SENSORS, WHEELS, rolling_resistance_torque, rover_mjcf

SPEC = default_spec()


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_string(rover_mjcf(SPEC))


def _id(m, obj, name):
    return mujoco.mj_name2id(m, obj, name)


def test_mass_and_geometry(model):
    assert model.body_mass.sum() == pytest.approx(SPEC.mass.total)
    assert SPEC.mass.total == pytest.approx(25.0)
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    pos = np.array([d.site_xpos[_id(model, mujoco.mjtObj.mjOBJ_SITE, f"wheel_{w}")] for w in WHEELS])
    g = SPEC.geometry
    assert pos[0, 0] - pos[2, 0] == pytest.approx(g.wheelbase)  # front-left to rear-left
    assert pos[0, 1] - pos[1, 1] == pytest.approx(g.track)
    for w in WHEELS:
        gid = _id(model, mujoco.mjtObj.mjOBJ_GEOM, f"wheel_{w}")
        assert model.geom_type[gid] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert model.geom_size[gid, 0] == pytest.approx(g.wheel_radius)
        assert model.geom_friction[gid, 0] == pytest.approx(SPEC.contact.sliding_friction)


def test_joints_and_actuators(model):
    assert model.nu == 6 and model.na == 1
    for w in WHEELS:
        j = _id(model, mujoco.mjtObj.mjOBJ_JOINT, f"wheel_{w}")
        assert model.jnt_actfrcrange[j].tolist() == [-SPEC.motor.max_wheel_torque, SPEC.motor.max_wheel_torque]
        # Rolling resistance: Crr·(m g / 4)·r with Crr = rolling_friction / r → 0.002·25·9.81/4 = 0.1226 N·m.
        assert model.dof_frictionloss[model.jnt_dofadr[j]] == pytest.approx(0.002 * 25 * 9.81 / 4)
        assert rolling_resistance_torque(SPEC) == pytest.approx(0.12263, rel=1e-4)
    steer = _id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "steer")
    assert model.actuator_forcerange[steer].tolist() == [-SPEC.motor.max_steer_torque, SPEC.motor.max_steer_torque]
    assert model.nsensordata == sum(w for _, w in SENSORS)
    assert model.opt.timestep == SPEC.control.timestep


@pytest.mark.parametrize("timestep", ["0.001", "0.002"])
def test_pi_controller_holds_speed_in_the_air(model, timestep):
    # The rover's front body fixed 5 m above the plane (no free joint): each wheel should reach its set-point.
    xml = rover_mjcf(SPEC).replace('<freejoint name="root"/>', "").replace('name="front" pos="0 0 0.1"',
                                                                         'name="front" pos="0 0 5"')
    xml = xml.replace('timestep="0.001"', f'timestep="{timestep}"')
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    d.ctrl[:4] = [1.0, 2.0, 3.0, -1.0]
    d.ctrl[4] = np.mean(d.ctrl[:4])
    d.ctrl[5] = 0.3
    for _ in range(6000):
        mujoco.mj_step(m, d)
    wheel_dofs = [m.jnt_dofadr[_id(m, mujoco.mjtObj.mjOBJ_JOINT, f"wheel_{w}")] for w in WHEELS]
    before = d.qvel[wheel_dofs].copy()
    mujoco.mj_step(m, d)
    # Steady, not a step-to-step oscillation of a clamped loop.
    np.testing.assert_allclose(d.qvel[wheel_dofs], before, atol=1e-3)
    vel = [d.qvel[m.jnt_dofadr[_id(m, mujoco.mjtObj.mjOBJ_JOINT, f"wheel_{w}")]] for w in WHEELS]
    # In the air the wheels carry only the rolling-resistance friction (0.12 N·m): the shared integral removes the
    # mean error, the rest is at most 2·0.12 N·m / K_p = 0.006 rad/s.
    np.testing.assert_allclose(vel, [1.0, 2.0, 3.0, -1.0], atol=0.01)
    assert d.qpos[m.jnt_qposadr[_id(m, mujoco.mjtObj.mjOBJ_JOINT, "steer")]] == pytest.approx(0.3, abs=0.01)
