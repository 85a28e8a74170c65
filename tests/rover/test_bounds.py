"""Facts about the physics lower bound on an edge's net energy (joulepath.rover.bounds)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from joulepath.lattice import Lattice
from joulepath.rover import default_spec
from joulepath.rover.bounds import EnergyBound, net_energy_lower_bound, wheel_height
from joulepath.terrain import HeightMap

SPEC = default_spec()
BOUND = EnergyBound.from_spec(SPEC)
L = 1.375


def plane(grade_x: float, grade_y: float = 0.0, size: float = 10.0, res: float = 0.125) -> HeightMap:
    n = int(round(size / res)) + 1
    xx, yy = np.meshgrid(np.arange(n) * res, np.arange(n) * res)
    return HeightMap(grade_x * xx + grade_y * yy, res, (0.0, 0.0))


def test_flat_floor_is_rolling_resistance_over_motor_efficiency_minus_slack():
    # 25 kg, Crr = 0.002/0.1 = 0.02: D = 0.02·25·9.81·1.375 = 6.744 J, /0.83 = 8.125 J, minus 3 J slack.
    assert SPEC.mass.total == pytest.approx(25.0)
    assert float(BOUND.dissipation(L)) == pytest.approx(0.02 * 25.0 * 9.81 * L)
    assert float(BOUND.net(0.0, L)) == pytest.approx(0.02 * 25.0 * 9.81 * L / 0.83 - BOUND.slack_j)


def test_uphill_counts_rise_factor_over_motor_efficiency_downhill_recovers_at_most_regen_share():
    up, down = 0.3, -0.3
    w = BOUND.weight
    d = float(BOUND.dissipation(L))
    assert float(BOUND.net(up, L)) == pytest.approx((BOUND.rise_factor * w * up + d) / 0.83 - BOUND.slack_j)
    assert float(BOUND.net(down, L)) == pytest.approx((w * down + d) / 3.33 - BOUND.slack_j)
    assert float(BOUND.net(down, L)) < 0 < float(BOUND.net(up, L))


@settings(max_examples=200, deadline=None)
@given(st.floats(-1.0, 1.0), st.floats(0.2, 3.0))
def test_bound_is_monotone_and_reduced_cost_is_non_negative(rise, length):
    # Johnson: for a ∈ [η_regen, r/η_motor], net(Δz) − a·m·g·Δz ≥ a·D − slack (≥ 0 for the lattice's length).
    a_hi = BOUND.max_potential_factor
    for a in (BOUND.eta_regen + 0.2, 0.5 * (BOUND.eta_regen + a_hi), a_hi):
        if a * float(BOUND.dissipation(length)) < BOUND.slack_j:
            continue
        reduced = float(BOUND.net(rise, length)) - a * BOUND.weight * rise
        assert reduced >= a * float(BOUND.dissipation(length)) - BOUND.slack_j - 1e-9
    assert float(BOUND.net(rise + 0.01, length)) > float(BOUND.net(rise, length))
    assert BOUND.reduced_floor(L) > 0


def test_wheel_height_on_a_plane_is_the_pivot_height():
    hm = plane(0.2, -0.1)
    poses = np.array([[3.0, 4.0, 0.3], [5.0, 5.0, -2.0], [6.0, 2.0, 1.5]])
    np.testing.assert_allclose(wheel_height(hm, poses, SPEC), 0.2 * poses[:, 0] - 0.1 * poses[:, 1], atol=1e-12)


def test_bound_of_a_straight_climb_uses_the_plane_rise():
    hm = plane(0.1)
    lat = Lattice()
    start = np.array([[2.0, 5.0, 0.0]])
    end = lat.end_poses(start, np.array([4]))
    got = net_energy_lower_bound(hm, start, end, L, SPEC)
    assert got[0] == pytest.approx(float(BOUND.net(0.1 * L, L)))


def test_simulated_edges_respect_the_bound():
    # A small seeded sample driven by the simulator (the full validation: benchmarks/bounds.py, 622 edges).
    from joulepath.sim.collection.sampling import PoseSampler, sample_starts
    from joulepath.sim.simulator import Protocol, Simulator
    from joulepath.terrain.families import generate

    lat = Lattice()
    for family, seed in (("ramps", 3), ("met", 1)):
        hm = generate(family, size=8.0, seed=seed)
        sampler = PoseSampler.for_rover(SPEC, lat, Protocol().run_in_distance(SPEC.control.speed))
        poses, prims = sample_starts(hm, sampler, seed, np.arange(6))
        with Simulator(hm, SPEC, lat) as sim:
            res = sim.drive(poses, prims)
        floor = net_energy_lower_bound(hm, poses, lat.end_poses(poses, prims), lat.length, SPEC)
        ok = res.ok
        assert ok.sum() >= 4
        assert np.all(res.energy_net[ok] >= floor[ok])
