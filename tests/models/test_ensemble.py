"""Deep ensemble and heteroscedastic head: one batched forward, calibrated std, contract, mixture weights."""

from __future__ import annotations

import numpy as np
import pytest
from models_synth import synthetic_edges

from joulepath.errors import JoulepathError
from joulepath.models import check_energy_model
from joulepath.models.ensemble import AffineVariance, Conv1DEnsemble, HeteroscedasticConv1D
from joulepath.models.training import TrainingSet, family_sample_weight

SMALL = {"widths": (8, 8, 16), "fc_units": 16, "epochs": 4, "learning_rate": 3e-3}


@pytest.fixture(scope="module")
def ensemble(data):
    return Conv1DEnsemble(n_members=3, seed=5, **SMALL).fit(data["grids"][:300], data["ec"][:300],
                                                              data["er"][:300])


def test_the_batched_forward_equals_each_member_and_the_mean_is_theirs(ensemble, data):
    g = data["grids"][300:340]
    y = ensemble.member_outputs(g)
    assert y.shape == (3, 40, 2)
    for k, m in enumerate(ensemble.members_):
        p = m.predict_grids(g, runtime="torch")
        np.testing.assert_allclose(y[k, :, 0], p.energy_consumed, rtol=1e-4, atol=1e-3)
        np.testing.assert_allclose(y[k, :, 1], p.energy_recovered, rtol=1e-4, atol=1e-3)
    p = ensemble.predict_grids(g)
    np.testing.assert_allclose(p.energy_consumed, y[:, :, 0].mean(axis=0))
    raw = (y[:, :, 0] - y[:, :, 1]).std(axis=0, ddof=1)
    np.testing.assert_allclose(p.std_net, ensemble.calibration_["net"](raw))
    # one split for all members, different weights
    assert all(np.array_equal(m.val_index_, ensemble.val_index_) for m in ensemble.members_)
    assert not np.allclose(y[0], y[1])


def test_ensemble_and_head_pass_the_contract(ensemble, data, terrain):
    edges = synthetic_edges(data, terrain, np.arange(400, 500))
    check_energy_model(ensemble, edges)
    head = HeteroscedasticConv1D(**SMALL, warmup=2).fit(data["grids"][:300], data["ec"][:300], data["er"][:300])
    check_energy_model(head, edges)
    p = head.predict(edges)
    assert p.std_net.shape == (100,) and (p.std_net > 0).all() and (p.std_consumed > 0).all()
    with pytest.raises(ValueError, match="at least 2 members"):
        Conv1DEnsemble(n_members=1).fit(data["grids"][:10], data["ec"][:10], data["er"][:10])


def test_affine_variance_recovers_the_scale_and_floor():
    rng = np.random.default_rng(0)
    s = rng.uniform(0.5, 5.0, 50_000)
    r = np.sqrt((2.0 * s) ** 2 + 1.5**2) * rng.standard_normal(s.size)
    cal = AffineVariance.fit(r, s)
    assert cal.a == pytest.approx(2.0, rel=0.03) and cal.b == pytest.approx(1.5, rel=0.08)


def _two_families(data, n=300):
    ec = np.concatenate([data["ec"][:n], data["ec"][:n] + 40.0])  # family b: same ground, 40 J more
    return TrainingSet(grids=np.concatenate([data["grids"][:n]] * 2), energy_consumed=ec,
                       energy_recovered=np.concatenate([data["er"][:n]] * 2), curvature=np.zeros(2 * n),
                       speed=np.full(2 * n, 0.2), owner=np.repeat([0, 1], n), sample_id=np.tile(np.arange(n), 2),
                       names=("a", "b"), paths=("a", "b"))


def test_family_weights_give_each_family_its_share_and_steer_the_fit(data):
    ts = _two_families(data)
    w = family_sample_weight(ts, {"a": 3.0})
    assert w[ts.owner == 0].sum() == pytest.approx(3 * w[ts.owner == 1].sum())
    assert family_sample_weight(ts, None) is None
    with pytest.raises(JoulepathError, match="no such dataset"):
        family_sample_weight(ts, {"c": 1.0})
    with pytest.raises(JoulepathError, match="1 family weights for 2 datasets"):
        family_sample_weight(ts, [1.0])
    from joulepath.models import Conv1DEnergyModel

    fits = {}
    for name, weights in (("a", [1.0, 0.0]), ("b", [0.0, 1.0])):
        fits[name] = Conv1DEnergyModel(**{**SMALL, "epochs": 6}, seed=0).fit(
            ts.grids, ts.energy_consumed, ts.energy_recovered, sample_weight=family_sample_weight(ts, weights))
    g = data["grids"][:300]
    gap = fits["b"].predict_grids(g).energy_consumed.mean() - fits["a"].predict_grids(g).energy_consumed.mean()
    assert gap > 25.0  # each fit follows the family it weighs (the families differ by 40 J)


def test_ensemble_and_head_round_trip_through_one_checkpoint(ensemble, data, tmp_path):
    from joulepath.errors import ModelFileError
    from joulepath.models import load_model
    from joulepath.models.ensemble import save_uncertain

    g = data["grids"][300:320]
    head = HeteroscedasticConv1D(**{**SMALL, "epochs": 2}, warmup=1).fit(data["grids"][:200], data["ec"][:200],
                                                                         data["er"][:200])
    for model in (ensemble, head):
        back = load_model(save_uncertain(model, tmp_path / f"{model.name}.ckpt"))
        assert type(back) is type(model)
        a, b = model.predict_grids(g), back.predict_grids(g)
        for attr in ("energy_consumed", "energy_recovered", "std_consumed", "std_recovered", "std_net"):
            np.testing.assert_allclose(getattr(b, attr), getattr(a, attr), rtol=1e-6)
    bad = tmp_path / "bad.ckpt"
    bad.write_bytes(b"nonsense")
    with pytest.raises(ModelFileError, match="not a readable checkpoint"):
        load_model(bad)


def test_model_card_states_the_ensemble_and_its_calibration(ensemble):
    from joulepath.models.card import model_card

    card = model_card(ensemble)
    c = ensemble.calibration_["net"]
    assert "deep ensemble of 3 paper Conv1D members" in card and "member seeds 5, 6, 7" in card
    assert f"net σ = sqrt(({c.a:.3f}·s)² + ({c.b:.3f} J)²)" in card
