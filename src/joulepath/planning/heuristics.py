"""Pluggable A* heuristics: an estimate H [J] of the net energy still needed from a pose to the goal.

A heuristic is any callable ``h(poses (n, 3), goal (2,), tolerance) -> (n,) float [J]``. Distances are measured
to the goal *disc* (radius ``tolerance``), not its centre, so every heuristic here is ≤ 0 on goal states (0 for
zero, beta and paper; the potential part of `BoundHeuristic` where a goal state lies above the disc's lowest
point) — needed for the optimality argument in docs/planning.md.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from joulepath.errors import ModelFileError
from joulepath.lattice import ARC_LENGTH, StateGrid
from joulepath.planning.terrain_query import height_at
from joulepath.rover import RoverSpec, default_spec
from joulepath.rover.bounds import EnergyBound, wheel_height
from joulepath.terrain.heightmap import HeightMap

PAPER_CONSTANTS = {"G_up": 6.13, "G_down": 1.18, "beta": 1.90}
"""The paper's constants for the real MARCEL [J/m per degree, J/m per degree, J/m]; only a last-resort fallback."""


class Heuristic(Protocol):
    """Estimate of the remaining net energy [J].

    A heuristic may also offer ``prepare(goal, tolerance) -> callable(poses) -> (n,)``, which the planner calls
    once per query to precompute what depends only on the goal.
    """

    name: str

    def __call__(self, poses: np.ndarray, goal: np.ndarray, tolerance: float) -> np.ndarray: ...


def disc_distance(poses: np.ndarray, goal: np.ndarray, tolerance: float) -> np.ndarray:
    """(n,) horizontal distance [m] from poses (n, 3) to the goal disc of radius ``tolerance`` around goal (2,)."""
    d = np.hypot(poses[:, 0] - goal[0], poses[:, 1] - goal[1])
    return np.maximum(d - tolerance, 0.0)


@dataclass(frozen=True)
class ZeroHeuristic:
    """H = 0: A* becomes Dijkstra's algorithm (uniform-cost search)."""

    name: str = "zero"

    def __call__(self, poses: np.ndarray, goal: np.ndarray, tolerance: float) -> np.ndarray:
        return np.zeros(np.asarray(poses).reshape(-1, 3).shape[0])


@dataclass(frozen=True)
class BetaHeuristic:
    """H = β·d: flat-ground cost per metre ``beta`` [J/m] times the horizontal distance d [m] to the goal disc."""

    beta: float
    name: str = "beta"

    def __call__(self, poses: np.ndarray, goal: np.ndarray, tolerance: float) -> np.ndarray:
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        return self.beta * disc_distance(poses, goal, tolerance)


@dataclass(frozen=True)
class PaperHeuristic:
    """The paper's eq. (5): H = (G·θ + β)·d.

    θ [degrees] is the inclination of the straight line from the node to the goal, ``atan2(z_goal − z_node, d_h)``
    with heights from ``heightmap`` at the node's pivot and at the goal centre and d_h the horizontal distance;
    G = ``G_up`` when θ > 0 and ``G_down`` when θ < 0 (both given as positive magnitudes, so the downhill term is
    negative and H < 0 on descents steeper than β/G_down degrees). d [m] is the length of that straight line from
    the node to the goal disc: the 3-D line length scaled by ``max(d_h − tolerance, 0) / d_h``.
    """

    G_up: float
    G_down: float
    beta: float
    heightmap: HeightMap
    name: str = "paper"

    def __call__(self, poses: np.ndarray, goal: np.ndarray, tolerance: float) -> np.ndarray:
        return self.prepare(goal, tolerance)(poses)

    def prepare(self, goal: np.ndarray, tolerance: float):  # noqa: ANN201 - returns a closure
        """``h(poses (n, 3)) -> (n,)`` for this goal, with the goal's height looked up once."""
        gx, gy = float(goal[0]), float(goal[1])
        z_goal = float(height_at(self.heightmap, np.array([gx]), np.array([gy]))[0])
        hm, g_up, g_down, beta, tol = self.heightmap, self.G_up, self.G_down, self.beta, float(tolerance)

        def h(poses: np.ndarray) -> np.ndarray:
            poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
            dh = np.hypot(poses[:, 0] - gx, poses[:, 1] - gy)
            dz = z_goal - height_at(hm, poses[:, 0], poses[:, 1])
            dz[~np.isfinite(dz)] = 0.0
            theta = np.degrees(np.arctan2(dz, dh))
            g = np.where(theta > 0, g_up, g_down)
            with np.errstate(invalid="ignore", divide="ignore"):
                scale = np.where(dh > 0, np.maximum(dh - tol, 0.0) / dh, 0.0)
            return (g * theta + beta) * (np.hypot(dh, dz) * scale)

        return h


@dataclass(frozen=True)
class BoundHeuristic:
    """Physics lower bound on the net energy to the goal, with Johnson's potential for the ε-weighting.

    Every edge u → v whose cost c is ≥ the bound (costs clamped to it) has c ≥ G(m·g·Δz) with Δz = z̄(v) − z̄(u)
    (z̄ = `joulepath.rover.bounds.wheel_height`) and G(w) = max(η_regen·(w + D), a·(w + D)) − s, the convex
    minorant of `EnergyBound.net` (a = r/η_motor, D the dissipation floor of one arc, s the slack). G + s is
    sublinear, so n edges that end ≥ z_goal (the least z̄ of any goal state) cost at least

        h_n(u) = max(η_regen·(X + n·D), a·(X + n·D)) − n·s,   X = m·g·(z_goal − z̄(u)),

    and an edge moves the pivot at most ``step`` towards the goal disc, so a path from u has n ≥ d(u)/step edges
    (d the horizontal distance to the disc; n relaxed to a real number, so that h is continuous in d) and one from
    a state in the disc either stops there (cost 0) or has n ≥ 1. The heuristic is the least of these,
    h(u) = min over admissible n of h_n(u) (convex and piecewise linear in n: the least sits at the bound on n or
    at the kink n = −X/D): the optimum of a relaxation in which every edge is replaced by its bound, so
    h(u) ≤ c(u, v) + h(v) for every bounded edge (consistent, hence admissible) and h ≤ 0 on goal states.

    Uphill and on the level it is the potential bound a·X + b·d (b = (a·D − s)/step); on a descent it knows that
    a drop is recovered at η_regen, not at a: descending 2 m over 11 m (Table II's p029), h is 266 J above
    a·X + b·d.

    ``weight`` ε inflates only the distance part: H = h + (ε − 1)·b·d. Under Johnson's reweighting (φ = a·m·g·z̄,
    reduced cost c + φ(u) − φ(v) ≥ 0) both h_red = h + φ(u) − φ_goal and b·d ≤ h_red are consistent, so
    H_red = h_red + (ε − 1)·b·d ≤ ε·h*_red and H_red(u) ≤ ε·c_red(u, v) + H_red(v): weighted A* on the reduced,
    non-negative costs, whose reduced path cost is ≤ ε × the optimum's, with or without re-opening. The descent
    term of h is deliberately not inflated: ε × "a drop still to be paid for" made the search dive into any
    basin below the goal first (a flood of 20,000 expansions on Table II's p037).

    ``grid`` (lattice mode: every goal state is a cell centre × heading-bin centre inside the disc) makes z_goal
    the least z̄ over exactly those states; without it z_goal is the least map height within tolerance + the
    wheels' reach of the goal (any continuous pose).
    """

    heightmap: HeightMap
    bound: EnergyBound
    spec: RoverSpec
    step: float = ARC_LENGTH
    length: float = ARC_LENGTH
    weight: float = 1.0
    name: str = "bound"
    grid: StateGrid | None = None

    def __post_init__(self) -> None:
        if self.bound.reduced_floor(self.length) < 0:
            raise ValueError("bound slack exceeds the reduced floor: the potential cannot make edges non-negative")

    @classmethod
    def for_rover(cls, heightmap: HeightMap, spec: RoverSpec | None = None, *, step: float = ARC_LENGTH,
                  length: float = ARC_LENGTH, weight: float = 1.0, grid: StateGrid | None = None) -> BoundHeuristic:
        """The heuristic for ``spec``'s validated bound; ``length`` [m] is the primitives' arc length."""
        spec = spec or default_spec()
        return cls(heightmap, EnergyBound.from_spec(spec), spec, float(step), float(length), float(weight),
                   grid=grid)

    @property
    def per_metre(self) -> float:
        """b [J/m]: the least reduced cost per metre of progress towards the goal."""
        return self.bound.reduced_floor(self.length) / self.step

    @property
    def potential_factor(self) -> float:
        """a: the potential is a·m·g·z̄ [J]."""
        return self.bound.max_potential_factor

    def potential(self, poses: np.ndarray) -> np.ndarray:
        """(n,) potential φ = a·m·g·z̄ [J] of poses (n, 3)."""
        return self.potential_factor * self.bound.weight * wheel_height(self.heightmap, poses, self.spec)

    def goal_height(self, goal: np.ndarray, tolerance: float) -> float:
        """Least z̄ [m] of any goal state: a pose whose pivot is within ``tolerance`` of ``goal`` (2,).

        With ``grid``: exactly over the lattice's goal states (cell centres inside the disc × every heading-bin
        centre; NaN heights count as the map's lowest). Otherwise, or when no cell centre lies in the disc: the
        least map height within tolerance + the wheels' reach.
        """
        hm = self.heightmap
        if self.grid is not None:
            c, tol = self.grid.cell, float(tolerance)
            ix = np.arange(np.floor((goal[0] - tol) / c) - 1, np.ceil((goal[0] + tol) / c) + 2, dtype=np.int64)
            iy = np.arange(np.floor((goal[1] - tol) / c) - 1, np.ceil((goal[1] + tol) / c) + 2, dtype=np.int64)
            xx, yy = np.meshgrid(ix, iy, indexing="ij")
            cells = np.stack([xx.reshape(-1), yy.reshape(-1)], axis=1)
            inside = np.hypot(cells[:, 0] * c - goal[0], cells[:, 1] * c - goal[1]) ** 2 <= tol**2
            cells = cells[inside]
            if cells.size:
                bins = np.arange(self.grid.heading_bins, dtype=np.int64)
                keys = np.column_stack([np.repeat(cells, bins.size, axis=0), np.tile(bins, len(cells))])
                z = wheel_height(hm, self.grid.center(keys), self.spec)
                return float(np.min(np.where(np.isfinite(z), z, np.nanmin(hm.z))))
        g = self.spec.geometry
        reach = float(tolerance) + float(np.hypot(0.5 * g.wheelbase, 0.5 * g.track)) + hm.resolution * np.sqrt(2)
        x, y = hm.x, hm.y
        jx = np.flatnonzero(np.abs(x - goal[0]) <= reach)
        iy = np.flatnonzero(np.abs(y - goal[1]) <= reach)
        zz = hm.z[np.ix_(iy, jx)]
        near = np.hypot(x[jx][None, :] - goal[0], y[iy][:, None] - goal[1]) <= reach
        vals = zz[near & np.isfinite(zz)]
        return float(vals.min()) if vals.size else float(np.nanmin(hm.z))

    def __call__(self, poses: np.ndarray, goal: np.ndarray, tolerance: float) -> np.ndarray:
        return self.prepare(goal, tolerance)(poses)

    def prepare(self, goal: np.ndarray, tolerance: float):  # noqa: ANN201 - returns a closure
        """``h(poses (n, 3)) -> (n,)`` [J] for this goal (ε = ``weight``); NaN heights count as the map's lowest."""
        gx, gy, tol = float(goal[0]), float(goal[1]), float(tolerance)
        bnd = self.bound
        z_goal = self.goal_height(goal, tolerance)
        z_low = float(np.nanmin(self.heightmap.z))
        a, rho, s = self.potential_factor, bnd.eta_regen, bnd.slack_j
        diss = float(bnd.dissipation(self.length))
        step, eps, b = self.step, self.weight, self.per_metre
        hm, spec = self.heightmap, self.spec

        def h_n(x: np.ndarray, n: np.ndarray) -> np.ndarray:
            w = x + n * diss
            return np.maximum(rho * w, a * w) - n * s

        def h(poses: np.ndarray) -> np.ndarray:
            poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
            d = np.maximum(np.hypot(poses[:, 0] - gx, poses[:, 1] - gy) - tol, 0.0)
            z = wheel_height(hm, poses, spec)
            z = np.where(np.isfinite(z), z, z_low)
            x = bnd.weight * (z_goal - z)
            n0 = np.where(d > 0, d / step, 1.0)  # edges left: ≥ d/step (relaxed to a real number), ≥ 1 to move on
            kink = np.maximum(-x / diss, n0)  # h_n is convex, piecewise linear in n: least at n0 or at the kink
            best = np.minimum(h_n(x, n0), h_n(x, kink))
            best = np.where(d > 0, best, np.minimum(best, 0.0))  # in the disc the path may stop here (cost 0)
            return best + (eps - 1.0) * b * d

        return h

    def prepare_potential(self, goal: np.ndarray, tolerance: float):  # noqa: ANN201 - returns a closure
        """``p(poses (n, 3)) -> (n,)`` [J]: the potential part φ_goal − φ(u) alone (NaN heights: the map's lowest)."""
        aw = self.potential_factor * self.bound.weight
        phi_goal = aw * self.goal_height(goal, tolerance)
        z_low = float(np.nanmin(self.heightmap.z))
        hm, spec = self.heightmap, self.spec

        def p(poses: np.ndarray) -> np.ndarray:
            z = wheel_height(hm, np.asarray(poses, dtype=np.float64).reshape(-1, 3), spec)
            return phi_goal - aw * np.where(np.isfinite(z), z, z_low)

        return p

    def with_weight(self, weight: float) -> BoundHeuristic:
        """The same heuristic with ε = ``weight`` on its reduced part."""
        return replace(self, weight=float(weight))


def heuristic_constants(source: Any = None) -> tuple[dict[str, float], str]:
    """The paper heuristic's constants ``{"G_up", "G_down", "beta"}`` and a description of where they came from.

    ``source`` may be a dict with those keys, a RampModel JSON path (top-level keys or a ``"heuristic"`` object),
    an object with a ``heuristic`` / ``heuristic_`` attribute (dict or attributes), or None: the shipped ``ramp``
    model's fitted constants, falling back to the paper's values (reported as such) when no ramp model ships.
    """
    if source is None:
        try:
            from joulepath.models import load_model

            model = load_model("ramp")
        except Exception:  # no shipped ramp model yet: the caller sees the fallback in the description
            return dict(PAPER_CONSTANTS), "paper constants (no fitted ramp model available)"
        return heuristic_constants(model)[0], "shipped ramp model"
    if isinstance(source, (str, Path)):
        path = Path(source)
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ModelFileError(f"{path}: cannot read heuristic constants ({exc})") from exc
        return _constants_from(data.get("heuristic", data), str(path)), str(path)
    if isinstance(source, dict):
        return _constants_from(source.get("heuristic", source), "dict"), "given"
    for attr in ("heuristic_", "heuristic", "heuristic_constants_"):
        value = getattr(source, attr, None)
        if isinstance(value, dict) or all(hasattr(value, k) for k in ("G_up", "G_down", "beta")):
            name = getattr(source, "name", type(source).__name__)
            return _constants_from(value, name), f"model {name}"
    raise ModelFileError(f"{type(source).__name__}: has no heuristic constants (G_up, G_down, beta)")


def _constants_from(value: Any, where: str) -> dict[str, float]:
    get = value.get if isinstance(value, dict) else lambda k: getattr(value, k, None)
    out = {}
    for key in ("G_up", "G_down", "beta"):
        v = get(key)
        if v is None or not np.isfinite(float(v)):
            raise ModelFileError(f"{where}: heuristic constant {key!r} missing or not finite")
        out[key] = float(v)
    return out


def make_heuristic(
    name: str, heightmap: HeightMap, constants: Any = None, *, spec: RoverSpec | None = None,
    step: float = ARC_LENGTH, grid: StateGrid | None = None,
) -> tuple[ZeroHeuristic | BetaHeuristic | PaperHeuristic | BoundHeuristic, str]:
    """Heuristic ``name`` ("bound", "zero", "beta" or "paper") on ``heightmap`` and where its constants came from.

    ``spec``, ``step`` (the most an edge moves the pivot [m]) and ``grid`` (lattice mode's goal states) only
    matter for "bound".
    """
    if name == "zero":
        return ZeroHeuristic(), "none"
    if name == "bound":
        return BoundHeuristic.for_rover(heightmap, spec, step=step, grid=grid), "physics bound (rover spec)"
    c, origin = heuristic_constants(constants)
    if name == "beta":
        return BetaHeuristic(beta=c["beta"]), origin
    if name == "paper":
        return PaperHeuristic(G_up=c["G_up"], G_down=c["G_down"], beta=c["beta"], heightmap=heightmap), origin
    raise ValueError(f"unknown heuristic {name!r}; choose bound, zero, beta or paper")


@dataclass(frozen=True, eq=False)
class CostGridHeuristic:
    """Nav2 smac_planner's 2-D heuristic on energy: a backward Dijkstra from the goal over coarse cells of reduced
    cost per metre, plus Johnson's potential.

    H(u) = ε·max(D(u), b·d(u)) + a·m·g·(z_goal − z̄(u)) where D is the least Σ ½(c_i + c_j)·|ij| [J] over 8-connected
    paths of cell centres from u's cell (bilinear between centres) to a cell whose centre is within the goal disc
    (+ half a cell diagonal), c [J/m] the per-cell reduced cost per metre, b·d and the potential as in
    `BoundHeuristic` (``potential``, whose own ε is ignored). H = potential part on goal states (d = 0).

    With c = the model's cheapest reduced cost per metre through the cell (the planner samples it) H is **not
    admissible**: it is the model's estimate, not a bound; the plan's certificate (``suboptimality_bound``,
    ``gap_j``) comes from the separate admissible `BoundHeuristic`, whatever orders the search. With c = b
    everywhere D is b × the 8-connected grid distance, which exceeds the straight-line distance by up to 8 %:
    no tighter than `BoundHeuristic`, and not admissible either without that factor and a cell's offset.

    Attributes
    ----------
    cost : (ny, nx) float
        Reduced cost per metre [J/m] of each coarse cell (finite, ≥ 0).
    origin : (2,) float
        (x, y) [m] of the centre of cell (0, 0); cell (i, j) is centred at origin + (j, i)·cell.
    cell : float
        Coarse cell size [m].
    potential : BoundHeuristic
        Supplies b, the potential and z_goal.
    weight : float
        ε on the non-negative part.
    """

    cost: np.ndarray
    origin: np.ndarray
    cell: float
    potential: BoundHeuristic
    weight: float = 1.0
    name: str = "costgrid"

    def __call__(self, poses: np.ndarray, goal: np.ndarray, tolerance: float) -> np.ndarray:
        return self.prepare(goal, tolerance)(poses)

    def distances(self, goal: np.ndarray, tolerance: float) -> np.ndarray:
        """(ny, nx) D [J]: least 8-connected cost from each cell centre to the goal cells (inf where unreachable)."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import dijkstra

        c = np.asarray(self.cost, dtype=np.float64)
        ny, nx = c.shape
        idx = np.arange(ny * nx).reshape(ny, nx)
        rows, cols, w = [], [], []
        for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
            a = idx[max(0, -di) : ny - max(0, di), max(0, -dj) : nx - max(0, dj)]
            b = idx[max(0, di) : ny + min(0, di) or None, max(0, dj) : nx + min(0, dj) or None]
            ca = c.reshape(-1)[a.reshape(-1)]
            cb = c.reshape(-1)[b.reshape(-1)]
            rows.append(a.reshape(-1))
            cols.append(b.reshape(-1))
            w.append(0.5 * (ca + cb) * self.cell * np.hypot(di, dj) + 1e-12)
        r, k, wt = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
        graph = coo_matrix((wt, (r, k)), shape=(ny * nx, ny * nx)).tocsr()
        yy, xx = np.meshgrid(self.origin[1] + np.arange(ny) * self.cell, self.origin[0] + np.arange(nx) * self.cell,
                             indexing="ij")
        dgoal = np.hypot(xx - goal[0], yy - goal[1])
        src = np.flatnonzero(dgoal.reshape(-1) <= float(tolerance) + self.cell / np.sqrt(2.0))
        if src.size == 0:
            src = np.array([int(np.argmin(dgoal))])
        d = dijkstra(graph, directed=False, indices=src, min_only=True)
        return d.reshape(ny, nx)

    def prepare(self, goal: np.ndarray, tolerance: float):  # noqa: ANN201 - returns a closure
        """``h(poses (n, 3)) -> (n,)`` [J] for this goal: one Dijkstra, then bilinear look-ups."""
        dist = self.distances(goal, tolerance)
        finite = np.isfinite(dist)
        dist = np.where(finite, dist, np.max(dist[finite]) if finite.any() else 0.0)
        ny, nx = dist.shape
        pot = self.potential.prepare_potential(goal, tolerance)
        b, eps, cell, (x0, y0) = self.potential.per_metre, self.weight, self.cell, self.origin
        gx, gy, tol = float(goal[0]), float(goal[1]), float(tolerance)

        def h(poses: np.ndarray) -> np.ndarray:
            poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
            d = np.maximum(np.hypot(poses[:, 0] - gx, poses[:, 1] - gy) - tol, 0.0)
            fx = np.clip((poses[:, 0] - x0) / cell, 0.0, nx - 1.0)
            fy = np.clip((poses[:, 1] - y0) / cell, 0.0, ny - 1.0)
            j0 = np.minimum(fx.astype(np.int64), max(nx - 2, 0))
            i0 = np.minimum(fy.astype(np.int64), max(ny - 2, 0))
            tx, ty = fx - j0, fy - i0
            j1, i1 = np.minimum(j0 + 1, nx - 1), np.minimum(i0 + 1, ny - 1)
            dv = ((1 - tx) * (1 - ty) * dist[i0, j0] + tx * (1 - ty) * dist[i0, j1] + (1 - tx) * ty * dist[i1, j0]
                  + tx * ty * dist[i1, j1])
            return np.where(d > 0, eps * np.maximum(dv, b * d), 0.0) + pot(poses)

        return h

    def with_weight(self, weight: float) -> CostGridHeuristic:
        """The same heuristic with ε = ``weight`` on its non-negative part."""
        return replace(self, weight=float(weight))
