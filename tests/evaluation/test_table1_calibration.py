"""Calibration metrics of Table I: 90 % interval coverage and width, Gaussian NLL, reliability diagram, JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import norm

from joulepath.evaluation.metrics import calibration_metrics, interval_metrics, nll, reliability
from joulepath.evaluation.table1 import evaluate_table1
from joulepath.features.grid import EdgeFeatures
from joulepath.lattice import Lattice
from joulepath.models.base import EnergyPrediction
from joulepath.models.data import DatasetArrays
from joulepath.rover import default_spec
from joulepath.terrain import HeightMap, PointCloud, Terrain

Z90 = norm.ppf(0.95)


def test_coverage_of_a_synthetic_gaussian_case():
    """Truths drawn from the predicted N(mean, std²): 90 % intervals cover 90 % (±4 binomial σ), width 2·z·σ̄."""
    rng = np.random.default_rng(0)
    n = 200_000
    mean = rng.uniform(-20.0, 60.0, n)
    std = rng.uniform(0.5, 8.0, n)
    y = mean + std * rng.standard_normal(n)
    m = interval_metrics(y, mean, std)
    assert abs(m["coverage"] - 0.9) < 4 * np.sqrt(0.09 / n)
    assert m["mean_width"] == pytest.approx(2 * Z90 * std.mean(), rel=1e-12)
    # Overconfident by a factor 2: coverage is P(|Z| ≤ z/2) = 2Φ(z/2) − 1 ≈ 0.59.
    assert interval_metrics(y, mean, std / 2)["coverage"] == pytest.approx(2 * norm.cdf(Z90 / 2) - 1, abs=0.005)
    nominal, observed = reliability(y, mean, std)
    np.testing.assert_allclose(observed, nominal, atol=0.005)


def test_coverage_counts_exactly_the_points_inside():
    mean, std = np.zeros(4), np.ones(4)
    y = np.array([0.0, Z90 - 1e-9, -(Z90 - 1e-9), Z90 + 1e-6])  # three inside, one just outside
    assert interval_metrics(y, mean, std)["coverage"] == 0.75


def test_nll_matches_the_analytic_value():
    y, mean, std = np.array([1.0, -3.0]), np.array([0.0, 1.0]), np.array([2.0, 4.0])
    expected = np.mean(0.5 * np.log(2 * np.pi * std**2) + 0.5 * ((y - mean) / std) ** 2)
    assert nll(y, mean, std) == pytest.approx(expected, rel=1e-12)
    rng = np.random.default_rng(1)
    sigma = 3.0
    e = sigma * rng.standard_normal(100_000)  # expectation: ½ log(2πσ²) + ½
    assert nll(e, np.zeros_like(e), np.full_like(e, sigma)) == pytest.approx(0.5 * np.log(2 * np.pi * sigma**2) + 0.5,
                                                                             abs=0.01)
    with pytest.raises(ValueError, match="std must be finite and > 0"):
        nll(y, mean, np.array([1.0, 0.0]))


class GaussianModel:
    """Predicts the dataset's own mean net energy (stored per edge in ``reference_z``) with a known std."""

    name = "gauss"

    def __init__(self, std: float) -> None:
        self.std = std

    def predict(self, edges):
        mu = edges.features.reference_z.astype(np.float64)
        n = len(edges)
        return EnergyPrediction(np.maximum(mu, 0.0), np.maximum(-mu, 0.0), std_net=np.full(n, self.std),
                                std_consumed=np.full(n, self.std), std_recovered=np.zeros(n))


class PlainModel(GaussianModel):
    name = "plain"

    def predict(self, edges):
        p = super().predict(edges)
        return EnergyPrediction(p.energy_consumed, p.energy_recovered)


def _dataset(n: int, seed: int) -> DatasetArrays:
    """n edges off any height map (no physics floor) whose net energy is N(μ_i, 2²) about a stored mean μ_i."""
    rng = np.random.default_rng(seed)
    mu = rng.uniform(5.0, 40.0, n)
    net = mu + 2.0 * rng.standard_normal(n)
    z = np.zeros(n)
    feats = EdgeFeatures(grids=np.zeros((n, 32, 8), np.float32), pitch=z, roll=z, residual=z,
                         n_points=np.full(n, 100), traversable=np.ones(n, bool), flags=np.zeros(n, np.int64),
                         reference_z=mu, coverage=np.ones(n), max_belly=z, max_step=z)
    hm = HeightMap(np.zeros((5, 5)), 0.5, (0.0, 0.0))
    terrain = Terrain(cloud=PointCloud(np.zeros((1, 3))), heightmap=hm, name="tiny")
    poses = np.tile([50.0, 50.0, 0.0], (n, 1))
    return DatasetArrays(name="gauss-set", sample_id=np.arange(n), poses=poses, primitives=np.full(n, 4),
                         curvature=np.zeros(n), speed=np.full(n, 0.2), energy_consumed=np.maximum(net, 0.0),
                         energy_recovered=np.maximum(-net, 0.0), end_poses=poses, features=feats, terrain=terrain,
                         lattice=Lattice(), spec=default_spec())


def test_evaluate_reports_interval_90_and_nll_under_total(tmp_path):
    data = _dataset(4000, 2)
    table = evaluate_table1({"gauss": GaussianModel(2.0), "wide": GaussianModel(4.0), "plain": PlainModel(2.0)},
                            [data])
    doc = json.loads(table.write_json(tmp_path / "t.json").read_text())
    models = doc["datasets"]["gauss-set"]["models"]
    g = models["gauss"]["total"]
    assert abs(g["interval_90"]["coverage"] - 0.9) < 0.02
    assert g["interval_90"]["mean_width"] == pytest.approx(2 * Z90 * 2.0)
    assert g["nll"] == pytest.approx(0.5 * np.log(2 * np.pi * 4.0) + 0.5, abs=0.05)
    assert models["wide"]["total"]["interval_90"]["coverage"] > 0.99  # too wide: over-covers, worse NLL
    assert models["wide"]["total"]["nll"] > g["nll"]
    assert models["plain"]["total"]["interval_90"] is None and models["plain"]["total"]["nll"] is None
    assert g["r2"] == models["plain"]["total"]["r2"]  # same means, same Table I metrics
    assert calibration_metrics(data.energy_consumed - data.energy_recovered, table.datasets[0].distributions[
        "gauss"][0], np.full(4000, 2.0))["nll"] == pytest.approx(g["nll"])
    paths = table.plot(tmp_path / "plots")
    assert {p.name for p in paths} == {"gauss-set.png", "gauss-set-reliability.png"}
    assert all(p.stat().st_size > 5000 for p in paths)
    assert "| 0.9" in table.to_markdown() and "| – | – |" in table.to_markdown()


def test_the_shipped_ramp_model_is_scored_with_its_fitted_spread():
    from joulepath.evaluation.table1 import with_spreads
    from joulepath.models import load_models
    from joulepath.models.uncertainty import UncertainEnergyModel

    models = with_spreads(load_models(["ramp", "sim"]), ["ramp", "sim"])
    assert isinstance(models["ramp"], UncertainEnergyModel) and models["ramp"].spread.coef_ is not None
    assert not hasattr(models["sim"], "predict_distribution")  # the ground truth is not scored as a distribution
