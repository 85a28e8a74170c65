"""The transition cost of a curvature change on flat ground: positive, and its steering copper loss by hand.

Hand computation (docs/sim.md, "Transitions"). The path tracker filters a curvature step Δκ with the two-sided
kernel e^(−|s|/a)/(2a) (a = wheelbase/2), so the articulation φ ≈ 2a·κ swings with
∫φ̇² dt = v·a·Δκ² (v the speed). The tracker writes a new set-point every T_c = 20 ms: each is a step
δ = φ̇·T_c, which the PD (K_p, K_d) answers with a torque spike K_p·δ decaying on the fast pole K_d/J
(J the inertia the articulation moves: half of one axle's yaw inertia about the pivot, plus the four wheel
rotors' reflected inertia, which the no-skid wheel speeds turn at t·φ̇/(4r)). Its copper loss, summed over the
spikes, is

    E_cu = K_p²·T_c·J/(2·K_d) · R_a/(K_T·g_r·η_f)² · v·a·Δκ²        (steering motor constants: marcel.toml)

The rest of the transition cost (the spikes' mechanical work, the wheels working through the swing) is not
modelled by hand; the test checks the total against the shipped fit instead.
"""

from __future__ import annotations

import numpy as np
import pytest

from joulepath.models.transition import SHIPPED_TRANSITION, TransitionParams
from joulepath.rover import default_spec
from joulepath.rover.mjcf import STEER_ARMATURE, WHEEL_ARMATURE, sensor_slices
from joulepath.sim.analytic import plane_heightmap
from joulepath.sim.simulator import CONTROL_PERIOD, Simulator
from joulepath.sim.transition import drive_pairs, previous_starts

HAND_TOLERANCE = 0.30
"""Relative tolerance of the hand copper loss: the spike model ignores the overlap of successive spikes (the
slow pole K_p/K_d = 20 s⁻¹ is longer than T_c), the wheel servo's share of the load and the asin in φ(κ)
(measured: −1 % at |Δκ| = 2.28 m⁻¹, −3 % at 1.14 m⁻¹)."""


def hand_copper(dk: float) -> float:
    """E_cu [J] of the steering motor for a curvature change ``dk`` [1/m] (module docstring)."""
    spec = default_spec()
    g, m, c, sm = spec.geometry, spec.mass, spec.control, spec.steering_motor
    a, t, r = 0.5 * g.wheelbase, g.track, g.wheel_radius
    j_axle = (m.rear_axle + 2 * m.wheel) * a**2 + 2 * m.wheel * (0.5 * t) ** 2
    j = 0.5 * j_axle + 4 * WHEEL_ARMATURE * (t / (4 * r)) ** 2 + STEER_ARMATURE
    swing = c.speed * a * dk**2  # ∫φ̇² dt [rad²/s]
    coil = sm.armature_resistance / (sm.torque_constant * sm.gear_ratio * sm.efficiency_forward) ** 2
    return c.steer_kp**2 * CONTROL_PERIOD * j / (2 * c.steer_kd) * coil * swing


@pytest.fixture(scope="module")
def flat():
    with Simulator(plane_heightmap(0.0)) as sim:
        yield sim


def _copper(sim: Simulator, prev: int, prim: int) -> tuple[float, float, float]:
    """Steering copper loss [J], ∫φ̇² dt [rad²/s] and transition energy [J] (as `PairDriveResult`) of the pair
    drive prev → prim on flat ground."""
    ss, sm = sensor_slices(), sim.spec.steering_motor
    pose = np.array([[0.3, -0.8, 0.3]])
    rec: list[np.ndarray] = []
    chain = np.vstack([previous_starts(sim, pose, np.array([prev])), pose])
    drv = sim.drive_path(chain, np.array([prev, prim]), record=rec)
    assert drv.complete
    alone = sim.drive(chain, np.array([prev, prim]))
    transition = float(np.sum(drv.per_edge) - np.sum(alone.energy_net))
    rows = np.concatenate(rec)[sim._n_settle:]
    om, tau = rows[:, ss["steer_omega"]][:, 0], rows[:, ss["steer_tau"]][:, 0]
    eta = np.where(om * tau >= 0, sm.efficiency_forward, sm.efficiency_reverse)
    cu = float(np.sum((tau / (sm.torque_constant * sm.gear_ratio * eta)) ** 2 * sm.armature_resistance))
    return cu * sim.timestep, float(np.sum(om**2)) * sim.timestep, transition


def test_sharp_change_on_flat_ground_costs_and_matches_the_hand_copper_loss(flat):
    lat = flat.lattice
    dk = lat.curvatures[8] - lat.curvatures[0]  # full swing, −1.14 → +1.14 m⁻¹
    cu, swing, t = _copper(flat, 0, 8)
    assert t > 10.0  # a full swing costs joules the per-edge protocol never pays
    spec = default_spec()
    assert swing == pytest.approx(spec.control.speed * 0.5 * spec.geometry.wheelbase * dk**2, rel=0.15)
    assert cu == pytest.approx(hand_copper(dk), rel=HAND_TOLERANCE)
    assert 0.15 * t < cu < t  # copper is a part of the cost, not all of it
    # the shipped fit reproduces the flat-ground cost of the full swing
    fit = TransitionParams.load(SHIPPED_TRANSITION)
    assert fit.energy(np.array([lat.curvatures[0]]), np.array([lat.curvatures[8]]))[0] == pytest.approx(t, rel=0.15)


def test_no_change_costs_nothing_beyond_the_settled_edges(flat):
    res = drive_pairs(flat, np.array([[0.3, -0.8, 0.3]]), np.array([8]), np.array([8]))
    assert list(res.status) == ["ok"] and abs(res.transition_energy[0]) < 0.05


def test_half_swing_scales_with_the_square_of_the_change(flat):
    lat = flat.lattice
    cu_half, _, t_half = _copper(flat, 4, 8)
    assert t_half > 0.0
    dk = lat.curvatures[8] - lat.curvatures[4]
    assert cu_half == pytest.approx(hand_copper(dk), rel=HAND_TOLERANCE)
    assert hand_copper(2 * dk) == pytest.approx(4 * hand_copper(dk))
