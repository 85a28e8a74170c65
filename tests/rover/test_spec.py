import numpy as np
import pytest

from joulepath.rover import RoverSpec, default_spec
from joulepath.rover.kinematics import articulation_angle, wheel_speeds


def test_default_spec_values_and_hash_stable():
    spec = default_spec()
    assert spec.geometry.wheelbase == 0.625
    assert spec.motor.gear_ratio == 62.0
    assert spec.hash == RoverSpec.from_dict(spec.to_dict()).hash
    changed = spec.to_dict()
    changed["mass"]["wheel"] = 2.0
    assert RoverSpec.from_dict(changed).hash != spec.hash


def test_hash_covers_what_wheel_energies_depend_on_only():
    spec = default_spec()
    # Pinned: the shipped models and datasets were made for this hash (before the steering motor was metered).
    assert spec.hash == "5d8e31e2adc0816b"
    changed = spec.to_dict()
    changed["steering_motor"]["gear_ratio"] = 300.0
    assert RoverSpec.from_dict(changed).hash == spec.hash
    changed["motor"]["gear_ratio"] = 70.0
    assert RoverSpec.from_dict(changed).hash != spec.hash
    # The steering motor is a required section like every other.
    d = spec.to_dict()
    del d["steering_motor"]
    with pytest.raises(ValueError, match="steering_motor"):
        RoverSpec.from_dict(d)


def test_spec_rejects_missing_keys():
    d = default_spec().to_dict()
    del d["motor"]["gear_ratio"]
    with pytest.raises(ValueError, match="gear_ratio"):
        RoverSpec.from_dict(d)


def test_articulation_geometry():
    spec = default_spec()
    a = spec.geometry.wheelbase / 2
    k = np.array([-1.14, 0.0, 0.5, 1.14])
    phi = articulation_angle(k, spec)
    # Pivot radius a / sin(φ/2) is 1/κ.
    np.testing.assert_allclose(np.sin(phi / 2) / a, k, atol=1e-12)


def test_wheel_speeds_no_skid():
    spec = default_spec()
    r, t = spec.geometry.wheel_radius, spec.geometry.track
    w = wheel_speeds(np.array([0.0, 1.0]), 0.2, spec)
    np.testing.assert_allclose(w[0], 0.2 / r)
    # On the arc, left/right speed difference equals yaw rate × track.
    assert abs((w[1, 1] - w[1, 0]) * r - 0.2 * 1.0 * t) < 1e-12
    assert w[1, 0] == w[1, 2] and w[1, 1] == w[1, 3]
