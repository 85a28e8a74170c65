"""`PlanResult`: what one planning query returns (found or not), with search statistics."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

REASONS = ("found", "no_path", "budget_exhausted")


@dataclass
class PlanResult:
    """One planning query's outcome. ``found`` is False for "no_path" and "budget_exhausted" (not exceptions).

    Attributes
    ----------
    model : str
        Name of the energy model that supplied edge costs.
    found : bool
    reason : str
        "found", "no_path" (the reachable graph was exhausted) or "budget_exhausted" (``max_nodes`` expansions).
    start : (3,) float
        Requested start pose.
    goal : (2,) float
        Requested goal (x, y) [m].
    tolerance : float
        Goal radius [m]: the goal is reached when the pivot is within it.
    poses : (k+1, 3) float
        Path poses, start first (start pose then one pose per edge end); (0, 3) when not found.
    primitives : (k,) int
        Primitive id of each edge; edge i starts at ``poses[i]``.
    energy_consumed, energy_recovered : (k,) float
        Predicted E_c, E_r [J] of each edge (from the edge's start pose ``poses[i]``).
    search_cost : float
        g of the goal node [J] (equals ``predicted_energy`` in lattice mode).
    nodes_expanded, nodes_generated, reopened, reopen_skipped : int
    total_time_s : float
        Wall time of the whole query [s].
    expand_time_s : float
        Time spent expanding nodes (model calls, checks, heuristic, heap) [s].
    heuristic : str
    """

    model: str
    found: bool
    reason: str
    start: np.ndarray
    goal: np.ndarray
    tolerance: float
    poses: np.ndarray
    primitives: np.ndarray
    energy_consumed: np.ndarray
    energy_recovered: np.ndarray
    search_cost: float
    nodes_expanded: int
    nodes_generated: int
    reopened: int
    reopen_skipped: int
    total_time_s: float
    expand_time_s: float
    heuristic: str = ""
    stats: dict[str, Any] = field(default_factory=dict)
    suboptimality_bound: float = float("nan")
    """ε: the found path's *reduced* cost (net energy + φ(start) − φ(goal state), φ the `BoundHeuristic` potential,
    non-negative for costs ≥ the bound) is ≤ ε × the optimum's, on the lattice graph; NaN: no such guarantee."""
    gap_j: float = float("nan")
    """Found cost minus the certified lower bound on the optimum [J] (raw, clamped costs); NaN: not certified."""

    @property
    def energy_net(self) -> np.ndarray:
        """(k,) predicted net energy E_c − E_r per edge [J]."""
        return self.energy_consumed - self.energy_recovered

    @property
    def predicted_energy(self) -> float:
        """Total predicted net energy of the path [J] (NaN when not found)."""
        return float(np.sum(self.energy_net)) if self.found else float("nan")

    @property
    def node_time_s(self) -> float:
        """Average time per expanded node [s] (expansion time / nodes expanded; 0 if none)."""
        return self.expand_time_s / self.nodes_expanded if self.nodes_expanded else 0.0

    @property
    def length(self) -> float:
        """Path length [m] (edges × primitive length is not assumed; sums the chords of ``poses``)."""
        if len(self.poses) < 2:
            return 0.0
        return float(np.sum(np.hypot(*np.diff(self.poses[:, :2], axis=0).T)))

    def to_dict(self) -> dict[str, Any]:
        """The plan.json entry of issue 5 (plus a few extra statistics)."""
        d: dict[str, Any] = {
            "model": self.model,
            "found": bool(self.found),
            "reason": self.reason,
            "poses": np.round(self.poses, 6).tolist(),
            "primitives": [int(p) for p in self.primitives],
            "edges": [
                {"energy_consumed": float(c), "energy_recovered": float(r)}
                for c, r in zip(self.energy_consumed, self.energy_recovered, strict=True)
            ],
            "predicted_energy": _num(self.predicted_energy),
            "nodes_expanded": int(self.nodes_expanded),
            "node_time_s": float(self.node_time_s),
            "total_time_s": float(self.total_time_s),
            "heuristic": self.heuristic,
            "start": [float(v) for v in self.start],
            "goal": [float(v) for v in self.goal],
            "tolerance": float(self.tolerance),
            "nodes_generated": int(self.nodes_generated),
            "reopened": int(self.reopened),
            "reopen_skipped": int(self.reopen_skipped),
            "search_cost": _num(self.search_cost),
        }
        d.update(self.stats)
        d["suboptimality_bound"] = _num(self.suboptimality_bound)
        d["gap_j"] = _num(self.gap_j)
        return d


def _num(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None
