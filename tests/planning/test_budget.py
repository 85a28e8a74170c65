"""Battery-aware planning: the path-energy distribution and `BudgetPlanner`'s chance constraint."""

from __future__ import annotations

import numpy as np
import pytest
from planning_support import grid_map, make_terrain
from scipy.stats import norm

from joulepath.features.edges import EdgeBatch
from joulepath.lattice import StateGrid
from joulepath.models.base import EnergyPrediction
from joulepath.planning import NoSafetyCheck, Planner
from joulepath.planning.budget import WH, BudgetPlanner, PathEnergy, path_energy
from joulepath.planning.result import PlanResult


@pytest.mark.parametrize("p", [0.05, 0.5, 0.8, 0.95, 0.999])
def test_quantile_of_independent_gaussian_sum_is_analytic(p):
    mu = np.array([10.0, -3.0, 7.5, 22.0])
    s = np.array([2.0, 1.0, 4.0, 0.5])
    d = path_energy(mu, s, rho=0.0, hotel=100.0)
    assert d.mean == pytest.approx(136.5)
    assert d.std == pytest.approx(np.sqrt(4 + 1 + 16 + 0.25))
    assert d.quantile(p) == pytest.approx(136.5 + norm.ppf(p) * np.sqrt(21.25), rel=1e-12)
    assert d.prob_within(d.quantile(p)) == pytest.approx(p, rel=1e-9)


def test_correlation_bounds_and_monte_carlo():
    mu, s = np.array([5.0, 6.0, 7.0]), np.array([1.0, 2.0, 3.0])
    assert path_energy(mu, s, rho=1.0).std == pytest.approx(6.0)  # full correlation: σ adds up
    assert path_energy(mu, s, rho=0.0).std < path_energy(mu, s, rho=0.4).std < path_energy(mu, s, rho=1.0).std
    # AR(1): Monte Carlo of e_i = ρ e_{i-1} + sqrt(1-ρ²) ξ_i, scaled by σ_i
    rng = np.random.default_rng(0)
    rho, n = 0.5, 400_000
    e = np.empty((n, 3))
    e[:, 0] = rng.standard_normal(n)
    for i in (1, 2):
        e[:, i] = rho * e[:, i - 1] + np.sqrt(1 - rho**2) * rng.standard_normal(n)
    total = (mu + s * e).sum(axis=1)
    d = path_energy(mu, s, rho=rho)
    assert d.std == pytest.approx(total.std(), rel=0.01)
    assert np.mean(total <= d.quantile(0.9)) == pytest.approx(0.9, abs=0.005)
    assert PathEnergy(10.0, 0.0).prob_within(9.0) == 0.0 and PathEnergy(10.0, 0.0).prob_within(10.0) == 1.0
    with pytest.raises(ValueError):
        path_energy(mu, s[:2])


class BlobModel:
    """11 J per edge with σ 0.3 J, except edges starting in a risky blob (x in [4, 8], |y − 6| < 1.5 m): 10 J with
    σ 30 J — cheaper on average, far less certain."""

    name = "blob"

    def predict_distribution(self, edges: EdgeBatch) -> tuple[EnergyPrediction, np.ndarray]:
        x, y = edges.poses[:, 0], edges.poses[:, 1]
        risky = (x >= 4.0) & (x <= 8.0) & (np.abs(y - 6.0) < 1.5)
        return EnergyPrediction(np.where(risky, 10.0, 11.0), np.zeros(len(edges))), np.where(risky, 30.0, 0.3)

    def predict(self, edges: EdgeBatch) -> EnergyPrediction:
        return self.predict_distribution(edges)[0]


KW = {"safety": NoSafetyCheck(), "grid": StateGrid(cell=0.25, heading_bins=16), "max_nodes": 100_000}
START, GOAL = np.array([1.5, 6.0, 0.0]), np.array([10.5, 6.0])


@pytest.fixture(scope="module")
def terrain():
    return make_terrain(grid_map(12.0))


def _mean_plan(terrain) -> tuple[PlanResult, PathEnergy]:
    bp = BudgetPlanner(BlobModel(), terrain, battery_j=1e9, confidence=0.95, rho=0.0, **KW)
    res = bp.plan(START, GOAL)
    return res, path_energy(res.energy_net, BlobModel().predict_distribution(
        EdgeBatch(res.poses[:-1], res.primitives, terrain))[1])


def test_loose_budget_gives_the_mean_optimal_path(terrain):
    res, dist = _mean_plan(terrain)
    plain = Planner(BlobModel(), terrain, **KW).plan(START, GOAL)
    assert res.found and res.within_budget is True
    assert res.budget["lambda_chosen"] == 0.0 and res.budget["lambdas_tried"] == [0.0]
    np.testing.assert_array_equal(res.primitives, plain.primitives)
    assert res.predicted_energy == pytest.approx(plain.predicted_energy)
    assert res.energy_quantile == pytest.approx(dist.quantile(0.95))
    assert res.p_within_budget == pytest.approx(1.0)
    risky = (res.poses[:-1, 0] >= 4) & (res.poses[:-1, 0] <= 8) & (np.abs(res.poses[:-1, 1] - 6) < 1.5)
    assert risky.any()  # the mean-optimal path crosses the blob


def test_tight_budget_trades_mean_for_certainty(terrain):
    _, d0 = _mean_plan(terrain)
    budget = d0.mean + 45.0  # the mean path stays within it with P = Φ(45 / σ) < 0.95
    assert d0.prob_within(budget) < 0.95
    bp = BudgetPlanner(BlobModel(), terrain, battery_j=budget, confidence=0.95, rho=0.0, **KW)
    res = bp.plan(START, GOAL)
    assert res.found and res.within_budget is True
    assert res.p_within_budget >= 0.95
    assert res.budget["lambda_chosen"] > 0.0
    assert res.budget["energy_mean_j"] > d0.mean  # paid in expectation …
    assert res.budget["energy_std_j"] < d0.std  # … for certainty
    assert res.energy_quantile <= budget


def test_impossible_budget_is_a_result_with_the_best_quantile(terrain):
    bp = BudgetPlanner(BlobModel(), terrain, battery_j=0.002 * WH, confidence=0.95, hotel_w=5.0, rho=0.0, **KW)
    res = bp.plan(START, GOAL)
    assert res.found and res.within_budget is False
    assert 0.0 <= res.p_within_budget < 1e-6
    assert res.energy_quantile >= res.budget["energy_mean_j"]
    # hotel load: 5 W over 1.375 m / 0.2 m/s per edge, inside the mean
    assert res.budget["hotel_energy_j"] == pytest.approx(5.0 * 6.875 * len(res.primitives))
    assert res.budget["energy_mean_j"] == pytest.approx(res.predicted_energy + res.budget["hotel_energy_j"])
    assert "no path stays within 0.002 Wh" in res.budget["message"]
    # all candidates were tried; the reported one has the least quantile among them
    assert len(res.budget["lambdas_tried"]) == len(bp.lambdas)


def test_budget_keys_round_trip_through_plan_json(terrain):
    bp = BudgetPlanner(BlobModel(), terrain, battery_j=1.0 * WH, confidence=0.9, **KW)
    res = bp.plan(START, GOAL)
    d = res.to_json()
    for k in ("energy_quantile", "p_within_budget", "within_budget"):
        assert k in d
    assert PlanResult.from_json(d).to_json() == d
    plain = Planner(BlobModel(), terrain, **KW).plan(START, GOAL).to_json()
    assert "within_budget" not in plain and "energy_quantile" not in plain


def test_arguments_are_checked(terrain):
    for kw in ({"battery_j": 0.0, "confidence": 0.9}, {"battery_j": 1.0, "confidence": 1.0},
               {"battery_j": 1.0, "confidence": 0.9, "hotel_w": -1.0}):
        with pytest.raises(ValueError):
            BudgetPlanner(BlobModel(), terrain, **kw)
