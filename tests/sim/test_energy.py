"""Energy meter (paper eq. 3) on synthetic ω/τ traces against energies computed by hand."""

import numpy as np
import pytest

from joulepath.rover import default_spec
from joulepath.sim.energy import meter, motor_power

SPEC = default_spec()
# Hand computation with the spec's constants: K_T = 0.05 N·m/A, g_r = 62, R_a = 0.5 Ω, η = 0.83 / 3.33.
KG = 0.05 * 62.0


def test_constants_are_the_papers():
    m = SPEC.motor
    assert (m.efficiency_forward, m.efficiency_reverse) == (0.83, 3.33)
    assert (m.armature_resistance, m.torque_constant, m.gear_ratio) == (0.5, 0.05, 62.0)


def test_constant_motoring_trace():
    # 4 wheels, 1 s at 1 ms, ω = 2 rad/s, τ = 0.5 N·m: P = 1/0.83 + (0.5/(3.1·0.83))²·0.5 per wheel.
    omega = np.full((1000, 4), 2.0)
    tau = np.full((1000, 4), 0.5)
    p_wheel = 2.0 * 0.5 / 0.83 + (0.5 / (KG * 0.83)) ** 2 * 0.5
    assert p_wheel == pytest.approx(1.2237013, rel=1e-6)
    e = meter(omega, tau, 1e-3, SPEC)
    assert e.consumed == pytest.approx(4 * p_wheel * 1.0, rel=1e-12)
    assert e.recovered == 0.0


def test_generating_trace_uses_reverse_efficiency():
    # Braking downhill: ω = 2, τ = −0.5 → P = −1/3.33 + (0.5/(3.1·3.33))²·0.5 < 0 (recovered).
    omega = np.full((500, 4), 2.0)
    tau = np.full((500, 4), -0.5)
    p_wheel = -1.0 / 3.33 + (0.5 / (KG * 3.33)) ** 2 * 0.5
    e = meter(omega, tau, 2e-3, SPEC)
    assert e.consumed == 0.0
    assert e.recovered == pytest.approx(-4 * p_wheel * 1.0, rel=1e-12)
    assert e.net == pytest.approx(4 * p_wheel, rel=1e-12)


def test_mixed_trace_splits_positive_and_negative_samples():
    # Two wheels: one motoring (ω=1, τ=1), one generating (ω=1, τ=−1), 10 samples of 0.1 s each.
    omega = np.ones((10, 2))
    tau = np.stack([np.ones(10), -np.ones(10)], axis=1)
    p_pos = 1.0 / 0.83 + (1.0 / (KG * 0.83)) ** 2 * 0.5
    p_neg = -1.0 / 3.33 + (1.0 / (KG * 3.33)) ** 2 * 0.5
    e = meter(omega, tau, 0.1, SPEC)
    assert e.consumed == pytest.approx(p_pos * 1.0)
    assert e.recovered == pytest.approx(-p_neg * 1.0)


def test_reverse_driving_and_stall_are_consumption():
    # Driving backwards (ω < 0, τ < 0) is motoring; holding against a load at ω = 0 costs copper loss only.
    assert motor_power(-2.0, -0.5, SPEC) == pytest.approx(1.0 / 0.83 + (0.5 / (KG * 0.83)) ** 2 * 0.5)
    assert motor_power(0.0, 3.0, SPEC) == pytest.approx((3.0 / (KG * 0.83)) ** 2 * 0.5)


def test_batch_shapes_and_per_sample_sums():
    rng = np.random.default_rng(0)
    omega = rng.normal(2.0, 1.0, (3, 50, 4))
    tau = rng.normal(0.0, 1.0, (3, 50, 4))
    e = meter(omega, tau, 1e-3, SPEC)
    assert e.consumed.shape == (3,) and e.recovered.shape == (3,)
    p = motor_power(omega, tau, SPEC) * 1e-3
    for i in range(3):
        assert e.consumed[i] == pytest.approx(p[i][p[i] > 0].sum())
        assert e.recovered[i] == pytest.approx(-p[i][p[i] < 0].sum())
    assert (e.consumed >= 0).all() and (e.recovered >= 0).all()
