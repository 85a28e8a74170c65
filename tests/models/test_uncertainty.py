"""Per-edge uncertainty: the heteroscedastic residual spread recovers a known spread and is calibrated on it."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import norm

from joulepath.errors import ModelFileError
from joulepath.models import SHIPPED, load_model
from joulepath.models.base import EnergyPrediction
from joulepath.models.uncertainty import (
    FEATURE_NAMES,
    ResidualSpread,
    UncertainEnergyModel,
    gaussian_nll,
    interval_coverage,
    shift_net,
    spread_path,
    with_uncertainty,
)


def _synthetic(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = np.column_stack([np.ones(n), rng.uniform(0, 2, (n, len(FEATURE_NAMES) - 1))])
    w = np.array([0.5, 0.6, 0.0, 0.3, -0.2, 0.1])
    b = np.array([1.0, 2.0, 0.0, -1.0, 0.0, 0.5])
    r = x @ b + np.exp(x @ w) * rng.standard_normal(n)
    return x, r, w, b


def test_interval_coverage_on_a_synthetic_gaussian_case():
    rng = np.random.default_rng(0)
    std = rng.uniform(0.5, 5.0, 200_000)
    r = std * rng.standard_normal(std.size)
    cov = interval_coverage(r, std, (0.5, 0.8, 0.95))
    for p in (0.5, 0.8, 0.95):
        assert cov[f"{p:g}"] == pytest.approx(p, abs=0.004)
    # twice too narrow: coverage of ±z·σ/2 is 2Φ(z/2) − 1
    cov2 = interval_coverage(r, std / 2, (0.8,))
    assert cov2["0.8"] == pytest.approx(2 * norm.cdf(norm.ppf(0.9) / 2) - 1, abs=0.004)
    assert gaussian_nll(r, std) < gaussian_nll(r, std / 2)


def test_spread_recovers_known_heteroscedastic_coefficients_and_is_calibrated_out_of_sample():
    x, r, w, b = _synthetic(40_000, 1)
    sp = ResidualSpread(ridge=0.0).fit(x, r)
    np.testing.assert_allclose(sp.coef_, w, atol=0.03)
    np.testing.assert_allclose(sp.mean_coef_, b, atol=0.08)
    xt, rt, _, _ = _synthetic(20_000, 2)
    cov = interval_coverage(rt - sp.bias(xt), sp.std(xt))
    for p in (0.5, 0.8, 0.95):
        assert cov[f"{p:g}"] == pytest.approx(p, abs=0.01)
    zero_mean = ResidualSpread(fit_mean=False).fit(x, r)
    np.testing.assert_array_equal(zero_mean.bias(xt), 0.0)


def test_spread_round_trips_and_rejects_bad_files(tmp_path):
    x, r, _, _ = _synthetic(2_000, 3)
    sp = ResidualSpread().fit(x, r)
    sp.edge_correlation = 0.3
    path = sp.save(tmp_path / "m.spread.json")
    back = ResidualSpread.load(path)
    np.testing.assert_array_equal(back.std(x), sp.std(x))
    np.testing.assert_array_equal(back.bias(x), sp.bias(x))
    assert back.edge_correlation == 0.3
    (tmp_path / "bad.json").write_text(json.dumps({"kind": "other"}))
    with pytest.raises(ModelFileError):
        ResidualSpread.load(tmp_path / "bad.json")
    with pytest.raises(ModelFileError):
        ResidualSpread.load(tmp_path / "missing.json")


def test_shift_net_keeps_energies_non_negative():
    p = EnergyPrediction(np.array([5.0, 1.0, 0.0]), np.array([0.0, 2.0, 3.0]))
    q = shift_net(p, np.array([2.0, -4.0, 0.5]))
    np.testing.assert_allclose(q.net, p.net + [2.0, -4.0, 0.5])
    assert np.all(q.energy_consumed >= 0) and np.all(q.energy_recovered >= 0)


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_every_shipped_model_has_a_fitted_spread_on_real_features(name):
    """The shipped spread files load and give a plausible σ on a MET-like plane's edges: positive, finite, and no
    more than the spread of the net energies themselves on held-out MET (tens of joules)."""
    from joulepath.features.edges import EdgeBatch
    from joulepath.terrain import HeightMap, PointCloud, Terrain

    path = spread_path(name)
    assert path.is_file(), path
    res = 0.0625
    xx, yy = np.meshgrid(np.arange(0, 6, res), np.arange(0, 6, res))
    zz = 0.1 * xx + 0.03 * np.sin(3 * yy)
    terrain = Terrain(PointCloud(np.column_stack([xx.ravel(), yy.ravel(), zz.ravel()])), HeightMap(zz, res, (0, 0)))
    edges = EdgeBatch(np.column_stack([np.full(9, 2.0), np.full(9, 3.0), np.zeros(9)]), np.arange(9), terrain)
    um = with_uncertainty(load_model(name), name)
    assert isinstance(um, UncertainEnergyModel)
    pred, std = um.predict_distribution(edges)
    assert np.all(np.isfinite(std)) and np.all(std > 0.2) and np.all(std < 60.0)
    assert np.all(pred.energy_consumed >= 0) and np.all(pred.energy_recovered >= 0)
    assert 0.0 <= um.spread.edge_correlation < 1.0
    with pytest.raises(ModelFileError, match="no fitted uncertainty"):
        with_uncertainty(load_model(name), "/nonexistent/model.ckpt")
