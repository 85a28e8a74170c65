"""Simulator against physics: flat ground, planar ramps (fast subset; the full sweep is marked slow)."""

import numpy as np
import pytest

from joulepath.lattice import Lattice
from joulepath.rover import default_spec
from joulepath.sim import Simulator
from joulepath.sim.analytic import plane_heightmap, ramp_energy
from joulepath.sim.validation import ramp_sweep

SPEC = default_spec()
LAT = Lattice()


def r2(y: np.ndarray, yhat: np.ndarray) -> float:
    return 1.0 - float(np.sum((y - yhat) ** 2) / np.sum((y - y.mean()) ** 2))


@pytest.fixture(scope="module")
def flat_result(flat_sim):
    # Straight at four headings (off the grid lines), and the sharpest and a mild left/right turn pair.
    heads = np.deg2rad([0.0, 30.0, 45.0, 100.0])
    poses = np.array([[0.03, 0.02, h] for h in heads] + [[0.03, 0.02, 0.3]] * 4)
    prims = np.array([4, 4, 4, 4, 0, 8, 2, 6])
    return poses, prims, flat_sim.drive(poses, prims)


def test_flat_straight_matches_rolling_resistance(flat_result):
    _, _, res = flat_result
    expected = ramp_energy(np.zeros(1), SPEC, LAT.length).consumed[0]
    # Hand check of the reference: Crr·m·g·L/η ≈ 0.02·25·9.81·1.375/0.83 = 8.13 J plus 0.03 J copper loss.
    assert expected == pytest.approx(0.02 * 25 * 9.81 * 1.375 / 0.83, rel=0.01)
    assert (res.status == "ok").all()
    straight = res.energy_net[:4]
    assert (straight > 0).all()
    np.testing.assert_allclose(straight, expected, rtol=0.04)
    # Independent of heading.
    assert straight.max() / straight.min() - 1.0 < 0.02
    # The steering motor (reported apart, not in E_c / E_r) holds its angle on flat ground at no cost.
    assert np.abs(res.steering_energy).max() < 0.01


def test_left_and_right_turns_agree(flat_result):
    _, _, res = flat_result
    e = res.energy_net
    assert abs(e[4] / e[5] - 1.0) < 0.02
    assert abs(e[6] / e[7] - 1.0) < 0.02


def test_flat_drives_follow_the_arc(flat_result):
    poses, prims, res = flat_result
    nominal = LAT.end_poses(poses, prims)
    assert np.linalg.norm(res.end_poses[:, :2] - nominal[:, :2], axis=1).max() < 0.02
    assert np.abs(np.angle(np.exp(1j * (res.end_poses[:, 2] - nominal[:, 2])))).max() < np.deg2rad(2.0)
    # Metering starts at the nominal start pose.
    assert np.linalg.norm(res.start_poses[:, :2] - poses[:, :2], axis=1).max() < 0.005
    # It took the nominal time (arc length / speed) to cover the arc.
    np.testing.assert_allclose(res.duration, LAT.length / SPEC.control.speed, rtol=0.01)


def _ramp_batch(slope_deg: float, headings_deg: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Straight drives across one plane tilted ``slope_deg`` towards +x at several headings."""
    s = np.deg2rad(slope_deg)
    h = np.deg2rad(np.asarray(headings_deg))
    pitch = np.arctan(np.tan(s) * np.cos(h))
    roll = np.arctan(np.tan(s) * np.sin(-h))
    starts = np.stack([-0.7 * np.cos(h), -0.7 * np.sin(h), h], axis=1)
    with Simulator(plane_heightmap(s)) as sim:
        res = sim.drive(starts, np.full(len(h), 4))
    assert (res.status == "ok").all(), res.status
    return pitch, roll, res.energy_net


def test_ramps_fast_subset_match_analytic():
    # 20° plane: pitch ±20, ±17.5, +14.4 (roll 14.4°), −14.4 (roll 14.4°); 7° plane: pitch ±7, ±4.9 (roll 4.9°).
    p1, r1, e1 = _ramp_batch(20.0, [0.0, 30.0, 45.0, 135.0, 150.0, 180.0])
    p2, r2_, e2 = _ramp_batch(7.0, [0.0, 45.0, 135.0, 180.0])
    pitch, roll, sim_e = np.concatenate([p1, p2]), np.concatenate([r1, r2_]), np.concatenate([e1, e2])
    assert np.abs(roll).max() <= np.deg2rad(15.0)
    ref = ramp_energy(pitch, SPEC, LAT.length).net
    assert r2(sim_e, ref) >= 0.99
    # Uphill costs, steep downhill recovers.
    assert (sim_e[pitch > np.deg2rad(5)] > 0).all() and (sim_e[pitch < np.deg2rad(-5)] < 0).all()


@pytest.mark.slow
def test_ramp_full_sweep():
    # Pitch −20…+20° in 5° steps × roll 0, 5, 10, 15°: 36 planar ramps.
    r = ramp_sweep(np.arange(-20.0, 20.1, 5.0), [0.0, 5.0, 10.0, 15.0])
    assert (r["status"] == "ok").all()
    assert r["r2"] >= 0.99


@pytest.mark.slow
def test_two_millisecond_step_agrees_on_ramps():
    a = ramp_sweep(np.arange(-20.0, 20.1, 10.0), [0.0, 15.0], timestep=0.001)
    b = ramp_sweep(np.arange(-20.0, 20.1, 10.0), [0.0, 15.0], timestep=0.002)
    scale = np.abs(a["sim"]).clip(min=5.0)
    assert np.max(np.abs(b["sim"] - a["sim"]) / scale) < 0.01


def test_bad_input_is_rejected(flat_sim):
    with pytest.raises(ValueError, match="poses but"):
        flat_sim.drive(np.zeros((2, 3)), np.array([4]))
    with pytest.raises(ValueError, match="primitive ids"):
        flat_sim.drive(np.zeros((1, 3)), np.array([9]))
    with pytest.raises(ValueError, match="finite"):
        flat_sim.drive(np.array([[np.nan, 0.0, 0.0]]), np.array([4]))
    with pytest.raises(ValueError, match="shape"):
        flat_sim.drive(np.zeros((2, 2)), np.array([4, 4]))
    empty = flat_sim.drive(np.zeros((0, 3)), np.zeros(0, dtype=int))
    assert empty.energy_consumed.shape == (0,) and empty.end_poses.shape == (0, 3)
