"""`Planner`: energy-aware A* over the 9-arc state lattice, generic over the `EnergyModel` and the heuristic.

The pieces are injected, as in Nav2's smac_planner: node expansion (`Lattice` successors, snapped to the
`StateGrid` in lattice mode), traversal cost (any `EnergyModel`, all successors of a node in one ``predict``),
collision checking (`SwathBounds` map-bounds test + a `SafetyCheck`) and the heuristic. The search itself is
`joulepath.planning.search.astar`. See docs/planning.md for the discretisation and the optimality statement.
"""

from __future__ import annotations

import time
from collections.abc import Hashable
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.errors import PlanningError
from joulepath.features.edges import EdgeBatch
from joulepath.lattice import Lattice, StateGrid
from joulepath.models.base import EnergyModel
from joulepath.models.transition import is_transition_aware
from joulepath.planning import edge_cache
from joulepath.planning.collision import FeatureSafetyCheck, SafetyCheck, SwathBounds
from joulepath.planning.edge_cache import EdgeCostCache
from joulepath.planning.heuristics import BoundHeuristic, CostGridHeuristic, Heuristic, make_heuristic
from joulepath.planning.result import PlanResult
from joulepath.planning.search import Successors, astar
from joulepath.planning.terrain_query import height_at
from joulepath.rover import RoverSpec, default_spec
from joulepath.rover.bounds import EnergyBound, wheel_height
from joulepath.terrain.bundle import Terrain

HYBRID_GRID = StateGrid(cell=0.25, heading_bins=32)
"""Default closed-set discretisation of the (default) hybrid mode: 0.25 m cells, 32 heading bins of 11.25°."""

LATTICE_GRID = StateGrid(cell=0.125, heading_bins=32)
"""Default discretisation of lattice mode: 0.125 m cells (1.375 m = 11 cells, so axis-aligned straight edges land
exactly on cell centres) and 32 heading bins of 11.25° (each primitive turns 0, ±2, ±4, ±6 or ±8 bins within
0.05°), which keeps the snapping error of a successor within 0.088 m and 5.6°."""

DEFAULT_MODE = "lattice"
"""Default search mode: the snapped lattice, whose graph is fixed, so the reported guarantee is exact on it."""

DEFAULT_GRID = LATTICE_GRID

DEFAULT_HEURISTIC = "bound"
"""Default heuristic: the physics lower bound with Johnson's potential (`BoundHeuristic`), consistent for
costs clamped to the bound."""

DEFAULT_WEIGHT = 12.0
"""Default ε on the reduced (non-negative) cost: weighted A* with the "bound" heuristic, so ε·b ≈ 32 J/m, above
the 15–25 J/m the learned model predicts on rough ground (below that the search floods: docs/planning.md). The
plan reports the ε it certifies (this one, or the tighter one its lower bound proves) and its gap in joules."""

DEFAULT_BATCH_NODES = 4
"""Default nodes per search step in lattice mode (`Planner.batch_nodes`): the K least-P live non-goal nodes are
expanded with one features + safety + model call, which keeps the raster table and the model in cache between
calls (docs/planning.md, "Batching"); the reported ε and gap stay certified."""

DEFAULT_TOLERANCE = 0.5
"""Goal radius [m]: the goal is reached when the pivot is within this horizontal distance of the goal (x, y)."""

RASTER_MIN_DENSITY = 128.0
"""Least cloud density [points/m² of the height map's valid area] at which the planner uses the raster feature
path (`joulepath.features.raster`); sparser clouds keep the exact path (docs/planning.md, "Edge cost")."""

COSTGRID_CELL = 1.0
"""Coarse cell [m] of the "costgrid" heuristic (Nav2 smac_planner's 2-D heuristic on the model's costs)."""

COSTGRID_HEADINGS = 8
"""Headings of the straight edge sampled through each coarse cell's centre for the "costgrid" heuristic."""

COSTGRID_MARGIN = 4.0
"""The "costgrid" window: the start–goal bounding box grown by this [m] (clipped to the map); outside it H is
the bound heuristic's b·d part."""

CACHE_LIMIT = 400_000
"""Most states whose edge costs a `Planner` keeps across queries (≈ 1 KB each); beyond it the cache is cleared."""

START_KEY = ("start",)
"""The start is its own state, so its exact (unsnapped) pose never shares a cache entry with a cell centre."""


class Planner:
    """A* planner over the state lattice for one terrain and one energy model.

    Parameters
    ----------
    model : EnergyModel
        Supplies edge costs: ``predict(EdgeBatch).net`` [J].
    terrain : Terrain
    heuristic : str or Heuristic
        "bound" (default, `BoundHeuristic`), "costgrid" (`CostGridHeuristic` on the model's own cheapest reduced
        cost per metre through each `COSTGRID_CELL` cell: straight edges at `COSTGRID_HEADINGS` headings, batched,
        cached per planner; not admissible), "zero", "beta", "paper" or any callable
        ``h(poses (n,3), goal (2,), tolerance) -> (n,)``.
    heuristic_constants : dict, path, model or None
        Source of G_up, G_down, beta (see `heuristics.heuristic_constants`); None: the shipped ramp model.
    lattice, spec : Lattice, RoverSpec
    grid : StateGrid or None
        Closed-set discretisation; None: `HYBRID_GRID` in hybrid mode, `LATTICE_GRID` in lattice mode.
    mode : "lattice" or "hybrid"
        "lattice" (default): successor poses are snapped to their cell centre and heading-bin centre, so the
        search graph is fixed and edge costs are exact functions of the discretised state — the mode the
        optimality statements of docs/planning.md are about. "hybrid" (like Hybrid-A*): poses stay continuous,
        so the path is an exact chain of arcs; the grid only detects duplicates (a cheaper arrival in a cell
        replaces its node), edge costs are cached per exact pose, and no guarantee is reported.
    weight : float
        Heuristic weight ε ≥ 1; default `DEFAULT_WEIGHT`. With the "bound" heuristic it multiplies only the
        non-negative part of H (ε on the reduced cost); otherwise P = g + ε·H. 1 is plain A*.
    tolerance : float
        Goal radius [m].
    max_nodes : int
        Expansion budget per query.
    max_reopen : int or None
        Most re-openings per state (None: unlimited). Default 2: with negative downhill costs and the paper
        heuristic (negative on descents) unlimited re-opening can flood a descent (docs/planning.md).
    safety : SafetyCheck or None
        Edge safety check; default `FeatureSafetyCheck` (features' pitch/roll/residual), applied for every model.
    batched : bool
        True: one ``predict`` (and one safety check) per node for all in-bounds successors. False: one call per
        edge (the benchmark's baseline).
    anytime_s : float or None
        Anytime mode (restarting ARA*-style): after the first search at ``weight``, search again with ε lowered
        towards 1 (ε ← 1 + 0.8·(ε − 1): 12 → 9.8 → 8.0 → 6.6 → … → 1), reusing every cached edge cost, until
        this many seconds of the query have passed or a pass proves its path optimal; the plan is the cheapest
        found and the certified lower bound the best of all passes. None (default): one search.
    feature_path : "exact", "raster" or None
        How the search computes the edges' features (`EdgeBatch.feature_path`). None (default): "raster" when the
        terrain's cloud has at least `RASTER_MIN_DENSITY` points per m² (`cloud_density`), else "exact". With
        "raster" the final path's edges are re-predicted on the exact path, so ``predicted_energy`` and the
        per-edge energies keep their definition (the search's own sum is ``stats["search_energy_j"]``).
    clamp : bool or None
        Raise every edge cost to the physics lower bound (`joulepath.rover.bounds`), which makes the "bound"
        heuristic consistent and the certified gap valid. None (default): clamp every model except the simulator
        (`SimulatorModel`, the ground truth the bound was validated on).
    edge_cache : bool, path or None
        The on-disk, cross-process edge-cost cache (`joulepath.planning.edge_cache`; lattice mode only): True for
        the user's cache directory (`edge_cache.cache_dir`), a path for that directory, None/False (default) off.
    batch_nodes : int
        Lattice mode: nodes popped from OPEN per search step, whose successors get features, safety check and
        model cost in one batched call (`expand_batch`; docs/planning.md, "Batching"); default
        `DEFAULT_BATCH_NODES`. 1 is one node per step. Hybrid mode always expands one node per step.
    """

    def __init__(
        self,
        model: EnergyModel,
        terrain: Terrain,
        *,
        heuristic: str | Heuristic = DEFAULT_HEURISTIC,
        heuristic_constants: Any = None,
        lattice: Lattice | None = None,
        spec: RoverSpec | None = None,
        grid: StateGrid | None = None,
        mode: str = DEFAULT_MODE,
        weight: float = DEFAULT_WEIGHT,
        tolerance: float = DEFAULT_TOLERANCE,
        max_nodes: int = 50_000,
        max_reopen: int | None = 2,
        safety: SafetyCheck | None = None,
        batched: bool = True,
        clamp: bool | None = None,
        anytime_s: float | None = None,
        feature_path: str | None = None,
        edge_cache: bool | str | Path | None = None,
        batch_nodes: int = DEFAULT_BATCH_NODES,
    ) -> None:
        if mode not in ("lattice", "hybrid"):
            raise ValueError(f"mode must be 'lattice' or 'hybrid', got {mode!r}")
        self.model = model
        self.terrain = terrain
        self.lattice = lattice or Lattice()
        self.spec = spec or default_spec()
        self.grid = grid if grid is not None else (HYBRID_GRID if mode == "hybrid" else LATTICE_GRID)
        self.mode = mode
        self.weight = float(weight)
        self.tolerance = float(tolerance)
        self.max_nodes = int(max_nodes)
        self.max_reopen = max_reopen
        self.safety: SafetyCheck = safety if safety is not None else FeatureSafetyCheck()
        self.batched = batched
        if int(batch_nodes) < 1:
            raise ValueError(f"batch_nodes must be >= 1, got {batch_nodes}")
        self.batch_nodes = int(batch_nodes)
        # the most an edge moves the pivot towards the goal: the arc (chord ≤ arc) plus the snapping offset
        step = self.lattice.length + (self.grid.cell / np.sqrt(2.0) if mode == "lattice" else 0.0)
        goal_grid = self.grid if mode == "lattice" else None  # lattice goal states: cell × bin centres in the disc
        if heuristic == "costgrid":
            self.heuristic, self.heuristic_origin = _ModelCostGrid(), "model costs per metre on a coarse grid"
        elif isinstance(heuristic, str):
            self.heuristic, self.heuristic_origin = make_heuristic(
                heuristic, terrain.heightmap, heuristic_constants, spec=self.spec, step=step, grid=goal_grid
            )
        else:
            self.heuristic, self.heuristic_origin = heuristic, "given"
        self.energy_bound = EnergyBound.from_spec(self.spec)
        self.lower_bound = BoundHeuristic(
            terrain.heightmap, self.energy_bound, self.spec, step=step, length=self.lattice.length, grid=goal_grid
        )
        """The certificate: admissible for costs ≥ the bound, whatever heuristic orders the search."""
        if clamp is None:
            from joulepath.models.sim import SimulatorModel

            clamp = not isinstance(getattr(model, "base", model), SimulatorModel)
        self.clamp = bool(clamp)
        self.anytime_s = None if anytime_s is None else float(anytime_s)
        self.transition_aware = is_transition_aware(model)
        """Whether states carry their incoming primitive and edges pay for the curvature change (the model is a
        `joulepath.models.transition.TransitionModel`); otherwise every edge is priced from a settled start."""
        self.bounds = SwathBounds(terrain.heightmap, self.lattice, self.spec)
        self._local_ends = self.lattice.end_poses(np.zeros((self.lattice.n, 3)), np.arange(self.lattice.n))
        if feature_path is None:
            feature_path = "raster" if cloud_density(terrain) >= RASTER_MIN_DENSITY else "exact"
        if feature_path not in ("exact", "raster"):
            raise ValueError(f"feature_path must be 'exact' or 'raster', got {feature_path!r}")
        self.feature_path = feature_path
        self.edge_cache = edge_cache
        self._disk: EdgeCostCache | None = None
        self._cache: dict[Hashable, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._cell_cost: np.ndarray | None = None
        self._fingerprint: tuple | None = None
        self._succ_cache: dict[Hashable, Successors] = {}
        self.counters: dict[str, float] = {}
        self._reset_counters()

    @property
    def model_name(self) -> str:
        return str(getattr(self.model, "name", type(self.model).__name__))

    def _reset_counters(self) -> None:
        self.counters = dict.fromkeys(
            ("edges_evaluated", "pruned_off_map", "pruned_unsafe", "pruned_nonfinite", "model_calls", "cache_hits",
             "edges_clamped", "edges_below_bound", "disk_hits"),
            0,
        )
        self.counters.update(model_time_s=0.0, safety_time_s=0.0, heuristic_time_s=0.0, heuristic_edges=0)

    def clear_cache(self) -> None:
        """Forget every cached edge cost, successor set and "costgrid" cell cost (the next query starts cold)."""
        self._fingerprint = None

    # --- injected pieces -------------------------------------------------------------------------------------

    def _cache_key(self, pose: np.ndarray, key: Hashable) -> Hashable:
        """Edge-cost cache key: the state in lattice mode (its pose is the cell centre, a function of the key), the
        exact pose in hybrid mode, so a cached cost is only ever served for the pose it was computed from."""
        key = spatial_key(key)
        if self.mode == "lattice" or key == START_KEY:
            return key
        return (key, tuple(float(v) for v in pose))

    def edge_energies(self, pose: np.ndarray, key: Hashable) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Predicted (E_c (9,), E_r (9,), valid (9,) bool) of all primitives from ``pose``, cached per pose.

        An edge is invalid (pruned) when its swath leaves the map, it fails the safety check, or the model's
        prediction is not finite.
        """
        key = self._cache_key(pose, key)
        hit = self._cached_energies(pose, key)
        if hit is not None:
            return hit
        n = self.lattice.n
        ec, er = np.zeros(n), np.zeros(n)
        valid = np.zeros(n, dtype=bool)
        inside = self.bounds(pose)
        idx = np.flatnonzero(inside)
        self.counters["pruned_off_map"] += n - idx.size
        if idx.size:
            if self.batched:
                c, r, ok = self._evaluate(np.repeat(pose.reshape(1, 3), idx.size, axis=0), idx)
            else:
                parts = [self._evaluate(pose.reshape(1, 3), idx[i : i + 1]) for i in range(idx.size)]
                c, r, ok = (np.concatenate(p) for p in zip(*parts, strict=True))
            ec[idx], er[idx], valid[idx] = c, r, ok
        out = (ec, er, valid)
        self._cache[key] = out
        if self._disk is not None:
            self._disk.put(key, pose, out)
        return out

    def _cached_energies(self, pose: np.ndarray, ckey: Hashable) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The cached (E_c, E_r, valid) for cache key ``ckey`` (memory, then disk; counted), or None."""
        hit = self._cache.get(ckey)
        if hit is not None:
            self.counters["cache_hits"] += 1
            return hit
        if self._disk is not None and (hit := self._disk.get(ckey, pose)) is not None:
            self._cache[ckey] = hit  # served only for the pose it was computed for
            self.counters["disk_hits"] += 1
            return hit
        return None

    def expand_batch(self, poses: list[np.ndarray], keys: list[Hashable]) -> list[Successors]:
        """`expand` of several states (poses: list of (3,), keys: their states) with one safety check and one
        ``predict`` for all their uncached in-bounds primitives (docs/planning.md, "Batching").

        Costs, pruning, clamping, caches and counters are those of `expand` state by state; only the number of
        feature/safety/model calls differs (one per batch instead of one per state). Falls back to `expand` per
        state when ``batched`` is False.
        """
        if not self.batched:
            return [self.expand(p, k) for p, k in zip(poses, keys, strict=True)]
        n = self.lattice.n
        todo: dict[Hashable, tuple[np.ndarray, np.ndarray]] = {}  # cache key -> (pose (3,), in-bounds prims)
        for p, k in zip(poses, keys, strict=True):
            if self.mode == "lattice" and k in self._succ_cache:
                continue
            ck = self._cache_key(p, k)
            if ck in todo or self._cached_energies(p, ck) is not None:
                continue
            idx = np.flatnonzero(self.bounds(p))
            self.counters["pruned_off_map"] += n - idx.size
            todo[ck] = (p, idx)
        if todo:
            sizes = [idx.size for _, idx in todo.values()]
            all_poses = np.concatenate([np.repeat(p.reshape(1, 3), idx.size, axis=0) for p, idx in todo.values()])
            all_prims = np.concatenate([idx for _, idx in todo.values()])
            c, r, ok = (np.zeros(0), np.zeros(0), np.zeros(0, dtype=bool))
            if all_prims.size:
                c, r, ok = self._evaluate(all_poses.reshape(-1, 3), all_prims.astype(np.int64))
            split = np.cumsum(sizes)[:-1]
            for (ck, (p, idx)), ci, ri, oki in zip(todo.items(), np.split(c, split), np.split(r, split),
                                                   np.split(ok, split), strict=True):
                ec, er = np.zeros(n), np.zeros(n)
                valid = np.zeros(n, dtype=bool)
                ec[idx], er[idx], valid[idx] = ci, ri, oki
                self._cache[ck] = (ec, er, valid)
                if self._disk is not None:
                    self._disk.put(ck, p, (ec, er, valid))
        done = {ck: self._cache[ck] for ck in todo}
        return [self.expand(p, k, done.get(self._cache_key(p, k))) for p, k in zip(poses, keys, strict=True)]

    def _evaluate(self, poses: np.ndarray, prims: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Safety check then one ``predict`` for the edges that pass; (E_c, E_r, ok) each (m,)."""
        m = prims.size
        ec, er = np.zeros(m), np.zeros(m)
        ok = np.zeros(m, dtype=bool)
        batch = EdgeBatch(poses, prims, self.terrain, self.lattice, self.spec, feature_path=self.feature_path)
        t0 = time.perf_counter()
        safe = np.asarray(self.safety(batch), dtype=bool).reshape(m)
        t1 = time.perf_counter()
        self.counters["safety_time_s"] += t1 - t0
        self.counters["pruned_unsafe"] += int(m - safe.sum())
        if safe.any():
            sub = batch if safe.all() else batch.subset(safe)
            pred = self.model.predict(sub)
            self.counters["model_time_s"] += time.perf_counter() - t1
            self.counters["model_calls"] += 1
            self.counters["edges_evaluated"] += len(sub)
            c = np.asarray(pred.energy_consumed, dtype=np.float64).reshape(-1)
            r = np.asarray(pred.energy_recovered, dtype=np.float64).reshape(-1)
            if c.shape != (len(sub),) or r.shape != (len(sub),):
                raise ValueError(f"{self.model_name}.predict returned shapes {c.shape}, {r.shape} for {len(sub)} edges")
            finite = np.isfinite(c) & np.isfinite(r)
            self.counters["pruned_nonfinite"] += int((~finite).sum())
            where = np.flatnonzero(safe)
            ec[where], er[where], ok[where] = np.where(finite, c, 0.0), np.where(finite, r, 0.0), finite
        return ec, er, ok

    def expand(self, pose: np.ndarray, key: Hashable, energies: tuple | None = None) -> Successors:
        """Successors of a state (the valid primitives from ``pose``) with their net-energy costs [J].

        ``energies``: the state's (E_c, E_r, valid) just computed by `expand_batch` (None: `edge_energies`).

        With ``clamp`` the cost is max(net, bound), the bound taken between ``pose`` and the successor pose the
        search sees (snapped in lattice mode), so the reduced costs of the searched graph are non-negative.
        """
        if self.mode == "lattice":
            hit = self._succ_cache.get(key)
            if hit is not None:
                self.counters["cache_hits"] += 1
                return hit
        ec, er, valid = energies if energies is not None else self.edge_energies(pose, key)
        idx = np.flatnonzero(valid)
        ends = self._ends(pose, idx)
        keys_arr = self.grid.key(ends)
        poses = self.grid.center(keys_arr) if self.mode == "lattice" else ends
        cost = (ec - er)[idx]
        if idx.size:
            z = wheel_height(self.terrain.heightmap, np.vstack([pose.reshape(1, 3), poses]), self.spec)
            floor = self.energy_bound.net(z[1:] - z[0], self.lattice.length)
            below = cost < floor  # NaN heights (no-data) give a NaN floor: neither counted nor clamped
            self.counters["edges_below_bound"] += int(below.sum())
            if self.clamp:
                self.counters["edges_clamped"] += int(below.sum())
                cost = np.where(below, floor, cost)
        succ = Successors(poses, [tuple(k) for k in keys_arr.tolist()], idx, cost)
        if self.transition_aware:
            succ = self._transition_successors(succ, key)
        if self.mode == "lattice":
            self._succ_cache[key] = succ
        return succ

    # --- transition-aware state (docs/planning.md, "Transitions") ----------------------------------------------

    def _transition_successors(self, succ: Successors, key: Hashable) -> Successors:
        """``succ`` with each successor's key extended by the primitive that reaches it, and the cost of entering
        that primitive from the one ``key`` was reached by (`TransitionModel.transition_energy`, ≥ 0) added.

        The state becomes (cell, heading bin, incoming primitive): up to 9× the states, sharing one set of
        per-edge energies per (cell, heading bin), so the model is not called more often. The start has no
        incoming primitive (a settled start): its edges carry no term, as in the per-edge protocol.
        """
        incoming = incoming_primitive(key)
        prims = np.asarray(succ.primitives, dtype=np.int64)
        cost = np.asarray(succ.costs, dtype=np.float64)
        if incoming is not None and prims.size:
            k = self.lattice.curvature(prims)
            cost = cost + self.model.transition_energy(np.full(prims.size, self.lattice.curvature([incoming])[0]), k)
        keys = [(*k, int(p)) for k, p in zip(succ.keys, prims.tolist(), strict=True)]
        return Successors(succ.poses, keys, succ.primitives, cost)

    def path_transitions(self, primitives: np.ndarray) -> np.ndarray:
        """(k,) transition energy [J] of each edge of a path of ``primitives`` (k,) (0 for the first: a settled
        start; all 0 when the model is not transition-aware)."""
        prims = np.asarray(primitives, dtype=np.int64).reshape(-1)
        out = np.zeros(prims.size)
        if self.transition_aware and prims.size > 1:
            k = self.lattice.curvature(prims)
            out[1:] = self.model.transition_energy(k[:-1], k[1:])
        return out

    def _ends(self, pose: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """(m, 3) end poses of primitives ``idx`` from ``pose``: the precomputed local ends moved to the pose."""
        loc = self._local_ends[idx]
        c, s = np.cos(pose[2]), np.sin(pose[2])
        out = np.empty_like(loc)
        out[:, 0] = pose[0] + c * loc[:, 0] - s * loc[:, 1]
        out[:, 1] = pose[1] + s * loc[:, 0] + c * loc[:, 1]
        out[:, 2] = np.mod(pose[2] + loc[:, 2] + np.pi, 2.0 * np.pi) - np.pi
        return out

    # --- queries ---------------------------------------------------------------------------------------------

    def validate(self, start: np.ndarray, goal: np.ndarray) -> None:
        """Raise `PlanningError` (one line) for a start or goal off the map, or an untraversable start or goal.

        Starts a new query: the counters are reset and the start's cache entries dropped (the start's edges,
        evaluated here, stay cached for the search). The edge costs of lattice states (a function of the state: its
        pose is the cell centre) and of hybrid mode's exact poses stay cached across queries on this planner;
        they are cleared when the model, terrain, features path, grid, mode or clamping changed.
        """
        objects = (self.model, self.terrain, self.safety)  # compared by identity (the objects are kept alive here)
        fingerprint = (objects, (self.feature_path, self.grid, self.mode, self.clamp, self.batched))
        old = self._fingerprint
        same = old is not None and all(a is b for a, b in zip(old[0], objects, strict=True))
        same = same and old[1] == fingerprint[1]
        if not same or len(self._cache) > CACHE_LIMIT:
            self._cache.clear()
            self._succ_cache.clear()
            self._cell_cost = None
            self._fingerprint = fingerprint
            self._disk = None if self.edge_cache in (None, False) else edge_cache.open_for(
                self, None if self.edge_cache is True else self.edge_cache)
        self._cache.pop(START_KEY, None)
        self._succ_cache.pop(START_KEY, None)
        self._reset_counters()
        hm = self.terrain.heightmap
        xmin, ymin, xmax, ymax = hm.bounds
        for what, p in (("start", start), ("goal", goal)):
            if not np.all(np.isfinite(p)):
                raise PlanningError(f"{what} {_fmt(p)} is not finite")
            z = height_at(hm, np.array([p[0]]), np.array([p[1]]))[0]
            if not np.isfinite(z):
                raise PlanningError(
                    f"{what} ({p[0]:.3f}, {p[1]:.3f}) is off the map "
                    f"(x in [{xmin:.3f}, {xmax:.3f}], y in [{ymin:.3f}, {ymax:.3f}] m, or no height data there)"
                )
        _, _, valid = self.edge_energies(start, START_KEY)
        if not valid.any():
            raise PlanningError(
                f"start {_fmt(start)} is untraversable: all {self.lattice.n} primitives from it leave the map "
                "or fail the safety check"
            )
        self._check_goal(goal)

    def _check_goal(self, goal: np.ndarray) -> None:
        """The goal is untraversable when every in-bounds straight edge centred on it (8 headings) is unsafe."""
        yaw = np.arange(8) * (np.pi / 4)
        half = 0.5 * self.lattice.length
        poses = np.stack([goal[0] - half * np.cos(yaw), goal[1] - half * np.sin(yaw), yaw], axis=1)
        prims = np.full(8, self.lattice.n // 2)
        inside = self.bounds.poses_inside(poses, prims)
        if not inside.any():
            return
        batch = EdgeBatch(poses[inside], prims[inside], self.terrain, self.lattice, self.spec)
        if not np.asarray(self.safety(batch), dtype=bool).any():
            raise PlanningError(
                f"goal ({goal[0]:.3f}, {goal[1]:.3f}) is untraversable: no straight edge across it passes the "
                "safety check"
            )

    def plan(self, start: Any, goal: Any) -> PlanResult:
        """Plan from ``start`` (x, y, yaw) to ``goal`` (x, y); "no path" and budget exhaustion are results.

        Raises
        ------
        PlanningError
            Start or goal off the map, untraversable start (no valid primitive) or untraversable goal.
        """
        t0 = time.perf_counter()
        start = np.asarray(start, dtype=np.float64).reshape(3)
        goal = np.asarray(goal, dtype=np.float64).reshape(-1)[:2]
        self.validate(start, goal)
        tol2 = self.tolerance**2

        def is_goal(p: np.ndarray) -> bool:
            return (p[0] - goal[0]) ** 2 + (p[1] - goal[1]) ** 2 <= tol2

        lower = self.lower_bound.prepare(goal, self.tolerance)
        weights = [self.weight]
        if self.anytime_s is not None:
            while weights[-1] > 1.0:
                weights.append(1.0 + 0.8 * (weights[-1] - 1.0) if weights[-1] > 1.1 else 1.0)
        deadline = None if self.anytime_s is None else t0 + self.anytime_s
        out, best_w, lb_best, passes = None, self.weight, -np.inf, []
        expanded = generated = reopened = skipped = 0
        expand_time = 0.0
        for i, w in enumerate(weights):
            run = astar(
                start, START_KEY, self.expand, self._priority_heuristic(start, goal, w), is_goal,
                max_nodes=self.max_nodes, max_reopen=self.max_reopen, lower_bound=lower,
                deadline=deadline if i else None,
                batch=self.batch_nodes if self.mode == "lattice" else 1, expand_many=self.expand_batch,
            )
            passes.append({"weight": w, "reason": run.reason, "nodes_expanded": run.nodes_expanded,
                           "cost_j": float(run.cost) if run.reason == "found" else None})
            expanded += run.nodes_expanded
            generated += run.nodes_generated
            reopened += run.reopened
            skipped += run.reopen_skipped
            expand_time += run.expand_time_s
            if np.isfinite(run.lower_bound) or run.lower_bound == np.inf:
                lb_best = max(lb_best, run.lower_bound)
            if out is None or (run.reason == "found" and (out.reason != "found" or run.cost < out.cost - 1e-9)):
                out, best_w = run, w
            if deadline is not None and time.perf_counter() > deadline:
                break
            if run.reason == "found" and lb_best >= run.cost - 1e-9:
                break  # proven optimal
        out.lower_bound = lb_best if np.isfinite(lb_best) or lb_best == np.inf else out.lower_bound
        if out.reason == "found":
            out.lower_bound = min(out.lower_bound, out.cost)
        out.nodes_expanded, out.nodes_generated = expanded, generated
        out.reopened, out.reopen_skipped, out.expand_time_s = reopened, skipped, expand_time
        found = out.reason == "found"
        chain = out.node_chain
        poses = np.array([out.poses[i] for i in chain]).reshape(-1, 3)
        prims = np.array([out.primitives[i] for i in chain[1:]], dtype=np.int64)
        keys = [START_KEY] + [tuple(k) for k in self.grid.key(poses[1:-1]).tolist()] if prims.size else []
        ckeys = [self._cache_key(p, k) for p, k in zip(poses[:-1], keys, strict=True)]
        ec = np.array([self._cache[k][0][p] for k, p in zip(ckeys, prims, strict=True)], dtype=np.float64)
        er = np.array([self._cache[k][1][p] for k, p in zip(ckeys, prims, strict=True)], dtype=np.float64)
        search_energy = float(np.sum(ec - er))
        exact_unsafe = 0
        if self.feature_path == "raster" and prims.size and self._reads_features():
            ec, er, exact_unsafe = self._exact_energies(poses[:-1], prims)
        transitions = self.path_transitions(prims)
        ec = ec + transitions  # the curvature changes are consumed energy (0 without a transition-aware model)
        search_energy += float(np.sum(transitions))
        # the guarantee (docs/planning.md): exact on the fixed lattice graph for costs ≥ the bound
        certified = found and self.mode == "lattice" and (self.clamp or self.counters["edges_below_bound"] == 0)
        gap = max(out.cost - out.lower_bound, 0.0) if certified else float("nan")
        # a priori ε (the weight) with K > 1 nodes per step only when no improvement was dropped (docs "Batching")
        prior_w = best_w if self.batch_nodes == 1 or self.mode != "lattice" or out.reopen_skipped == 0 else np.inf
        eps = self._epsilon(start, goal, out.cost, out.lower_bound, prior_w) if certified else float("nan")
        stats = {k: (float(v) if isinstance(v, float) else int(v)) for k, v in self.counters.items()}
        stats.update(
            mode=self.mode,
            weight=self.weight,
            weight_used=best_w,
            max_expansions_per_state=out.max_expansions_per_state,
            heuristic_constants=self.heuristic_origin,
            cell_m=self.grid.cell,
            heading_bins=self.grid.heading_bins,
            clamp=self.clamp,
            lower_bound_j=float(out.lower_bound) if np.isfinite(out.lower_bound) else None,
            feature_path=self.feature_path,
            search_energy_j=search_energy,
            transition_aware=self.transition_aware,
            transition_energy_j=float(np.sum(transitions)),
            path_edges_unsafe_exact=int(exact_unsafe),
        )
        if self.anytime_s is not None:
            stats["anytime_passes"] = passes
        if self._disk is not None:
            self._disk.flush()
        return PlanResult(
            model=self.model_name,
            found=found,
            reason=out.reason,
            start=start,
            goal=goal,
            tolerance=self.tolerance,
            poses=poses,
            primitives=prims,
            energy_consumed=ec,
            energy_recovered=er,
            search_cost=out.cost,
            nodes_expanded=out.nodes_expanded,
            nodes_generated=out.nodes_generated,
            reopened=out.reopened,
            reopen_skipped=out.reopen_skipped,
            total_time_s=time.perf_counter() - t0,
            expand_time_s=out.expand_time_s,
            heuristic=getattr(self.heuristic, "name", type(self.heuristic).__name__),
            stats=stats,
            suboptimality_bound=eps,
            gap_j=gap,
        )

    def cost_grid(self, start: np.ndarray, goal: np.ndarray) -> CostGridHeuristic:
        """The "costgrid" heuristic for a query: the model's cheapest reduced cost per metre [J/m] through each
        `COSTGRID_CELL` cell of the start–goal window (`COSTGRID_MARGIN`).

        Per cell, the straight primitive centred on the cell's centre at `COSTGRID_HEADINGS` headings goes through
        the same pruning and model as the search's edges (all cells of the window in batches of 4096 edges); its
        cost, clamped to the bound like the search's, is reduced by Johnson's potential and divided by the arc
        length; the cell keeps the least. Cells with no valid edge cost twice the window's dearest cell. Cell
        costs are cached on the planner across queries; the time goes to ``stats["heuristic_time_s"]``.
        """
        t0 = time.perf_counter()
        hm, cell = self.terrain.heightmap, COSTGRID_CELL
        xmin, ymin, xmax, ymax = hm.bounds
        nx, ny = int(np.floor((xmax - xmin) / cell)) + 1, int(np.floor((ymax - ymin) / cell)) + 1
        if self._cell_cost is None:
            self._cell_cost = np.full((ny, nx), np.nan)
        lo = np.minimum(start[:2], goal[:2]) - COSTGRID_MARGIN
        hi = np.maximum(start[:2], goal[:2]) + COSTGRID_MARGIN
        j0, i0 = (int(v) for v in np.clip(np.floor((lo - (xmin, ymin)) / cell), 0, (nx - 1, ny - 1)))
        j1, i1 = (int(v) for v in np.clip(np.ceil((hi - (xmin, ymin)) / cell), 0, (nx - 1, ny - 1)))
        win = self._cell_cost[i0 : i1 + 1, j0 : j1 + 1]
        todo = np.argwhere(np.isnan(win))
        if todo.size:
            cx = xmin + (j0 + todo[:, 1]) * cell
            cy = ymin + (i0 + todo[:, 0]) * cell
            yaw = np.arange(COSTGRID_HEADINGS) * (2.0 * np.pi / COSTGRID_HEADINGS)
            half = 0.5 * self.lattice.length
            yy = np.tile(yaw, cx.size)
            poses = np.stack([np.repeat(cx, yaw.size) - half * np.cos(yy), np.repeat(cy, yaw.size) - half * np.sin(yy),
                              np.mod(yy + np.pi, 2 * np.pi) - np.pi], axis=1)
            prims = np.full(len(poses), self.lattice.n // 2)
            per_m = np.full(len(poses), np.inf)
            inside = np.flatnonzero(self.bounds.poses_inside(poses, prims))
            saved = dict(self.counters)
            for k in range(0, inside.size, 4096):
                sel = inside[k : k + 4096]
                ec, er, ok = self._evaluate(poses[sel], prims[sel])
                ends = self.lattice.end_poses(poses[sel], prims[sel])
                z0 = wheel_height(hm, poses[sel], self.spec)
                z1 = wheel_height(hm, ends, self.spec)
                net = np.maximum(ec - er, self.energy_bound.net(z1 - z0, self.lattice.length))
                phi = self.lower_bound.potential_factor * self.energy_bound.weight
                red = (net + phi * (z0 - z1)) / self.lattice.length
                per_m[sel] = np.where(ok & np.isfinite(red), red, np.inf)
            edges = int(inside.size)
            self.counters = saved
            self.counters["heuristic_edges"] += edges
            win[todo[:, 0], todo[:, 1]] = per_m.reshape(-1, yaw.size).min(axis=1)
        cost = np.maximum(win, self.lower_bound.per_metre)
        finite = np.isfinite(cost)
        cost = np.where(finite, cost, 2.0 * cost[finite].max() if finite.any() else self.lower_bound.per_metre)
        self.counters["heuristic_time_s"] += time.perf_counter() - t0
        return CostGridHeuristic(cost, np.array([xmin + j0 * cell, ymin + i0 * cell]), cell, self.lower_bound)

    def _reads_features(self) -> bool:
        """Whether the model's costs depend on the features path (the simulator's do not: it drives the map)."""
        from joulepath.models.sim import SimulatorModel

        return not isinstance(getattr(self.model, "base", self.model), SimulatorModel)

    def _exact_energies(self, poses: np.ndarray, prims: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """(E_c (k,), E_r (k,)) [J] of the path's edges from poses (k, 3) re-predicted on the exact features path in
        one batch, and how many of them the exact safety check rejects (counted, the energies kept)."""
        batch = EdgeBatch(poses, prims, self.terrain, self.lattice, self.spec, feature_path="exact")
        unsafe = int((~np.asarray(self.safety(batch), dtype=bool).reshape(-1)).sum())
        pred = self.model.predict(batch)
        ec = np.asarray(pred.energy_consumed, dtype=np.float64).reshape(-1)
        er = np.asarray(pred.energy_recovered, dtype=np.float64).reshape(-1)
        return ec, er, unsafe

    def _epsilon(self, start: np.ndarray, goal: np.ndarray, cost: float, lower: float, weight: float) -> float:
        """Certified factor ε on the reduced cost: the least of the weight (a priori, for the "bound" heuristic)
        and (C + Δ) / (L + Δ) with L the certified lower bound and Δ = φ(start) − min φ over goal states
        (a posteriori, for any heuristic); NaN when neither applies."""
        lb = self.lower_bound
        delta = float(lb.potential(start.reshape(1, 3))[0]) - lb.potential_factor * lb.bound.weight * lb.goal_height(
            goal, self.tolerance
        )
        post = (cost + delta) / (lower + delta) if lower + delta > 0 else float("inf")
        heur = self.heuristic
        prior = weight * heur.weight if type(heur) is BoundHeuristic else np.inf
        eps = max(min(prior, post), 1.0)
        return eps if np.isfinite(eps) else float("nan")

    def _priority_heuristic(self, start: np.ndarray, goal: np.ndarray, weight: float):  # noqa: ANN202 - closure
        """``h(poses (m, 3)) -> (m,)`` that orders the search: ε = ``weight`` on the reduced part for
        `BoundHeuristic` and "costgrid", ε·H for any other heuristic."""
        heur = self.heuristic
        if isinstance(heur, _ModelCostGrid):
            return self.cost_grid(start, goal).with_weight(weight).prepare(goal, self.tolerance)
        if isinstance(heur, BoundHeuristic):
            return heur.with_weight(weight * heur.weight).prepare(goal, self.tolerance)
        prepare = getattr(heur, "prepare", None)
        if callable(prepare):
            base = prepare(goal, self.tolerance)
        else:
            def base(p: np.ndarray) -> np.ndarray:
                return heur(p, goal, self.tolerance)

        def h(p: np.ndarray) -> np.ndarray:
            v = base(p)
            return v if weight == 1.0 else weight * v

        return h


class _ModelCostGrid:
    """Marker for the "costgrid" heuristic, built per query by `Planner.cost_grid`."""

    name = "costgrid"


def cloud_density(terrain: Terrain) -> float:
    """Points per m² [1/m²] of ``terrain``'s cloud over the height map's valid (finite) area; 0 without a cloud."""
    cloud = getattr(terrain, "cloud", None)
    hm = terrain.heightmap
    area = float(np.isfinite(hm.z).sum()) * hm.resolution**2
    return len(cloud) / area if cloud is not None and area > 0 else 0.0


def spatial_key(key: Hashable) -> Hashable:
    """The (cell, heading bin) part of a state key: a transition-aware state's key without its incoming primitive
    (edge energies from a pose do not depend on how it was reached)."""
    return key[:3] if isinstance(key, tuple) and len(key) == 4 else key


def incoming_primitive(key: Hashable) -> int | None:
    """The primitive a transition-aware state was reached by, or None (the start, or a per-edge state)."""
    return int(key[3]) if isinstance(key, tuple) and len(key) == 4 else None


def _fmt(p: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.3f}" for v in np.asarray(p).reshape(-1)) + ")"
