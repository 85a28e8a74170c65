"""Planner speed: node expansion time per model, problems/s and peak memory on a 40 m map.

Measured in one run on the same terrain and the same seeded problems:
  * each model with batched expansion (the 9 successors of a node: one safety check + one ``predict``);
  * baseline: the same searches with one safety check + one ``predict`` per edge (``Planner(batched=False)``),
    which expands the same nodes in the same order, so the node-time ratio is the batching speed-up;
  * the node time split into features / safety check, model forward pass and the rest (search, heap, heuristic);
  * peak Python memory of one query (tracemalloc, in a separate pass so it does not slow the timing).

Models: the shipped ``conv1d`` and ``ramp`` when installed; otherwise a Conv1D of the paper's architecture with
weights from a 1-epoch fit on synthetic grids (timing does not depend on the weights) and a RampModel with
steady-state coefficients of the 25 kg rover. ``sim`` (DynSim) runs on a few nodes only (``--sim-nodes``).

    .venv/bin/python benchmarks/planner.py [--quick]

Prints the figures and writes benchmarks/results/planner.json.

``--feature-path exact|raster`` forces the planner's features path (default: its density rule) for the
before/after node-time split.

``--range`` measures search at range instead (issue 9), on a 44 m map: expansions, wall time (cold, and warm: the
query repeated on the same planner, whose edge-cost cache then serves it), node-time split and cost per problem
against straight-line distance (5, 15, 30, 50 m) for conv1d and ramp with the searches of `VARIANTS` (the
default, the default on exact features, "costgrid" at ε = 2 and 1.5), optionally the pre-issue-9 default (hybrid
mode, paper heuristic, plain A*; ``--baseline-nodes 0`` skips it), and, on the small problems, each variant's cost
against the exact optimum of the same lattice graph (A* with ε = 1 and unlimited re-opening, whose certified gap is
0) with its empirical ε on the reduced cost. Writes benchmarks/results/planner_range.json.

``--cache`` measures the on-disk edge-cost cache (`joulepath.planning.edge_cache`), Table II style: one 40 m map
(``--family``, default quarry, seed ``--seed``), ``--problems`` seeded 3–12 m queries split in two halves. Per
model, in one run and a fresh temporary cache directory: (1) the first half without any cache, (2) the first half
with the cache, cold (pays hashing and writing), (3) the same queries by a *new* planner on the warm cache (what a
second process sees), (4) the second half — other queries on the same map — by a new planner on the cache the
first half left, against (5) the second half without a cache, and (6) re-plans from the second pose of each
first-half path (what a mission does after driving an edge or two) on the warm cache, against (7) without one.
Every cached run must give the uncached run's
paths and costs exactly (checked). Writes benchmarks/results/planner_cache.json.

``--batching`` measures cross-node batching (`Planner.batch_nodes`, docs/planning.md "Batching") in one run: the
14 m problem of issue 9 (met, 30 m, seed 5, (6, 6, 0) → (18, 14)) and a 47 m utias problem (44 m map, seed 1,
(5, 5, 0) → (38, 38)), generated as ``joulepath terrain generate`` does, with conv1d at K = ``--batch-k``
(default 1,2,4,8): expansions, wall time, features + safety / model / rest ms per node, node time, cost, ε and gap;
then each K on the same problems with ε = 1 and a budget of ``--flood-nodes`` (default 3000; 0 skips): a search
that floods, so the per-node split is a steady-state figure over thousands of nodes, not the default search's
few dozen.
Writes benchmarks/results/planner_batching.json.

``--density`` compares the raster and exact features paths against cloud density (the planner's
`RASTER_MIN_DENSITY` rule); writes benchmarks/results/planner_density.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
import tracemalloc
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from joulepath.errors import ModelFileError
from joulepath.models import Conv1DEnergyModel, RampModel, SimulatorModel, load_model
from joulepath.models.ramp import Heuristic, RampCoefficients
from joulepath.planning import Planner
from joulepath.planning.problems import sample_problems
from joulepath.rover import default_spec
from joulepath.terrain import Terrain, sample_cloud
from joulepath.terrain.families import generate

OUT = Path(__file__).parent / "results" / "planner.json"
OUT_RANGE = Path(__file__).parent / "results" / "planner_range.json"
OUT_CACHE = Path(__file__).parent / "results" / "planner_cache.json"
BASELINE = {"heuristic": "paper", "mode": "hybrid", "weight": 1.0}
"""The planner's defaults before issue 9 (hybrid mode, paper heuristic, plain A*)."""


def models() -> dict[str, tuple[object, str]]:
    """Name → (model, where it came from)."""
    out: dict[str, tuple[object, str]] = {}
    spec = default_spec()  # given to every model so none re-reads marcel.toml per predict
    try:
        out["conv1d"] = (load_model("conv1d", spec=spec), "shipped")
    except ModelFileError:
        rng = np.random.default_rng(0)
        g = rng.normal(0.0, 0.05, (512, 32, 8)).astype(np.float32)
        m = Conv1DEnergyModel(epochs=1, seed=0).fit(g, 30 + 200 * g[:, :16].mean(axis=(1, 2)), np.full(512, 1.0))
        out["conv1d"] = (m, "untrained stand-in (1 epoch on synthetic grids; paper architecture)")
    try:
        out["ramp"] = (load_model("ramp", spec=spec), "shipped")
    except ModelFileError:
        r = RampModel(spec=spec)
        r.coef_ = RampCoefficients(a_g=245.25, a_rr=4.905, a_k=0.5, s=2.0)
        r.heuristic_ = Heuristic(G_up=6.13, G_down=1.18, beta=1.90)
        out["ramp"] = (r, "stand-in (steady-state coefficients of the 25 kg rover)")
    out["sim"] = (SimulatorModel(spec=spec), "MuJoCo")
    return out


def best_of(planner: Planner, problems: list, repeat: int) -> dict[str, float]:
    """The run with the lowest node time out of ``repeat`` identical runs (the machine's cores are shared)."""
    runs = [run_queries(planner, problems) for _ in range(max(repeat, 1))]
    return min(runs, key=lambda r: r["node_time_ms"])


def run_queries(planner: Planner, problems: list) -> dict[str, float]:
    t0 = time.perf_counter()
    nodes = 0
    expand = safety = model = 0.0
    found = 0
    for p in problems:
        planner.clear_cache()  # node time of cold queries: no edge cost from an earlier run or problem
        r = planner.plan(np.array(p.start), np.array(p.goal))
        nodes += r.nodes_expanded
        expand += r.expand_time_s
        safety += r.stats["safety_time_s"]
        model += r.stats["model_time_s"]
        found += r.found
    wall = time.perf_counter() - t0
    return {
        "problems": len(problems),
        "found": found,
        "nodes_expanded": nodes,
        "node_time_ms": 1e3 * expand / max(nodes, 1),
        "safety_ms_per_node": 1e3 * safety / max(nodes, 1),
        "model_ms_per_node": 1e3 * model / max(nodes, 1),
        "other_ms_per_node": 1e3 * (expand - safety - model) / max(nodes, 1),
        "problems_per_s": len(problems) / wall,
        "wall_s": wall,
    }


def _cached_runs(model: object, terrain: Terrain, problems: list, cache: str | None, max_nodes: int) -> dict:
    """One new planner (``edge_cache=cache``) over ``problems`` (objects with ``start``, ``goal``): wall time,
    expansions, edges, disk hits, plans."""
    planner = Planner(model, terrain, max_nodes=max_nodes, edge_cache=cache)
    t0 = time.perf_counter()
    rs = [planner.plan(np.array(p.start), np.array(p.goal)) for p in problems]
    wall = time.perf_counter() - t0
    return {"wall_s": wall, "nodes_expanded": sum(r.nodes_expanded for r in rs),
            "found": sum(r.found for r in rs), "edges_evaluated": sum(r.stats["edges_evaluated"] for r in rs),
            "disk_hits": sum(r.stats["disk_hits"] for r in rs),
            "plans": [(r.primitives.tolist(), float(r.search_cost) if r.found else None) for r in rs],
            "replans": [SimpleNamespace(start=r.poses[2], goal=r.goal) for r in rs if r.found and len(r.poses) > 4]}


def cache_benchmark(args: argparse.Namespace) -> None:
    import tempfile

    family = args.family if args.family != "met" else "quarry"
    hm = generate(family, size=40.0, resolution=0.0625, seed=args.seed)
    terrain = Terrain(sample_cloud(hm, density=256.0, seed=0), hm, family)
    problems = sample_problems([terrain], args.problems, seed=0, min_distance=3.0, max_distance=12.0)
    half = len(problems) // 2
    first, second = problems[:half], problems[half:]
    print(f"terrain {family} 40 m seed {args.seed}; {len(first)} + {len(second)} problems 3–12 m; "
          f"load {os.getloadavg()[0]:.1f}")
    out: dict[str, dict] = {}
    ms = models()
    for name in [m for m in args.models.split(",") if m in ms and m != "sim"]:
        model = ms[name][0]
        _cached_runs(model, terrain, first[:1], None, args.max_nodes)  # warm-up: imports, sessions, raster
        with tempfile.TemporaryDirectory() as d:
            runs = {
                "first_no_cache": _cached_runs(model, terrain, first, None, args.max_nodes),
                "first_cold_cache": _cached_runs(model, terrain, first, d, args.max_nodes),
                "first_warm_cache": _cached_runs(model, terrain, first, d, args.max_nodes),
                "second_no_cache": _cached_runs(model, terrain, second, None, args.max_nodes),
                "second_warm_map": _cached_runs(model, terrain, second, d, args.max_nodes),
            }
            replans = runs["first_no_cache"]["replans"]  # re-plan from the 2nd pose of each path, as a mission does
            runs["replan_no_cache"] = _cached_runs(model, terrain, replans, None, args.max_nodes)
            runs["replan_warm_cache"] = _cached_runs(model, terrain, replans, d, args.max_nodes)
        same = (runs["first_no_cache"]["plans"] == runs["first_cold_cache"]["plans"]
                == runs["first_warm_cache"]["plans"]) and runs["second_no_cache"]["plans"] == runs[
            "second_warm_map"]["plans"] and runs["replan_no_cache"]["plans"] == runs["replan_warm_cache"]["plans"]
        if not same:
            raise SystemExit(f"{name}: a cached run planned differently from the uncached one")
        for r in runs.values():
            r.pop("plans")
            r.pop("replans")
        ratio = {"repeat_speedup": runs["first_no_cache"]["wall_s"] / runs["first_warm_cache"]["wall_s"],
                 "cold_overhead": runs["first_cold_cache"]["wall_s"] / runs["first_no_cache"]["wall_s"],
                 "other_queries_speedup": runs["second_no_cache"]["wall_s"] / runs["second_warm_map"]["wall_s"],
                 "replan_speedup": runs["replan_no_cache"]["wall_s"] / runs["replan_warm_cache"]["wall_s"]}
        out[name] = {"runs": runs, **ratio, "identical_plans": same}
        print(f"{name:7s} first half: no cache {runs['first_no_cache']['wall_s']:.2f} s, cold cache "
              f"{runs['first_cold_cache']['wall_s']:.2f} s (×{ratio['cold_overhead']:.2f}), warm (new planner) "
              f"{runs['first_warm_cache']['wall_s']:.2f} s → ×{ratio['repeat_speedup']:.1f}; second half (other "
              f"queries): {runs['second_no_cache']['wall_s']:.2f} → {runs['second_warm_map']['wall_s']:.2f} s "
              f"(×{ratio['other_queries_speedup']:.2f}, {runs['second_warm_map']['disk_hits']} of "
              f"{runs['second_warm_map']['disk_hits'] + runs['second_warm_map']['edges_evaluated'] // 9} states "
              f"from disk); {runs['replan_warm_cache']['found']} re-plans from each path's 2nd pose: "
              f"{runs['replan_no_cache']['wall_s']:.2f} → {runs['replan_warm_cache']['wall_s']:.2f} s "
              f"(×{ratio['replan_speedup']:.1f}); identical plans")
    doc = {"benchmark": "planner --cache", "family": family, "seed": args.seed, "problems": len(problems),
           "max_nodes": args.max_nodes,
           "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0]},
           "results": out}
    OUT_CACHE.parent.mkdir(parents=True, exist_ok=True)
    OUT_CACHE.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {OUT_CACHE}")


def peak_memory(planner: Planner, problem) -> float:
    planner.clear_cache()
    tracemalloc.start()
    planner.plan(np.array(problem.start), np.array(problem.goal))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 2**20


def range_problems(size: float, distances: tuple[float, ...]) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """(distance [m], start (3,), goal (2,)) along the two diagonals of a ``size`` m map, 4 m from its corners."""
    out = []
    for d in distances:
        for (x0, y0), yaw in (((4.0, 4.0), np.pi / 4), ((4.0, size - 4.0), -np.pi / 4)):
            start = np.array([x0, y0, yaw])
            out.append((d, start, start[:2] + d * np.array([np.cos(yaw), np.sin(yaw)])))
    return out


def one(planner: Planner, start: np.ndarray, goal: np.ndarray) -> dict[str, float | str | None]:
    t0 = time.perf_counter()
    r = planner.plan(start, goal)
    n = max(r.nodes_expanded, 1)
    st = r.stats
    return {"reason": r.reason, "nodes_expanded": r.nodes_expanded, "wall_s": time.perf_counter() - t0,
            "node_time_ms": 1e3 * r.node_time_s, "safety_ms_per_node": 1e3 * st["safety_time_s"] / n,
            "model_ms_per_node": 1e3 * st["model_time_s"] / n,
            "search_ms_per_node": 1e3 * (r.expand_time_s - st["safety_time_s"] - st["model_time_s"]) / n,
            "heuristic_s": st.get("heuristic_time_s", 0.0), "feature_path": st.get("feature_path"),
            "cost_j": float(r.search_cost) if r.found else None,
            "predicted_j": float(r.predicted_energy) if r.found else None,
            "suboptimality_bound": float(r.suboptimality_bound) if np.isfinite(r.suboptimality_bound) else None,
            "gap_j": float(r.gap_j) if np.isfinite(r.gap_j) else None}


VARIANTS = {
    "default": {},
    "exact_features": {"feature_path": "exact"},
    "costgrid_e2": {"heuristic": "costgrid", "weight": 2.0},
    "costgrid_e1.5": {"heuristic": "costgrid", "weight": 1.5},
}
"""Searches compared by ``--range``: the default (raster features on this dense cloud), the default on the exact
features path (the default before raster planning: the baseline of the node-time split), and the "costgrid"
heuristic at two weights. Each problem gets fresh planners (cold caches) and then repeats the query on the same
planner ("warm": the cross-query edge-cost cache)."""


def reduced_delta(planner: Planner, start: np.ndarray, goal: np.ndarray) -> float:
    """Δ = φ(start) − least goal potential [J]: a cost C is C + Δ ≥ 0 on the reduced graph."""
    lb = planner.lower_bound
    return float(lb.potential(start.reshape(1, 3))[0]) - lb.potential_factor * lb.bound.weight * lb.goal_height(
        goal, planner.tolerance)


def range_benchmark(args: argparse.Namespace) -> None:
    """Search at range (module docstring): figures printed, JSON written to ``OUT_RANGE``."""
    size = 44.0
    hm = generate(args.family, size=size, resolution=0.0625, seed=args.seed)
    terrain = Terrain(sample_cloud(hm, density=256.0, seed=0), hm, args.family)
    distances = (5.0, 15.0) if args.quick else (5.0, 15.0, 30.0, 50.0)
    budget = 2000 if args.quick else args.baseline_nodes
    rows = []
    ms = models()
    load0 = os.getloadavg()[0]
    for name in args.models.split(","):
        model = ms[name][0]
        one(Planner(model, terrain), *range_problems(size, (5.0,))[0][1:])  # warm-up: raster, sessions
        one(Planner(model, terrain, feature_path="exact"), *range_problems(size, (5.0,))[0][1:])  # spatial index
        for d, start, goal in range_problems(size, distances):
            row = {"model": name, "distance_m": d, "start": start.tolist(), "goal": goal.tolist()}
            for label, kw in VARIANTS.items():
                planner = Planner(model, terrain, **kw)
                row[label] = one(planner, start, goal)
                row[label + "_warm"] = one(planner, start, goal)
            if budget > 0:
                baseline = Planner(model, terrain, heuristic_constants=ms["ramp"][0], max_nodes=budget,
                                   feature_path="exact", **BASELINE)
                row["baseline"] = one(baseline, start, goal)
            rows.append(row)
            line = "  ".join(f"{lb} {row[lb]['reason'][:5]} {row[lb]['nodes_expanded']} n {row[lb]['wall_s']:.2f} s "
                             f"(warm {row[lb + '_warm']['wall_s']:.2f}) {row[lb]['cost_j'] or float('nan'):.0f} J "
                             f"ε {row[lb]['suboptimality_bound'] or float('nan'):.2f}" for lb in VARIANTS)
            print(f"{name:6s} {d:4.0f} m  {line}", flush=True)
        for d, start, goal in range_problems(size, (3.0, 5.0))[:: 1 if not args.quick else 4]:
            exact = Planner(model, terrain, weight=1.0, max_reopen=None, max_nodes=args.exact_nodes)
            e = one(exact, start, goal)
            delta = reduced_delta(exact, start, goal)
            row = {"model": name, "distance_m": d, "start": start.tolist(), "goal": goal.tolist(), "exact": e,
                   "delta_j": delta}
            for label, kw in VARIANTS.items():
                a = one(Planner(model, terrain, **kw), start, goal)
                ok = e["cost_j"] is not None and a["cost_j"] is not None and e["reason"] == "found"
                row[label] = a
                row[label + "_minus_optimum_j"] = a["cost_j"] - e["cost_j"] if ok else None
                row[label + "_empirical_eps"] = (a["cost_j"] + delta) / (e["cost_j"] + delta) if ok else None
            rows.append(row)
            print(f"{name:6s} {d:4.0f} m  optimum {e['cost_j']} J ({e['reason']}, {e['nodes_expanded']} nodes) "
                  + "  ".join(f"{lb}: +{row[lb + '_minus_optimum_j']} J, ε {row[lb + '_empirical_eps']}"
                              for lb in VARIANTS), flush=True)
    doc = {"benchmark": "planner_range", "terrain": {"family": args.family, "size_m": size, "seed": args.seed},
           "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load_avg_1min_start": load0,
                       "load_avg_1min_end": os.getloadavg()[0]},
           "variants": VARIANTS, "baseline": BASELINE, "baseline_max_nodes": budget, "rows": rows}
    OUT_RANGE.parent.mkdir(parents=True, exist_ok=True)
    OUT_RANGE.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {OUT_RANGE}")


def density_sweep(args: argparse.Namespace) -> None:
    """Raster vs exact features against cloud density (the planner's `RASTER_MIN_DENSITY` rule): conv1d ΔE and
    flipped safety verdicts on 800 random edges of 20 m met and quarry maps, next to the exact path's own change
    from a 256 pts/m² reference sampling. Writes benchmarks/results/planner_density.json."""
    from joulepath.features.grid import edge_features
    from joulepath.features.raster import raster_features
    from joulepath.lattice import Lattice

    spec, lat = default_spec(), Lattice()
    model = models()["conv1d"][0]
    n, size = 800, 20.0
    rng = np.random.default_rng(2)
    poses = np.c_[rng.uniform(3, size - 3, (n, 2)), rng.uniform(-np.pi, np.pi, n)]
    prims = rng.integers(0, 9, n)
    curv = lat.curvature(prims)

    def net(f):  # noqa: ANN001, ANN202
        p = model.predict_grids(f.grids, curvature=curv, speed=spec.control.speed)
        return p.energy_consumed - p.energy_recovered

    rows = []
    for fam in ("met", "quarry"):
        hm = generate(fam, size=size, seed=1)
        ref = edge_features(Terrain.from_heightmap(hm, density=256.0, seed=2).cloud, poses, prims, lat, spec)
        e_ref = net(ref)
        for dens in (32.0, 64.0, 128.0, 256.0):
            cloud = Terrain.from_heightmap(hm, density=dens, seed=1).cloud
            ex = edge_features(cloud, poses, prims, lat, spec)
            ra = raster_features(cloud, poses, prims, lat, spec)
            ok = ex.traversable & ref.traversable
            e_ex, e_ra = net(ex), net(ra)
            row = {"family": fam, "density": dens, "edges_safe_both": int(ok.sum()),
                   "raster_vs_exact_dE_mean_j": float(np.abs(e_ra - e_ex)[ok].mean()) if ok.any() else None,
                   "raster_vs_exact_flips": int((ra.traversable != ex.traversable).sum()),
                   "exact_vs_ref256_dE_mean_j": float(np.abs(e_ex - e_ref)[ok].mean()) if ok.any() else None,
                   "exact_vs_ref256_flips": int((ex.traversable != ref.traversable).sum())}
            rows.append(row)
            print(row, flush=True)
    out = OUT.parent / "planner_density.json"
    out.write_text(json.dumps({"benchmark": "planner_density", "edges": n, "rows": rows}, indent=1) + "\n")
    print(f"wrote {out}")


BATCHING_PROBLEMS = {
    "met_14m": {"family": "met", "size": 30.0, "seed": 5, "start": (6.0, 6.0, 0.0), "goal": (18.0, 14.0)},
    "utias_47m": {"family": "utias", "size": 44.0, "seed": 1, "start": (5.0, 5.0, 0.0), "goal": (38.0, 38.0)},
}
"""The issue-9 time targets: the 14 m problem (≤ 10 s through the CLI) and a 47 m one (≤ 40 s)."""


def batching_benchmark(args: argparse.Namespace) -> None:
    """Cross-node batching at several K on `BATCHING_PROBLEMS` (module docstring); JSON to planner_batching.json."""
    import tempfile  # noqa: PLC0415

    from joulepath.terrain import io  # noqa: PLC0415

    ks = [int(k) for k in args.batch_k.split(",")]
    model = models()["conv1d"][0]
    load0 = os.getloadavg()[0]
    rows = []
    for label, pb in BATCHING_PROBLEMS.items():
        with tempfile.TemporaryDirectory() as tmp:  # written and read back as `terrain generate` + `plan` do
            io.write(generate(pb["family"], size=pb["size"], resolution=0.0625, seed=pb["seed"]), Path(tmp) / "t.npz")
            terrain = io.load_terrain(Path(tmp) / "t.npz")
        start, goal = np.array(pb["start"]), np.array(pb["goal"])
        one(Planner(model, terrain, max_nodes=50), start, goal)  # warm-up: raster table, sessions
        runs = [("default", k, {}) for k in ks] + [("flood", k, {"weight": 1.0, "max_nodes": args.flood_nodes})
                                                    for k in ks if args.flood_nodes > 0]
        for search, k, kw in runs:
            r = one(Planner(model, terrain, batch_nodes=k, **kw), start, goal)
            r.update(problem=label, search=search, batch_nodes=k)
            rows.append(r)
            print(f"{label:10s} {search:7s} K={k}: {r['reason']} {r['nodes_expanded']} nodes {r['wall_s']:.2f} s; "
                  f"per node features+safety {r['safety_ms_per_node']:.3f} ms, model {r['model_ms_per_node']:.3f} ms, "
                  f"rest {r['search_ms_per_node']:.3f} ms, node {r['node_time_ms']:.3f} ms; cost {r['cost_j']} J "
                  f"ε {r['suboptimality_bound']} gap {r['gap_j']} J", flush=True)
    doc = {"benchmark": "planner_batching", "problems": BATCHING_PROBLEMS, "model": "conv1d",
           "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load_avg_1min_start": load0,
                       "load_avg_1min_end": os.getloadavg()[0]}, "rows": rows}
    out = Path(__file__).parent / "results" / "planner_batching.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {out}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer problems and nodes")
    ap.add_argument("--range", action="store_true", help="search at range (5–50 m) instead of node time")
    ap.add_argument("--seed", type=int, default=1, help="--range: terrain seed")
    ap.add_argument("--baseline-nodes", type=int, default=5000, help="--range: the baseline's expansion budget")
    ap.add_argument("--exact-nodes", type=int, default=20000, help="--range: the exact search's budget")
    ap.add_argument("--models", default="conv1d,ramp", help="--range: models, comma-separated")
    ap.add_argument("--batching", action="store_true", help="cross-node batching at several K (issue 9)")
    ap.add_argument("--batch-k", default="1,2,4,8", help="--batching: K values, comma-separated")
    ap.add_argument("--flood-nodes", type=int, default=3000, help="--batching: budget of the ε = 1 runs")
    ap.add_argument("--density", action="store_true", help="raster vs exact features against cloud density")
    ap.add_argument("--cache", action="store_true", help="the on-disk edge-cost cache: cold vs warm, Table II style")
    ap.add_argument("--feature-path", default=None, help="node-time run: exact or raster (default: the planner's)")
    ap.add_argument("--problems", type=int, default=6)
    ap.add_argument("--max-nodes", type=int, default=1500)
    ap.add_argument("--sim-nodes", type=int, default=3)
    ap.add_argument("--family", default="met")
    ap.add_argument("--repeat", type=int, default=2, help="best of N identical runs")
    args = ap.parse_args()
    if args.range:
        range_benchmark(args)
        return
    if args.batching:
        batching_benchmark(args)
        return
    if args.density:
        density_sweep(args)
        return
    if args.cache:
        cache_benchmark(args)
        return
    n_problems = 2 if args.quick else args.problems
    max_nodes = 300 if args.quick else args.max_nodes

    t0 = time.perf_counter()
    hm = generate(args.family, size=40.0, resolution=0.0625, seed=0)
    terrain = Terrain(sample_cloud(hm, density=256.0, seed=0), hm, args.family)
    setup_s = time.perf_counter() - t0
    problems = sample_problems([terrain], n_problems, seed=0, min_distance=3.0, max_distance=10.0)
    print(f"terrain {args.family} 40 m, {len(terrain.cloud)} points ({setup_s:.1f} s); {len(problems)} problems "
          f"3–10 m; budget {max_nodes} nodes/problem")
    results: dict[str, dict] = {}
    ms = models()
    ramp_model = ms["ramp"][0]
    for name, (model, origin) in ms.items():
        kw = dict(heuristic_constants=ramp_model, feature_path=args.feature_path, **BASELINE)  # as before issue 9
        if name == "sim":
            planner = Planner(model, terrain, max_nodes=args.sim_nodes, **kw)
            res = run_queries(planner, problems[:1])
            results[name] = {"origin": origin, "batched": res}
            print(f"{name:7s} node {res['node_time_ms']:9.1f} ms  ({res['nodes_expanded']} nodes)")
            continue
        planner = Planner(model, terrain, max_nodes=max_nodes, **kw)
        run_queries(planner, problems[:1])  # warm-up: index, torch/onnx sessions
        batched = best_of(planner, problems, args.repeat)
        baseline = best_of(Planner(model, terrain, max_nodes=max_nodes, batched=False, **kw), problems, args.repeat)
        mem = peak_memory(planner, problems[0])
        results[name] = {"origin": origin, "batched": batched, "unbatched": baseline, "peak_memory_mib": mem,
                         "speedup_vs_unbatched": baseline["node_time_ms"] / batched["node_time_ms"]}
        print(f"{name:7s} node {batched['node_time_ms']:6.2f} ms (features/safety {batched['safety_ms_per_node']:.2f}"
              f", model {batched['model_ms_per_node']:.2f}, search {batched['other_ms_per_node']:.2f}); "
              f"unbatched {baseline['node_time_ms']:.2f} ms → ×{results[name]['speedup_vs_unbatched']:.1f}; "
              f"{batched['problems_per_s']:.2f} problems/s; {batched['nodes_expanded']} nodes, "
              f"{batched['found']}/{batched['problems']} found; peak {mem:.1f} MiB")
    doc = {
        "benchmark": "planner",
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0]},
        "terrain": {"family": args.family, "size_m": 40.0, "resolution_m": 0.0625, "points": len(terrain.cloud)},
        "problems": n_problems,
        "max_nodes": max_nodes,
        "timing": f"best of {args.repeat} identical runs (shared 2-core machine)",
        "results": results,
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
