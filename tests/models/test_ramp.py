"""RampModel: coefficient recovery on synthetic steady-state data, the physics it encodes, the heuristic envelope."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from joulepath.errors import ModelFileError
from joulepath.models import RampModel, load_model
from joulepath.models.ramp import RampCoefficients
from joulepath.rover import default_spec


def _samples(n: int = 600, seed: int = 0):
    rng = np.random.default_rng(seed)
    pitch = rng.uniform(-0.3, 0.3, n)
    roll = rng.uniform(-0.25, 0.25, n)
    curvature = rng.choice(np.linspace(-1.14, 1.14, 9), n)
    return pitch, roll, curvature


def test_fit_recovers_known_coefficients():
    true = RampCoefficients(a_g=260.0, a_rr=6.0, a_k=1.5, s=0.8)
    model = RampModel()
    pitch, roll, curv = _samples()
    ec, er = model.energies(true, pitch, roll, curv)
    rng = np.random.default_rng(1)
    ec = ec + rng.normal(0, 0.01, ec.size)
    er = er + rng.normal(0, 0.01, er.size)
    model.fit(pitch, roll, curv, ec, er)
    c = model.coef_
    assert c.a_g == pytest.approx(true.a_g, rel=0.01)
    assert c.a_rr == pytest.approx(true.a_rr, rel=0.02)
    assert c.a_k == pytest.approx(true.a_k, abs=0.05)
    assert c.s == pytest.approx(true.s, rel=0.05)
    assert model.rmse_ < 0.02


def test_steady_state_physics_matches_hand_calculation():
    """Flat straight ground: P = F·v/0.83 + 4·(F·r/4 / (K_T·g_r·0.83))²·R_a, over T = 1.375 m / 0.2 m/s."""
    spec = default_spec()
    model = RampModel()
    coef = RampCoefficients(a_g=245.25, a_rr=4.905, a_k=0.0, s=1e-6)
    ec, er = model.energies(coef, np.array([0.0]), np.array([0.0]), np.array([0.0]))
    force = 4.905
    tau = force * spec.geometry.wheel_radius / 4
    p = force * 0.2 / 0.83 + 4 * (tau / (0.05 * 62 * 0.83)) ** 2 * 0.5
    assert ec[0] == pytest.approx(p * 1.375 / 0.2, rel=1e-9)
    assert er[0] == pytest.approx(0.0, abs=1e-9)
    # Steep downhill: recovery ≈ 1/3.33 of the mechanical power (copper loss consumed), no consumption.
    ec, er = model.energies(coef, np.array([-0.2]), np.array([0.0]), np.array([0.0]))
    f = 245.25 * np.tan(-0.2) + 4.905 * np.cos(-0.2)
    tau = f * spec.geometry.wheel_radius / 4
    p = f * 0.2 / 3.33 + 4 * (tau / (0.05 * 62 * 3.33)) ** 2 * 0.5
    assert -er[0] == pytest.approx(p * 1.375 / 0.2, rel=1e-6) and ec[0] < 1e-6


def test_net_energy_is_exact_and_mixing_smooth():
    """E_c − E_r = T·P_e for any s; near zero net power both E_c and E_r are positive."""
    model = RampModel()
    pitch = np.linspace(-0.1, 0.1, 41)
    z = np.zeros_like(pitch)
    c1 = RampCoefficients(245.0, 5.0, 0.0, 2.0)
    c2 = dataclasses.replace(c1, s=1e-6)
    a, b = model.energies(c1, pitch, z, z), model.energies(c2, pitch, z, z)
    np.testing.assert_allclose(a[0] - a[1], b[0] - b[1], atol=1e-9)
    i = np.argmin(np.abs(a[0] - a[1]))
    assert a[0][i] > 0 and a[1][i] > 0
    assert np.all(np.diff(a[0] - a[1]) > 0)  # net rises with pitch


def test_heuristic_is_an_optimistic_envelope():
    rng = np.random.default_rng(0)
    theta = rng.uniform(-15, 15, 400)
    d = rng.uniform(1.2, 1.4, 400)
    per_m = np.where(theta >= 0, 6.0 * theta, 1.2 * theta) + 2.0 + rng.uniform(0, 1.5, 400)
    model = RampModel().fit_heuristic(theta, d, per_m * d)
    h = model.heuristic_
    assert np.all(h(theta, d) <= per_m * d)
    # Tight: the fitted constants are close to the generating ones and the envelope touches the data.
    assert h.G_up == pytest.approx(6.0, abs=0.3) and h.G_down == pytest.approx(1.2, abs=0.3)
    assert h.beta == pytest.approx(2.0, abs=0.3)
    assert np.min(per_m * d - h(theta, d)) < 1e-6


def test_json_round_trip_and_wrong_spec(tmp_path):
    model = RampModel()
    pitch, roll, curv = _samples(100)
    ec, er = model.energies(model.initial_coefficients(), pitch, roll, curv)
    model.fit(pitch, roll, curv, ec, er).fit_heuristic(np.array([-5.0, 0.0, 5.0]), np.ones(3),
                                                       np.array([-3.0, 2.0, 30.0]))
    path = model.save(tmp_path / "ramp.json")
    m2 = load_model(path)
    assert isinstance(m2, RampModel) and m2.coef_ == model.coef_ and m2.heuristic_ == model.heuristic_
    np.testing.assert_array_equal(m2.predict_arrays(pitch, roll, curv).energy_consumed,
                                  model.predict_arrays(pitch, roll, curv).energy_consumed)
    spec = default_spec()
    other = dataclasses.replace(spec, mass=dataclasses.replace(spec.mass, rocker=3.0))
    with pytest.raises(ModelFileError, match="rover spec"):
        RampModel.load(path, spec=other)
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ModelFileError, match="not valid JSON"):
        load_model(tmp_path / "bad.json")


def test_ramp_model_card_lists_coefficients_and_heuristic():
    from joulepath.models.card import model_card

    model = RampModel()
    pitch, roll, curv = _samples(50)
    ec, er = model.energies(model.initial_coefficients(), pitch, roll, curv)
    model.fit(pitch, roll, curv, ec, er).fit_heuristic(np.array([-4.0, 4.0]), np.ones(2), np.array([0.0, 30.0]))
    card = model_card(model)
    assert f"a_g {model.coef_.a_g:.2f} N" in card and f"G_up {model.heuristic_.G_up:.3f}" in card
    assert "fitted on 50 samples" in card
