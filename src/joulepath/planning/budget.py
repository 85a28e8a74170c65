"""Battery-aware planning: the path energy as a distribution, and the least expected energy within a budget.

A path of k edges costs E = Σ_i (net_i + o_i + W·t_i), net_i ~ N(μ_i, σ_i²) the model's predictive distribution
of the edge driven alone (`joulepath.models.uncertainty`), o_i ~ N(a + c·|κ_i − κ_{i−1}|, τ²) the `DriveOverhead`
of driving it as part of one continuous path (steering motor, transitions between arcs: what the battery pays on
top of the per-edge energies the models learn), W the hotel (avionics) load [W] and t_i = arc length / speed the
edge's driving time [s]. Edge errors along one path may be correlated (the same ground, the same model bias): the
path variance uses an AR(1) correlation ρ^|i−j| between the model errors of edges i and j (ρ measured on held-out
drives, `benchmarks/budget.py`; ρ = 0 is independence, ρ = 1 full correlation, where σ_E = Σσ_i). `PathEnergy`
gives its mean, quantile and P(E ≤ B) under that Gaussian.

`BudgetPlanner` answers: the least expected energy among paths with P(E ≤ B) ≥ P (a chance constraint). Neither
the quantile nor the constraint adds up edge by edge, so it runs the lattice `Planner` on the additive surrogate
cost μ_i + a + W·t_i + λ·σ_i for an increasing sweep λ ∈ {0, z/2, z, 2z}·(z = Φ⁻¹(P)), evaluates each found path's
distribution exactly, and keeps the cheapest (in expectation) that satisfies the constraint. Every λ is searched
(the planner's default ε = 12 is greedy, so a larger λ sometimes finds a path cheaper even in expectation).
Guarantee (docs/battery.md): the answer is the best of the swept candidates, not proven optimal; when the λ = 0
path meets the constraint, the answer's expected energy is within that search's own certificate (ε, gap) of the
expected-energy optimum over all lattice paths (up to the overhead's turning term, which the search does not see).
With full correlation (ρ = 1) the surrogate at λ = z *is* the P-quantile (less the turning term), so that
candidate minimises the quantile up to the planner's ε. No candidate meeting the constraint is a result:
``within_budget`` False, the candidate with the least P-quantile, and a one-line ``budget["message"]``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Hashable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.stats import norm

from joulepath.features.edges import EdgeBatch
from joulepath.lattice import Lattice
from joulepath.models.base import EnergyPrediction
from joulepath.models.uncertainty import DistributionModel
from joulepath.planning.heuristics import BoundHeuristic
from joulepath.planning.planner import Planner
from joulepath.planning.result import PlanResult
from joulepath.rover import default_spec
from joulepath.terrain.bundle import Terrain

WH = 3600.0
"""Joules per watt-hour."""

DEFAULT_RHO = 0.0
"""Correlation of consecutive edges' residuals used when the model's spread does not state one."""

LAMBDA_STEPS = (0.0, 0.5, 1.0, 2.0)
"""The sweep of the surrogate weight λ, in units of z = Φ⁻¹(P) (at least 1, so P ≤ 0.5 still trades variance)."""


@dataclass(frozen=True)
class DriveOverhead:
    """Energy [J] an edge costs on top of its per-edge (driven alone) energy when driven within a continuous path:
    o_i ~ N(offset + per_turn·|κ_i − κ_{i−1}|, std²), κ_{−1} = 0 (the rover starts straight).

    `DRIVE_OVERHEAD` holds the values measured by ``benchmarks/budget.py`` (closed-loop drives of planned paths
    on held-out MET against their edges driven alone); `NO_OVERHEAD` plans on per-edge energies only.
    """

    offset_j: float = 0.0
    per_turn_j: float = 0.0
    """J per m⁻¹ of curvature change between consecutive edges."""
    std_j: float = 0.0

    def means(self, curvatures: np.ndarray) -> np.ndarray:
        """(k,) expected overhead [J] of each edge of a path with edge curvatures ``curvatures`` (k,) [1/m]."""
        k = np.asarray(curvatures, dtype=np.float64).reshape(-1)
        dk = np.abs(np.diff(np.concatenate([[0.0], k])))
        return self.offset_j + self.per_turn_j * dk


NO_OVERHEAD = DriveOverhead()
DRIVE_OVERHEAD = DriveOverhead(offset_j=2.75, per_turn_j=4.09, std_j=5.32)
"""Measured by ``benchmarks/budget.py`` on 127 edges of 20 closed-loop drives of planned paths on held-out MET
(`benchmarks/results/budget.json`, ``drive_overhead``): the steering motor and the transitions between arcs add
6.2 J per edge on average to the per-edge energy (about 20 %), residual spread 5.3 J, uncorrelated between
consecutive edges (lag-1 correlation −0.08). See docs/battery.md."""


@dataclass(frozen=True)
class PathEnergy:
    """Gaussian distribution of a path's energy [J]: driving (net) plus hotel load.

    Attributes
    ----------
    mean : float
        Expected energy [J], hotel included.
    std : float
        Standard deviation [J].
    hotel : float
        Hotel energy W·Σt_i [J] (deterministic, inside ``mean``).
    """

    mean: float
    std: float
    hotel: float = 0.0

    def quantile(self, p: float) -> float:
        """Energy [J] the path stays within with probability ``p``."""
        return float(self.mean + norm.ppf(p) * self.std) if self.std > 0 else float(self.mean)

    def prob_within(self, budget: float) -> float:
        """P(E ≤ budget) in [0, 1]."""
        if self.std > 0:
            return float(norm.cdf((budget - self.mean) / self.std))
        return 1.0 if self.mean <= budget else 0.0


def path_energy(means: np.ndarray, stds: np.ndarray, *, rho: float = 0.0, hotel: float = 0.0,
                curvatures: np.ndarray | None = None, overhead: DriveOverhead = NO_OVERHEAD) -> PathEnergy:
    """Distribution of Σ edges' net energy + drive overhead + ``hotel`` [J].

    Parameters
    ----------
    means, stds : (k,) float
        Per-edge net-energy mean and standard deviation [J].
    rho : float
        AR(1) correlation of edges i, j: ρ^|i−j| (0: independent; 1: fully correlated).
    hotel : float
        Deterministic hotel energy of the whole path [J].
    curvatures : (k,) float or None
        Edge curvatures [1/m], for the overhead's turning term (None: no turning term).
    overhead : DriveOverhead
        Continuous-drive overhead per edge (independent between edges); default none.
    """
    mu = np.asarray(means, dtype=np.float64).reshape(-1)
    s = np.asarray(stds, dtype=np.float64).reshape(-1)
    if mu.shape != s.shape:
        raise ValueError(f"means {mu.shape} and stds {s.shape} differ")
    if not -1.0 < rho <= 1.0:
        raise ValueError(f"rho must be in (-1, 1], got {rho}")
    lag = np.abs(np.subtract.outer(np.arange(s.size), np.arange(s.size)))
    var = float(s @ (rho**lag) @ s) if s.size else 0.0
    o = overhead.means(np.zeros(s.size) if curvatures is None else curvatures)
    var += s.size * overhead.std_j**2
    return PathEnergy(mean=float(mu.sum() + o.sum() + hotel), std=math.sqrt(max(var, 0.0)), hotel=float(hotel))


class _Surrogate:
    """The `EnergyModel` the lattice planner searches with: E_c + W·t + λ·σ (E_r unchanged), recording each edge's
    raw prediction and σ by (start pose, primitive)."""

    def __init__(self, model: DistributionModel, hotel_edge_j: float, lam: float,
                 record: dict[Hashable, tuple[float, float, float]]) -> None:
        self.model, self.hotel_edge_j, self.lam, self.record = model, hotel_edge_j, lam, record
        self.name = getattr(model, "name", type(model).__name__)

    def predict(self, edges: EdgeBatch) -> EnergyPrediction:
        pred, std = self.model.predict_distribution(edges)
        c = np.asarray(pred.energy_consumed, dtype=np.float64)
        r = np.asarray(pred.energy_recovered, dtype=np.float64)
        s = np.asarray(std, dtype=np.float64)
        for p, k, ci, ri, si in zip(edges.poses, edges.primitives, c, r, s, strict=True):
            self.record[_key(p, k)] = (float(ci), float(ri), float(si))
        return EnergyPrediction(c + self.hotel_edge_j + self.lam * s, r)


class _FixedCostPlanner(Planner):
    """A `Planner` whose every edge costs ``fixed_j`` ≥ 0 [J] more than its model's net energy (hotel load, drive
    overhead): the physics bound, its clamp and the "bound" heuristic are raised by the same per-edge constant
    (`EnergyBound` slack − fixed_j), so the heuristic stays consistent and knows that every remaining edge pays it —
    without it the search floods the lattice as soon as the hotel load dominates."""

    def __init__(self, model: Any, terrain: Terrain, *, fixed_j: float, **kwargs: Any) -> None:
        super().__init__(model, terrain, **kwargs)
        if fixed_j > 0:
            bound = dataclasses.replace(self.energy_bound, slack_j=self.energy_bound.slack_j - float(fixed_j))
            self.energy_bound = bound
            self.lower_bound = dataclasses.replace(self.lower_bound, bound=bound)
            if isinstance(self.heuristic, BoundHeuristic):
                self.heuristic = dataclasses.replace(self.heuristic, bound=bound)


def _key(pose: np.ndarray, prim: int) -> Hashable:
    return (*(round(float(v), 9) for v in pose), int(prim))


class BudgetPlanner:
    """Least expected energy among lattice paths with P(energy ≤ battery) ≥ confidence (module docstring).

    Parameters
    ----------
    model : DistributionModel
        ``predict_distribution(edges) -> (EnergyPrediction, std (n,) [J])`` (`UncertainEnergyModel`,
        `AdaptiveEnergyModel`).
    terrain : Terrain
    battery_j : float
        Budget B [J] (> 0).
    confidence : float
        P in (0, 1).
    hotel_w : float
        Hotel load W ≥ 0 [W], paid over the driving time (arc length / speed per edge).
    rho : float or None
        Edge-residual correlation (AR(1)); None: the model's spread's ``edge_correlation`` if it has one, else
        `DEFAULT_RHO`.
    speed : float or None
        Driving speed [m/s]; None: the rover spec's.
    overhead : DriveOverhead
        Continuous-drive overhead per edge; default `DRIVE_OVERHEAD` (measured), `NO_OVERHEAD` for per-edge
        energies only.
    lambdas : sequence of float or None
        Surrogate weights λ to sweep, in absolute units (J per J of σ); None: `LAMBDA_STEPS` × max(z, 1).
    **planner_kwargs
        Passed to every `Planner` (heuristic, weight, mode, grid, max_nodes, spec, …).
    """

    def __init__(self, model: DistributionModel, terrain: Terrain, *, battery_j: float, confidence: float,
                 hotel_w: float = 0.0, rho: float | None = None, speed: float | None = None,
                 lambdas: Sequence[float] | None = None, overhead: DriveOverhead | None = None,
                 **planner_kwargs: Any) -> None:
        if not (battery_j > 0 and math.isfinite(battery_j)):
            raise ValueError(f"battery_j must be > 0, got {battery_j}")
        if not 0.0 < confidence < 1.0:
            raise ValueError(f"confidence must be in (0, 1), got {confidence}")
        if not (hotel_w >= 0 and math.isfinite(hotel_w)):
            raise ValueError(f"hotel_w must be ≥ 0, got {hotel_w}")
        self.model = model
        self.terrain = terrain
        self.battery_j = float(battery_j)
        self.confidence = float(confidence)
        self.hotel_w = float(hotel_w)
        if rho is None:
            rho = getattr(getattr(model, "spread", None), "edge_correlation", DEFAULT_RHO)
        self.rho = float(rho)
        self.planner_kwargs = planner_kwargs
        z = float(norm.ppf(self.confidence))
        self.lambdas = tuple(float(v) for v in lambdas) if lambdas is not None else tuple(
            dict.fromkeys(s * max(z, 1.0) for s in LAMBDA_STEPS))
        self._speed = speed
        self.overhead = DRIVE_OVERHEAD if overhead is None else overhead

    @property
    def edge_time_s(self) -> float:
        """Driving time of one edge [s]: arc length / speed."""

        spec = self.planner_kwargs.get("spec") or default_spec()
        lattice = self.planner_kwargs.get("lattice") or Lattice()
        speed = self._speed if self._speed is not None else spec.control.speed
        return float(lattice.length) / float(speed)

    def plan(self, start: Any, goal: Any) -> PlanResult:
        """The chosen plan, with ``energy_quantile``, ``p_within_budget``, ``within_budget`` and ``budget`` set.

        Raises `PlanningError` as `Planner.plan` does (start or goal off the map or untraversable).
        """
        record: dict[Hashable, tuple[float, float, float]] = {}
        cands: list[tuple[PlanResult, PathEnergy, float]] = []
        last: PlanResult | None = None
        edge_t = self.edge_time_s
        for lam in self.lambdas:
            fixed = self.hotel_w * edge_t + max(self.overhead.offset_j, 0.0)
            planner = _FixedCostPlanner(_Surrogate(self.model, fixed, lam, record), self.terrain, fixed_j=fixed,
                                        **self.planner_kwargs)
            res = planner.plan(start, goal)
            last = res
            if not res.found:
                if lam == self.lambdas[0]:
                    break  # the mean-cost search found nothing: no other λ will
                continue
            raw = np.array([record[_key(p, k)] for p, k in zip(res.poses[:-1], res.primitives, strict=True)])
            raw = raw.reshape(-1, 3)
            res = dataclasses.replace(res, energy_consumed=raw[:, 0], energy_recovered=raw[:, 1],
                                      stats={**res.stats, "budget_lambda": lam})
            dist = path_energy(raw[:, 0] - raw[:, 1], raw[:, 2], rho=self.rho,
                               hotel=self.hotel_w * edge_t * len(res.primitives),
                               curvatures=planner.lattice.curvature(res.primitives), overhead=self.overhead)
            cands.append((res, dist, lam))
        info: dict[str, Any] = {"battery_j": self.battery_j, "confidence": self.confidence, "hotel_w": self.hotel_w,
                                "edge_correlation": self.rho, "lambdas_tried": [c[2] for c in cands],
                                "objective": "least expected energy s.t. P(E <= battery) >= confidence"}
        if not cands:
            assert last is not None
            info["message"] = f"no path found ({last.reason}): the budget cannot be assessed"
            return dataclasses.replace(last, within_budget=False, budget=info)
        ok = [c for c in cands if c[1].prob_within(self.battery_j) >= self.confidence]
        if ok:
            res, dist, lam = min(ok, key=lambda c: c[1].mean)
        else:
            res, dist, lam = min(cands, key=lambda c: c[1].quantile(self.confidence))
        q = dist.quantile(self.confidence)
        lattice = self.planner_kwargs.get("lattice") or Lattice()
        overhead_j = float(np.sum(self.overhead.means(lattice.curvature(res.primitives))))
        info.update(energy_mean_j=dist.mean, energy_std_j=dist.std, hotel_energy_j=dist.hotel,
                    drive_overhead_j=overhead_j,
                    driving_time_s=edge_t * len(res.primitives), lambda_chosen=lam)
        if not ok:
            info["message"] = (f"no path stays within {self.battery_j / WH:.4g} Wh at P = {self.confidence:g}: "
                               f"the best found needs {q / WH:.4g} Wh ({q:.1f} J) at that confidence")
        return dataclasses.replace(res, energy_quantile=q, p_within_budget=dist.prob_within(self.battery_j),
                                   within_budget=bool(ok), budget=info)
