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

``--range`` measures search at range instead (issue 9), on a 44 m map: expansions and wall time per problem
against straight-line distance (5, 15, 30, 50 m) for conv1d and ramp with the default search (lattice mode,
bound heuristic, ε = `DEFAULT_WEIGHT`), the previous default (hybrid mode, paper heuristic, plain A*) in the
same run as the baseline, and, on the small problems, the default's cost against the exact optimum of the
same lattice graph (A* with ε = 1 and unlimited re-opening, whose certified gap is 0: Dijkstra on the reduced,
non-negative costs ordered by an admissible heuristic). Writes benchmarks/results/planner_range.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
import tracemalloc
from pathlib import Path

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


def peak_memory(planner: Planner, problem) -> float:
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
    return {"reason": r.reason, "nodes_expanded": r.nodes_expanded, "wall_s": time.perf_counter() - t0,
            "node_time_ms": 1e3 * r.node_time_s, "cost_j": float(r.search_cost) if r.found else None,
            "suboptimality_bound": float(r.suboptimality_bound) if np.isfinite(r.suboptimality_bound) else None,
            "gap_j": float(r.gap_j) if np.isfinite(r.gap_j) else None}


def range_benchmark(args: argparse.Namespace) -> None:
    """Search at range (module docstring): figures printed, JSON written to ``OUT_RANGE``."""
    size = 44.0
    hm = generate(args.family, size=size, resolution=0.0625, seed=args.seed)
    terrain = Terrain(sample_cloud(hm, density=256.0, seed=0), hm, args.family)
    distances = (5.0, 15.0) if args.quick else (5.0, 15.0, 30.0, 50.0)
    budget = 2000 if args.quick else args.baseline_nodes
    rows = []
    ms = models()
    for name in ("conv1d", "ramp"):
        model = ms[name][0]
        default = Planner(model, terrain)
        baseline = Planner(model, terrain, heuristic_constants=ms["ramp"][0], max_nodes=budget, **BASELINE)
        one(default, *range_problems(size, (5.0,))[0][1:])  # warm-up
        for d, start, goal in range_problems(size, distances):
            a, b = one(default, start, goal), one(baseline, start, goal)
            rows.append({"model": name, "distance_m": d, "start": start.tolist(), "goal": goal.tolist(),
                         "default": a, "baseline": b})
            print(f"{name:6s} {d:4.0f} m  default {a['reason']:5s} {a['nodes_expanded']:6d} nodes {a['wall_s']:6.1f} s"
                  f" ε {a['suboptimality_bound']} gap {a['gap_j']}  | baseline {b['reason']} "
                  f"{b['nodes_expanded']} nodes {b['wall_s']:.1f} s")
        for d, start, goal in range_problems(size, (3.0, 5.0))[:: 1 if not args.quick else 4]:
            exact = Planner(model, terrain, weight=1.0, max_reopen=None, max_nodes=args.exact_nodes)
            e, a = one(exact, start, goal), one(default, start, goal)
            rel = None if e["cost_j"] is None or a["cost_j"] is None else a["cost_j"] - e["cost_j"]
            rows.append({"model": name, "distance_m": d, "start": start.tolist(), "goal": goal.tolist(),
                         "default": a, "exact": e, "default_minus_optimum_j": rel})
            print(f"{name:6s} {d:4.0f} m  optimum {e['cost_j']} J ({e['reason']}, {e['nodes_expanded']} nodes, gap "
                  f"{e['gap_j']}), default {a['cost_j']} J: excess {rel} J")
    doc = {"benchmark": "planner_range", "terrain": {"family": args.family, "size_m": size, "seed": args.seed},
           "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0]},
           "baseline": BASELINE, "baseline_max_nodes": budget, "rows": rows}
    OUT_RANGE.parent.mkdir(parents=True, exist_ok=True)
    OUT_RANGE.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {OUT_RANGE}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer problems and nodes")
    ap.add_argument("--range", action="store_true", help="search at range (5–50 m) instead of node time")
    ap.add_argument("--seed", type=int, default=1, help="--range: terrain seed")
    ap.add_argument("--baseline-nodes", type=int, default=5000, help="--range: the baseline's expansion budget")
    ap.add_argument("--exact-nodes", type=int, default=20000, help="--range: the exact search's budget")
    ap.add_argument("--problems", type=int, default=6)
    ap.add_argument("--max-nodes", type=int, default=1500)
    ap.add_argument("--sim-nodes", type=int, default=3)
    ap.add_argument("--family", default="met")
    ap.add_argument("--repeat", type=int, default=2, help="best of N identical runs")
    args = ap.parse_args()
    if args.range:
        range_benchmark(args)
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
        kw = dict(heuristic_constants=ramp_model, **BASELINE)  # node time on the searches measured before issue 9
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
