"""`PlanResult`: what one planning query returns (found or not), with search statistics, and its simulator
verification (`PlanVerification`) — the one plan record, written to and read from plan.json (`PlanResult.to_json`,
`PlanResult.from_json`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

REASONS = ("found", "no_path", "budget_exhausted")


DRIVEN_KEYS = ("status", "energy", "energy_consumed", "energy_recovered", "per_edge", "goal_miss_m",
               "cross_track_rms_m", "cross_track_max_m", "duration_s", "approach_energy")
"""Keys of plan.json's ``"driven"`` record (`joulepath.sim.simulator.PathDriveResult.to_json`)."""


@dataclass
class PlanVerification:
    """Simulator energies of a plan (`joulepath.planning.verify.verify_plan`): per edge, and driven.

    Attributes
    ----------
    energy_consumed, energy_recovered : (k,) float
        *Per-edge* real E_c, E_r [J]: each edge driven alone from its nominal start pose (wheel motors only).
    status : (k,) object
        ``"ok"`` or the simulator's fault name per edge.
    end_poses : (k, 3) float
        Achieved end pose of each edge (NaN when read back from plan.json, which does not store them).
    driven : dict or None
        The *driven* record: the whole path in one closed-loop drive (`Simulator.drive_path`), keys
        `DRIVEN_KEYS`: ``status`` (``"ok"`` or the first fault), ``energy`` (net [J], wheels and steering motor,
        up to the fault for a faulted drive), ``energy_consumed``, ``energy_recovered`` [J], ``per_edge`` (k,)
        [J], ``goal_miss_m``, ``cross_track_rms_m``, ``cross_track_max_m`` [m], ``duration_s`` [s]. None when
        not driven. Use `driven_energy` for a total: it is NaN unless the drive completed.
    """

    energy_consumed: np.ndarray
    energy_recovered: np.ndarray
    status: np.ndarray
    end_poses: np.ndarray
    driven: dict[str, Any] | None = field(default=None)

    @property
    def energy_net(self) -> np.ndarray:
        """(k,) real net energy per edge [J]."""
        return self.energy_consumed - self.energy_recovered

    @property
    def real_energy(self) -> float:
        """Total real net energy [J]: sum over the edges."""
        return float(np.sum(self.energy_net))

    @property
    def faults(self) -> int:
        """Number of edges whose simulation faulted."""
        return int(np.sum(self.status != "ok"))

    @property
    def ok(self) -> np.ndarray:
        """(k,) bool: the edge's simulation did not fault."""
        return np.asarray(self.status == "ok", dtype=bool)

    @property
    def driven_status(self) -> str | None:
        """``"ok"``, the driven drive's fault name, or None when the path was not driven."""
        d = self.driven
        return None if not isinstance(d, Mapping) or "status" not in d else str(d["status"])

    @property
    def driven_complete(self) -> bool:
        """Whether the whole path was driven closed-loop without a fault (only then is `driven_energy` a total)."""
        return self.driven_status == "ok"

    @property
    def driven_energy(self) -> float:
        """Net energy [J] of the whole path driven closed-loop (wheels and steering motor); NaN when the path was
        not driven or the drive faulted (its energy up to the fault stays in ``driven["energy"]``, never a total)."""
        if not self.driven_complete:
            return math.nan
        return _float(self.driven.get("energy"))  # type: ignore[union-attr]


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
    verification: PlanVerification | None = None
    """Simulator check of the edges (`verify_plan`); None when not verified."""
    problem: str = ""
    """Label of the start–goal problem (plans with the same label solve the same problem); "" for none."""
    meta: dict[str, Any] = field(default_factory=dict)
    """JSON-ready facts about the run that produced the plan, written after the plan's own keys (Table II:
    ``terrain``, ``distance``, ``settings``)."""
    suboptimality_bound: float = float("nan")
    """ε: the found path's *reduced* cost (net energy + φ(start) − φ(goal state), φ the `BoundHeuristic` potential,
    non-negative for costs ≥ the bound) is ≤ ε × the optimum's, on the lattice graph; NaN: no such guarantee."""
    gap_j: float = float("nan")
    """Found cost minus the certified lower bound on the optimum [J] (raw, clamped costs); NaN: not certified."""
    energy_quantile: float = float("nan")
    """Battery budget (`joulepath.planning.budget`): the path's energy [J] at the requested confidence P (hotel
    load included); NaN without a budget."""
    p_within_budget: float = float("nan")
    """P(path energy ≤ battery budget) in [0, 1]; NaN without a budget."""
    within_budget: bool | None = None
    """p_within_budget ≥ P; None when no budget was asked (then the budget keys are not written)."""
    budget: dict[str, Any] = field(default_factory=dict)
    """The budget query and the path's distribution (battery_j, confidence, hotel_w, energy_mean_j,
    energy_std_j, …, and a one-line ``message`` when not within budget)."""

    @property
    def energy_net(self) -> np.ndarray:
        """(k,) predicted net energy E_c − E_r per edge [J]."""
        return self.energy_consumed - self.energy_recovered

    @property
    def predicted_energy(self) -> float:
        """Total predicted net energy of the path [J] (NaN when not found)."""
        return float(np.sum(self.energy_net)) if self.found else float("nan")

    @property
    def real_energy(self) -> float:
        """Total real (simulator) net energy of the path [J]; NaN when not found or not verified."""
        if not self.found or self.verification is None:
            return math.nan
        return self.verification.real_energy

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
        """The plan's own keys of its plan.json entry (issue 5, plus search statistics); see `to_json`."""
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
        if self.within_budget is not None:
            d["energy_quantile"] = _num(self.energy_quantile)
            d["p_within_budget"] = _num(self.p_within_budget)
            d["within_budget"] = bool(self.within_budget)
            d["budget"] = self.budget
        return d

    def to_json(self) -> dict[str, Any]:
        """The plan.json entry: `to_dict`'s keys, then the verification (per edge ``real_energy_consumed``,
        ``real_energy_recovered``, ``real_status``; ``real_energy`` [J], ``real_faults``, and ``driven`` when the
        path was driven closed-loop), then ``problem`` (when set) and `meta`."""
        d = self.to_dict()
        v = self.verification
        if v is not None:
            for e, c, r, s in zip(d["edges"], v.energy_consumed, v.energy_recovered, v.status, strict=True):
                e["real_energy_consumed"] = float(c)
                e["real_energy_recovered"] = float(r)
                e["real_status"] = str(s)
            d["real_energy"] = v.real_energy
            d["real_faults"] = v.faults
            if v.driven is not None:
                d["driven"] = _json_numbers(v.driven)
        if self.problem:
            d["problem"] = self.problem
        d.update(self.meta)
        return d

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> PlanResult:
        """A `PlanResult` from a plan.json entry (`to_json`); ``to_json(from_json(d)) == d`` for such entries.

        Lenient with hand-written entries: missing statistics are 0, a missing ``reason`` is "found" or
        "no_path", missing start/goal are NaN. Keys `to_dict` adds from ``stats`` and unknown keys go back into
        ``stats``; keys named like a field of this class with a default are read into that field; ``terrain``,
        ``distance`` and ``settings`` go into `meta`. Files written before the closed-loop drive hold a
        ``"continuous"`` record instead of ``"driven"``; it is read as the driven record (`_driven_record`).
        """
        d = dict(d)
        edges = list(d.pop("edges", None) or [])
        prims = np.asarray(d.pop("primitives", None) or [], dtype=np.int64).reshape(-1)
        found = bool(d.pop("found", len(prims) > 0))
        nodes = int(d.pop("nodes_expanded", 0) or 0)
        node_time = float(d.pop("node_time_s", 0.0) or 0.0)
        kw: dict[str, Any] = {
            "model": str(d.pop("model", "model")),
            "found": found,
            "reason": str(d.pop("reason", "found" if found else "no_path")),
            "start": _floats(d.pop("start", None), 3),
            "goal": _floats(d.pop("goal", None), 2),
            "tolerance": _float(d.pop("tolerance", None)),
            "poses": np.asarray(d.pop("poses", None) or [], dtype=np.float64).reshape(-1, 3),
            "primitives": prims,
            "energy_consumed": np.array([e["energy_consumed"] for e in edges], dtype=np.float64),
            "energy_recovered": np.array([e["energy_recovered"] for e in edges], dtype=np.float64),
            "search_cost": _float(d.pop("search_cost", None)),
            "nodes_expanded": nodes,
            "nodes_generated": int(d.pop("nodes_generated", 0) or 0),
            "reopened": int(d.pop("reopened", 0) or 0),
            "reopen_skipped": int(d.pop("reopen_skipped", 0) or 0),
            "total_time_s": float(d.pop("total_time_s", 0.0) or 0.0),
            "expand_time_s": _product(node_time, nodes),
            "heuristic": str(d.pop("heuristic", "") or ""),
            "problem": str(d.pop("problem", "") or ""),
        }
        d.pop("predicted_energy", None)  # derived from the edges
        real_keys = ("real_energy", "real_faults", "driven", "continuous")
        verified = bool(edges) and all("real_energy_consumed" in e for e in edges) or (
            not edges and "real_energy" in d)
        if verified:
            kw["verification"] = PlanVerification(
                energy_consumed=np.array([e["real_energy_consumed"] for e in edges], dtype=np.float64),
                energy_recovered=np.array([e["real_energy_recovered"] for e in edges], dtype=np.float64),
                status=np.array([str(e.get("real_status", "ok")) for e in edges], dtype=object),
                end_poses=np.full((len(edges), 3), np.nan),
                driven=_driven_record(d),
            )
        for k in real_keys:
            d.pop(k, None)
        defaults = {f.name: f.default for f in fields(cls)}
        own = set(defaults) - set(kw) - {"stats", "meta", "verification"}
        for k in own & set(d):
            v = d.pop(k)
            kw[k] = _float(v) if isinstance(defaults[k], float) else v  # NaN was written as null
        kw["meta"] = {k: d.pop(k) for k in META_KEYS if k in d}
        kw["stats"] = d
        return cls(**kw)


META_KEYS = ("terrain", "distance", "settings")
"""plan.json keys that `PlanResult.from_json` reads into `PlanResult.meta` (what Table II writes per problem)."""


def _driven_record(d: Mapping[str, Any]) -> dict[str, Any] | None:
    """The ``"driven"`` record of a plan.json entry; an old ``"continuous"`` record (``real_energy``,
    ``edge_energy``, ``goal_error_m``, …) translated to `DRIVEN_KEYS`, what it did not measure NaN; None if
    neither."""
    rec = d.get("driven")
    if isinstance(rec, Mapping):
        return {k: (math.nan if v is None and k in DRIVEN_KEYS else v) for k, v in rec.items()}
    old = d.get("continuous")
    if not isinstance(old, Mapping):
        return None
    return {
        "status": str(old.get("status", "ok")),
        "energy": _float(old.get("real_energy")),
        "energy_consumed": _float(old.get("energy_consumed")),
        "energy_recovered": _float(old.get("energy_recovered")),
        "per_edge": [float(v) for v in old.get("edge_energy") or []],
        "goal_miss_m": _float(old.get("goal_error_m")),
        "cross_track_rms_m": math.nan,
        "cross_track_max_m": math.nan,
        "duration_s": math.nan,
    }


def _json_numbers(rec: Mapping[str, Any]) -> dict[str, Any]:
    """``rec`` with non-finite floats as None (plan.json is strict JSON; a new drive never has any)."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in rec.items()}


def _floats(v: Any, n: int) -> np.ndarray:
    return np.full(n, np.nan) if v is None else np.asarray(v, dtype=np.float64).reshape(n)


def _float(v: Any) -> float:
    return math.nan if v is None else float(v)


def _product(per: float, n: int) -> float:
    """``per * n``, nudged by an ulp where needed so that ``result / n == per`` (plan.json stores the node time,
    `PlanResult` the expansion time)."""
    total = per * n
    if n:
        for cand in (total, math.nextafter(total, math.inf), math.nextafter(total, -math.inf)):
            if cand / n == per:
                return cand
    return total


def _num(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None
