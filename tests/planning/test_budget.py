"""Battery-aware planning: the path-energy distribution and `BudgetPlanner`'s chance constraint."""

from __future__ import annotations

import numpy as np
import pytest
from planning_support import grid_map, make_terrain
from scipy.stats import norm

from joulepath.features.edges import EdgeBatch
from joulepath.lattice import Lattice, StateGrid
from joulepath.models.base import EnergyPrediction
from joulepath.planning import NoSafetyCheck, Planner
from joulepath.planning.budget import DRIVE_OVERHEAD, NO_OVERHEAD, WH, BudgetPlanner, PathEnergy, path_energy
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
BKW = {**KW, "overhead": NO_OVERHEAD}
START, GOAL = np.array([1.5, 6.0, 0.0]), np.array([10.5, 6.0])


@pytest.fixture(scope="module")
def terrain():
    return make_terrain(grid_map(12.0))


def _mean_plan(terrain) -> tuple[PlanResult, PathEnergy]:
    bp = BudgetPlanner(BlobModel(), terrain, battery_j=1e9, confidence=0.95, rho=0.0, **BKW)
    res = bp.plan(START, GOAL)
    return res, path_energy(res.energy_net, BlobModel().predict_distribution(
        EdgeBatch(res.poses[:-1], res.primitives, terrain))[1])


def test_loose_budget_gives_the_mean_optimal_path(terrain):
    res, dist = _mean_plan(terrain)
    plain = Planner(BlobModel(), terrain, **KW).plan(START, GOAL)
    assert res.found and res.within_budget is True
    assert res.budget["lambda_chosen"] == 0.0 and res.budget["lambdas_tried"][0] == 0.0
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
    bp = BudgetPlanner(BlobModel(), terrain, battery_j=budget, confidence=0.95, rho=0.0, **BKW)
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
    assert res.budget["energy_mean_j"] == pytest.approx(
        res.predicted_energy + res.budget["hotel_energy_j"] + res.budget["drive_overhead_j"])
    # the default continuous-drive overhead: offset per edge plus the turning term (the rover starts straight)
    kappa = np.concatenate([[0.0], Lattice().curvature(res.primitives)])
    expected = DRIVE_OVERHEAD.offset_j * res.primitives.size + DRIVE_OVERHEAD.per_turn_j * np.abs(np.diff(kappa)).sum()
    assert res.budget["drive_overhead_j"] == pytest.approx(expected)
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


# --- the CLI on a 10 m MET problem with the shipped conv1d and its fitted spread (issue 13's done-means) --------


@pytest.fixture(scope="module")
def met_file(tmp_path_factory):
    from joulepath.cli import _register
    from joulepath.terrain import io
    from joulepath.terrain.families import generate

    path = tmp_path_factory.mktemp("met") / "met.npz"
    io.write(generate("met", size=14.0, seed=7), path)
    _register()
    return path


def _plan_cli(met_file, tmp_path, wh: float, extra: tuple[str, ...] = ()) -> dict:
    """The single plan entry of ``plan --battery-wh WH --confidence 0.95`` on the 10 m problem."""
    import json

    from joulepath.cli import run

    out = tmp_path / f"plan-{wh}.json"
    rc = run(["plan", "--terrain", str(met_file), "--start", "2,7,0", "--goal", "12,7", "--model", "conv1d",
              "--battery-wh", str(wh), "--confidence", "0.95", "--out", str(out), *extra])
    assert rc == 0
    (plan,) = json.loads(out.read_text())["plans"]
    return plan


def test_cli_one_wh_on_a_10m_met_problem(met_file, tmp_path):
    e = _plan_cli(met_file, tmp_path, 1.0)
    assert e["found"]
    assert 0.0 <= e["p_within_budget"] <= 1.0
    assert e["energy_quantile"] >= e["budget"]["energy_mean_j"] >= e["predicted_energy"]
    assert e["within_budget"] == (e["energy_quantile"] <= 3600.0)
    assert e["budget"]["hotel_energy_j"] == 0.0


def test_cli_tiny_budget_is_reported_not_within(met_file, tmp_path, capsys):
    e = _plan_cli(met_file, tmp_path, 0.002, ("--hotel-power", "10"))
    assert e["found"] and e["within_budget"] is False
    # a hotel load of 10 W adds 10 W × 6.875 s per edge to the mean
    assert e["budget"]["hotel_energy_j"] == pytest.approx(10.0 * 6.875 * len(e["primitives"]))
    assert e["energy_quantile"] > 0.002 * 3600.0
    assert 0.0 <= e["p_within_budget"] < 0.05
    assert "no path stays within 0.002 Wh" in e["budget"]["message"]
    assert "no path stays within 0.002 Wh" in capsys.readouterr().out


@pytest.mark.parametrize(("args", "needle"), [(["--battery-wh", "-1"], "--battery-wh"),
                                                (["--battery-wh", "1", "--confidence", "1.5"], "--confidence"),
                                                (["--battery-wh", "1", "--hotel-power", "-2"], "--hotel-power")])
def test_cli_budget_options_are_validated(met_file, args, needle, capsys):
    from joulepath.cli import run

    rc = run(["plan", "--terrain", str(met_file), "--start", "2,7,0", "--goal", "12,7", "--model", "conv1d", *args])
    assert rc == 2
    captured = capsys.readouterr()
    assert needle in captured.out + captured.err


def test_an_adapted_model_plans_on_its_posterior(terrain):
    """`AdaptiveEnergyModel` is a `DistributionModel`: after measuring edges that cost 5 J more than predicted, the
    budget planner's expected path energy rises by about 5 J per edge and its σ shrinks towards the noise."""
    from planning_support import ConstantModel

    from joulepath.models.adaptive import AdaptiveEnergyModel

    base = ConstantModel(per_metre=8.0)
    prior = AdaptiveEnergyModel(base, noise_std=1.0, prior_std=2.0)
    adapted = AdaptiveEnergyModel(base, noise_std=1.0, prior_std=2.0)
    edges = EdgeBatch(np.column_stack([np.linspace(2, 9, 30), np.full(30, 6.0), np.zeros(30)]), np.full(30, 4),
                      terrain)
    adapted.update(edges, base.predict(edges).net + 5.0)
    kw = {**BKW, "battery_j": 1e6, "confidence": 0.9, "rho": 0.0}
    a = BudgetPlanner(prior, terrain, **kw).plan(START, GOAL)
    b = BudgetPlanner(adapted, terrain, **kw).plan(START, GOAL)
    assert a.found and b.found
    per_edge_shift = b.budget["energy_mean_j"] / len(b.primitives) - a.budget["energy_mean_j"] / len(a.primitives)
    assert per_edge_shift == pytest.approx(5.0, abs=0.3)
    assert b.budget["energy_std_j"] / np.sqrt(len(b.primitives)) < a.budget["energy_std_j"] / np.sqrt(len(a.primitives))
