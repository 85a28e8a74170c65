"""Wheel-trace feature extraction throughput: edges/s on a 40 m × 40 m map sampled at 256 pts/m².

Patterns measured in one run on the same cloud, for the exact path (``edge_features``) and the raster path
(``raster_features``, the planner's) side by side, with their ratio:
  * planner: 9 successors of one node per call;
  * training: 4096 edges per call (and one 20,480-edge call, chunked internally);
  * baseline A: a Python loop calling ``edge_features`` on one edge at a time;
  * baseline B: a straightforward per-edge reference (boolean box mask over the whole cloud, polar coordinates
    around the turning centre, ``np.linalg.lstsq`` plane, ``np.interp`` hole filling), which also cross-checks
    the vectorised results.

    .venv/bin/python benchmarks/features.py [--quick] [--families] [--accuracy]
    .venv/bin/python benchmarks/features.py --node [--quick]

``--node`` (issue 9: features + safety check per planner node) times, in one run and interleaved, the raster path
against its frozen pre-issue-9 copy (``tests/features/reference_raster.py``) and the exact path: 9 edges per call
on the benchmark cloud, then inside the planner (conv1d, the planner's defaults) on the 14 m met problem of issue 9
(met 30 m seed 5, (6, 6, 0) → (18, 14)) and on the ``benchmarks/planner.py --range`` conv1d problems (met 44 m seed
1, 5–50 m): features + safety ms per node, model ms per node, node time, wall time. Writes
benchmarks/results/features_node.json.

``--families`` also reports, for 3,000 random edges on each procedural terrain family (seed 1, sampled at
256 pts/m²), the fraction that passes the safety check and how often each flag fires.
``--accuracy`` compares the raster path with the exact one on 3,000 random edges of the met, utias, quarry and
gravelpit families and of a 40 m window of the real Pozo lidar survey: grid differences [m], the shipped conv1d's
net-energy difference [J] and the safety verdicts that flip.

Prints the figures and writes benchmarks/results/features.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from joulepath.features.grid import CELL, GRID_ROWS, SWATH_HALF_WIDTH, cloud_data, edge_features
from joulepath.features.raster import RASTER_SUB, cloud_raster, raster_features
from joulepath.lattice import Lattice
from joulepath.rover import default_spec
from joulepath.terrain import PointCloud

SIZE = 40.0
DENSITY = 256.0


def make_cloud(seed: int = 0) -> PointCloud:
    """409,600 points: a jittered 1/16 m grid over 40 m × 40 m of rolling, bumpy ground."""
    rng = np.random.default_rng(seed)
    h = 1.0 / np.sqrt(DENSITY)
    g = np.arange(0.0, SIZE, h)
    gx, gy = np.meshgrid(g, g)
    x = gx.ravel() + rng.uniform(0, h, gx.size)
    y = gy.ravel() + rng.uniform(0, h, gy.size)
    z = 0.4 * np.sin(0.3 * x) * np.cos(0.25 * y) + 0.03 * np.sin(4.0 * x + 1.0) * np.sin(3.0 * y)
    z += rng.normal(0, 0.005, x.size)
    return PointCloud(np.c_[x, y, z])


def random_edges(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    poses = np.c_[rng.uniform(3.0, SIZE - 3.0, (n, 2)), rng.uniform(-np.pi, np.pi, n)]
    return poses, rng.integers(0, 9, n)


def reference_edge(points: np.ndarray, pose: np.ndarray, kappa: float, s_start: float) -> tuple[np.ndarray, int]:
    """Plain per-edge implementation of the documented definition: (32, 8) grid and point count."""
    x0, y0, th = pose
    reach = GRID_ROWS * CELL + 1.0
    box = (np.abs(points[:, 0] - x0) < reach) & (np.abs(points[:, 1] - y0) < reach)
    p = points[box]
    if kappa == 0.0:
        dx, dy = p[:, 0] - x0, p[:, 1] - y0
        s = np.cos(th) * dx + np.sin(th) * dy
        d = -np.sin(th) * dx + np.cos(th) * dy
    else:
        cx, cy = x0 - np.sin(th) / kappa, y0 + np.cos(th) / kappa
        r = np.hypot(p[:, 0] - cx, p[:, 1] - cy)
        d = 1.0 / kappa - np.sign(kappa) * r
        a0 = np.arctan2(y0 - cy, x0 - cx)
        a = np.arctan2(p[:, 1] - cy, p[:, 0] - cx)
        s = np.angle(np.exp(1j * (a - a0))) / kappa
    row = np.floor((s - s_start) / CELL).astype(int)
    lat = np.floor((SWATH_HALF_WIDTH - d) / CELL).astype(int)
    inside = (row >= 0) & (row < GRID_ROWS) & (lat >= 0) & (lat < 12)
    p, row, lat = p[inside], row[inside], lat[inside]
    local = np.c_[np.cos(th) * (p[:, 0] - x0) + np.sin(th) * (p[:, 1] - y0),
                  -np.sin(th) * (p[:, 0] - x0) + np.cos(th) * (p[:, 1] - y0)]
    coef = np.linalg.lstsq(np.c_[np.ones(len(p)), local], p[:, 2], rcond=None)[0]
    grid = np.full((GRID_ROWS, 8), np.nan)
    for col, lc in enumerate([0, 1, 2, 3, 8, 9, 10, 11]):
        for r in range(GRID_ROWS):
            sel = (row == r) & (lat == lc)
            if sel.any():
                grid[r, col] = p[sel, 2].mean() - coef[0]
        known = ~np.isnan(grid[:, col])
        if known.any():
            grid[:, col] = np.interp(np.arange(GRID_ROWS), np.flatnonzero(known), grid[known, col])
    return grid, len(p)


CPU_TIMES: dict[str, float] = {}


def timed(fn, repeat: int, name: str = "") -> float:
    """Best wall time [s] of ``repeat`` calls (the machine is shared, the best is the least disturbed); the best
    process CPU time goes to ``CPU_TIMES[name]``."""
    best, best_cpu = np.inf, np.inf
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        fn()
        best = min(best, time.perf_counter() - t)
        best_cpu = min(best_cpu, time.process_time() - c)
    CPU_TIMES[name] = best_cpu
    return best


def family_stats(lattice: Lattice, spec, n: int = 3000) -> dict:
    """Traversable fraction and flag frequencies on each procedural family (printed as a table)."""
    from joulepath.features.grid import FLAG_NAMES
    from joulepath.terrain import sample_cloud
    from joulepath.terrain.families import generate

    rng = np.random.default_rng(1)
    poses, prims = random_edges(n, rng)
    out = {}
    print(f"\nsafety check on {n} random edges per family (seed 1, 256 pts/m²): fraction flagged")
    print(f"  {'family':10s} {'pass':>6s} " + " ".join(f"{name:>8s}" for name in FLAG_NAMES.values()))
    for family in ("ramps", "met", "utias", "seeker", "quarry", "gravelpit"):
        cloud = sample_cloud(generate(family, size=SIZE, seed=1), density=DENSITY, seed=1)
        f = edge_features(cloud, poses, prims, lattice, spec)
        flags = {name: float(np.mean(f.flags & bit > 0)) for bit, name in FLAG_NAMES.items()}
        out[family] = {"traversable": float(f.traversable.mean()), "flags": flags,
                       "residual_p50_m": float(np.median(f.residual)), "coverage": float(f.coverage.mean())}
        print(f"  {family:10s} {f.traversable.mean():6.3f} " + " ".join(f"{v:8.3f}" for v in flags.values()))
    return out


REAL_SURVEY = Path("/work/shared/data/real/Blanca_in_Pozo_USGS_UTM11_NAD83_all_color_cl2_SC12.laz")


def accuracy_terrains() -> dict[str, tuple[PointCloud, PointCloud | None]]:
    """The clouds the raster path is checked on: four procedural families (40 m, seed 1, 256 pts/m², the training
    sampling) and a 40 m × 40 m window at the centre of the real Pozo lidar survey (≈ 11 pts/m², UTM, recentred);
    each with a second cloud sampled from the same map with another seed (None for the survey)."""
    from joulepath.terrain import Terrain, io
    from joulepath.terrain.families import generate

    out: dict[str, tuple[PointCloud, PointCloud | None]] = {}
    for f in ("met", "utias", "quarry", "gravelpit"):
        hm = generate(f, size=SIZE, seed=1)
        out[f] = (Terrain.from_heightmap(hm, density=DENSITY, seed=1).cloud,
                  Terrain.from_heightmap(hm, density=DENSITY, seed=2).cloud)
    if REAL_SURVEY.is_file():
        pts = io.read(REAL_SURVEY).points
        mid = 0.5 * (pts[:, :2].min(axis=0) + pts[:, :2].max(axis=0))
        win = pts[np.all(np.abs(pts[:, :2] - mid) < SIZE / 2, axis=1)]
        out["pozo_real"] = (PointCloud(win - np.r_[mid - SIZE / 2, 0.0]), None)
    return out


def raster_accuracy(lattice: Lattice, spec, n: int = 3000, subs: tuple[int, ...] = (1, 2)) -> dict:
    """Raster path vs exact path on ``n`` random edges per terrain: grids, conv1d net energy, safety verdicts."""
    from joulepath.errors import ModelFileError
    from joulepath.features.grid import FLAG_NAMES
    from joulepath.models import load_model

    try:
        model = load_model("conv1d", spec=spec)
    except ModelFileError:
        model = None
    rng = np.random.default_rng(2)
    poses, prims = random_edges(n, rng)
    curv = lattice.curvature(prims)
    out: dict = {}
    print(f"\nraster path vs exact path, {n} random edges per terrain (conv1d ΔE = |net_raster − net_exact|)")
    for name, (cloud, resampled) in accuracy_terrains().items():
        ex = edge_features(cloud, poses, prims, lattice, spec)
        e_ex = None
        if model is not None:
            pe = model.predict_grids(ex.grids, curvature=curv, speed=spec.control.speed)
            e_ex = pe.energy_consumed - pe.energy_recovered
        row: dict = {"points": len(cloud), "density_pts_per_m2": len(cloud) / SIZE**2,
                     "exact_traversable": int(ex.traversable.sum()), "exact_coverage": float(ex.coverage.mean())}
        if resampled is not None:  # the noise floor: the exact path on another sampling of the same map
            ex2 = edge_features(resampled, poses, prims, lattice, spec)
            d = (ex2.grids.astype(np.float64) - ex.grids).reshape(n, -1)
            r = {"grid_rms_m": float(np.sqrt(np.mean(d**2))), "grid_max_m": float(np.abs(d).max()),
                 "flipped_verdicts": int((ex2.traversable != ex.traversable).sum())}
            if e_ex is not None:
                p2 = model.predict_grids(ex2.grids, curvature=curv, speed=spec.control.speed)
                de = np.abs(p2.energy_consumed - p2.energy_recovered - e_ex)[ex.traversable]
                r.update(conv1d_dnet_mean_j=float(de.mean()), conv1d_dnet_p99_j=float(np.quantile(de, 0.99)))
            row["exact_resampled_cloud"] = r
            print(f"  {name:10s} exact, resampled cloud (seed 2): grid rms {r['grid_rms_m']:.4f} m; conv1d ΔE mean "
                  f"{r.get('conv1d_dnet_mean_j', float('nan')):.2f} p99 {r.get('conv1d_dnet_p99_j', float('nan')):.2f}"
                  f" J; flipped {r['flipped_verdicts']}/{n}")
        for sub in subs:
            ra = raster_features(cloud, poses, prims, lattice, spec, sub=sub)
            d = (ra.grids.astype(np.float64) - ex.grids).reshape(n, -1)
            flip = ra.traversable != ex.traversable
            r = {
                "grid_max_m": float(np.abs(d).max()),
                "grid_rms_m": float(np.sqrt(np.mean(d**2))),
                "grid_p99_abs_m": float(np.quantile(np.abs(d), 0.99)),
                "pitch_max_deg": float(np.degrees(np.abs(ra.pitch - ex.pitch).max())),
                "roll_max_deg": float(np.degrees(np.abs(ra.roll - ex.roll).max())),
                "residual_max_m": float(np.abs(ra.residual - ex.residual).max()),
                "flipped_verdicts": int(flip.sum()),
                "flipped_to_unsafe": int((flip & ex.traversable).sum()),
                "flipped_flags": {nm: int(((ra.flags & b) != (ex.flags & b)).sum()) for b, nm in FLAG_NAMES.items()},
            }
            if e_ex is not None:
                pr = model.predict_grids(ra.grids, curvature=curv, speed=spec.control.speed)
                de = np.abs(pr.energy_consumed - pr.energy_recovered - e_ex)[ex.traversable]
                r.update(conv1d_dnet_mean_j=float(de.mean()), conv1d_dnet_p99_j=float(np.quantile(de, 0.99)),
                         conv1d_dnet_max_j=float(de.max()), conv1d_net_mean_abs_j=float(np.abs(e_ex).mean()))
            row[f"sub{sub}"] = r
            dj = (f"conv1d ΔE mean {r['conv1d_dnet_mean_j']:.2f} p99 {r['conv1d_dnet_p99_j']:.2f} "
                  f"max {r['conv1d_dnet_max_j']:.2f} J" if e_ex is not None else "conv1d not installed")
            print(f"  {name:10s} sub {sub}: grid max {r['grid_max_m']:.4f} rms {r['grid_rms_m']:.4f} m; {dj}; "
                  f"flipped {r['flipped_verdicts']}/{n} ({r['flipped_to_unsafe']} to unsafe; exact unsafe "
                  f"{n - row['exact_traversable']})")
        out[name] = row
    return out


def _reference_raster():
    """The raster path as it was before issue 9 (a frozen copy kept with the tests)."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests" / "features"))
    from reference_raster import reference_raster_features

    return reference_raster_features


def node_benchmark(args: argparse.Namespace) -> None:
    """``--node``: the module docstring's figures, printed and written to ``args.out`` (features_node.json)."""
    import joulepath.features.raster as raster_module
    from joulepath.models import load_model
    from joulepath.planning import Planner
    from joulepath.terrain import Terrain, sample_cloud
    from joulepath.terrain.families import generate

    paths = {"new": raster_module.raster_features, "old": _reference_raster()}
    lattice, spec = Lattice(), default_spec()
    rep = 3 if args.quick else 7
    load_start = os.getloadavg()[0]

    # 1. Nine edges per call (one planner node), 200 nodes of the benchmark cloud.
    cloud = make_cloud()
    cloud_raster(cloud, RASTER_SUB)
    cloud_data(cloud)
    nodes = np.random.default_rng(0).uniform(3.0, SIZE - 3.0, (200, 3))
    nine = np.arange(9)
    calls = {"new": paths["new"], "old": paths["old"], "exact": edge_features}
    wall: dict[str, list[float]] = {k: [] for k in calls}
    cpu: dict[str, list[float]] = {k: [] for k in calls}
    for _ in range(rep):  # interleaved, so that a burst of load hits all three alike
        for name, fn in calls.items():
            t, c = time.perf_counter(), time.process_time()
            for node in nodes:
                fn(cloud, np.repeat(node[None], 9, axis=0), nine, lattice, spec)
            wall[name].append((time.perf_counter() - t) / len(nodes) * 1e3)
            cpu[name].append((time.process_time() - c) / len(nodes) * 1e3)
    per_call = {name: {"node_ms_wall_best": min(wall[name]), "node_ms_wall_median": float(np.median(wall[name])),
                       "node_ms_cpu_best": min(cpu[name])} for name in calls}
    per_call["ratio_old_over_new_wall_median"] = float(np.median(np.array(wall["old"]) / np.array(wall["new"])))
    per_call["ratio_old_over_new_cpu_best"] = min(cpu["old"]) / min(cpu["new"])
    print(f"9 edges per call (200 nodes, best of {rep}, load {os.getloadavg()[0]:.1f}):")
    for name in calls:
        print(f"  {name:6s} {per_call[name]['node_ms_wall_best']:.3f} ms wall (median "
              f"{per_call[name]['node_ms_wall_median']:.3f}), {per_call[name]['node_ms_cpu_best']:.3f} ms CPU")
    print(f"  old / new: ×{per_call['ratio_old_over_new_wall_median']:.2f} wall (median of pairs), "
          f"×{per_call['ratio_old_over_new_cpu_best']:.2f} CPU")

    # 2. Inside the planner: the conv1d with plan's defaults, fresh planner per query (cold caches).
    model = load_model("conv1d", spec=spec)
    hm = generate("met", size=30.0, resolution=0.0625, seed=5)
    problems = [("met30_seed5_14m", Terrain(sample_cloud(hm, density=256.0, seed=0), hm, "met"),
                 np.array([6.0, 6.0, 0.0]), np.array([18.0, 14.0]))]
    if not args.quick:
        import importlib.util

        spec_mod = importlib.util.spec_from_file_location("bench_planner", Path(__file__).parent / "planner.py")
        bench_planner = importlib.util.module_from_spec(spec_mod)
        spec_mod.loader.exec_module(bench_planner)
        hm44 = generate("met", size=44.0, resolution=0.0625, seed=1)
        t44 = Terrain(sample_cloud(hm44, density=256.0, seed=0), hm44, "met")
        for d, start, goal in bench_planner.range_problems(44.0, (5.0, 15.0, 30.0, 50.0)):
            problems.append((f"met44_seed1_{d:.0f}m_{'a' if start[1] < 22 else 'b'}", t44, start, goal))
    spent = {"cpu": 0.0, "wall": 0.0}

    def clocked(fn):  # the features call's own CPU and wall time, robust to the machine's load
        def call(*a, **kw):
            t, c = time.perf_counter(), time.process_time()
            try:
                return fn(*a, **kw)
            finally:
                spent["cpu"] += time.process_time() - c
                spent["wall"] += time.perf_counter() - t
        return call

    rows = []
    for name, terrain, start, goal in problems:
        Planner(model, terrain).plan(start, goal)  # warm-up: raster, index, model session
        row: dict[str, object] = {"problem": name, "start": start.tolist(), "goal": goal.tolist()}
        for _ in range(1 if args.quick else 3):
            for path, fn in paths.items():
                raster_module.raster_features = clocked(fn)
                spent.update(cpu=0.0, wall=0.0)
                try:
                    t0, c0 = time.perf_counter(), time.process_time()
                    r = Planner(model, terrain).plan(start, goal)
                    wall_s, cpu_s = time.perf_counter() - t0, time.process_time() - c0
                finally:
                    raster_module.raster_features = paths["new"]
                n = max(r.nodes_expanded, 1)
                res = {"reason": r.reason, "nodes_expanded": r.nodes_expanded, "wall_s": wall_s, "cpu_s": cpu_s,
                       "features_safety_ms_per_node": 1e3 * r.stats["safety_time_s"] / n,
                       "features_call_ms_per_node_wall": 1e3 * spent["wall"] / n,
                       "features_call_ms_per_node_cpu": 1e3 * spent["cpu"] / n,
                       "node_time_ms_cpu": 1e3 * cpu_s / n,
                       "model_ms_per_node": 1e3 * r.stats["model_time_s"] / n, "node_time_ms": 1e3 * r.node_time_s,
                       "cost_j": float(r.search_cost) if r.found else None}
                best = row.get(path)
                if best is None or res["node_time_ms"] < best["node_time_ms"]:
                    row[path] = res
        rows.append(row)
        new, old = row["new"], row["old"]
        print(f"{name}: {new['nodes_expanded']} nodes ({old['nodes_expanded']} old); features+safety "
              f"{new['features_safety_ms_per_node']:.3f} ms/node (old {old['features_safety_ms_per_node']:.3f}; "
              f"CPU {new['features_call_ms_per_node_cpu']:.3f}, old {old['features_call_ms_per_node_cpu']:.3f}), "
              f"model {new['model_ms_per_node']:.3f}, node {new['node_time_ms']:.3f} ms (old "
              f"{old['node_time_ms']:.3f}), search wall {new['wall_s']:.2f} s (old {old['wall_s']:.2f} s), CPU "
              f"{new['cpu_s']:.2f} s (old {old['cpu_s']:.2f} s)")

    def mean_of(path: str, key: str) -> float:  # weighted by nodes: total time over total nodes
        num = sum(r[path][key] * r[path]["nodes_expanded"] for r in rows)
        return num / max(sum(r[path]["nodes_expanded"] for r in rows), 1)

    keys = ("features_safety_ms_per_node", "features_call_ms_per_node_cpu", "model_ms_per_node", "node_time_ms",
            "node_time_ms_cpu")
    summary = {path: {k: mean_of(path, k) for k in keys} for path in paths}
    sn, so = summary["new"], summary["old"]
    print(f"all problems, per node: features+safety {sn['features_safety_ms_per_node']:.3f} ms wall (old "
          f"{so['features_safety_ms_per_node']:.3f}), features call {sn['features_call_ms_per_node_cpu']:.3f} ms CPU "
          f"(old {so['features_call_ms_per_node_cpu']:.3f}); node {sn['node_time_ms']:.3f} ms wall (old "
          f"{so['node_time_ms']:.3f}), {sn['node_time_ms_cpu']:.3f} ms CPU (old {so['node_time_ms_cpu']:.3f}); "
          f"load {load_start:.1f} → {os.getloadavg()[0]:.1f}")
    doc = {"benchmark": "features_node", "target_features_safety_ms_per_node": 0.3,
           "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load_avg_1min_start": load_start,
                       "load_avg_1min_end": os.getloadavg()[0]},
           "timing": f"9-edge calls: best and median of {rep} interleaved runs; planner: best node time of "
                     f"{1 if args.quick else 3} fresh planners per path; *_cpu: process CPU time (robust to load)",
           "per_call_9_edges": per_call, "planner": rows, "planner_per_node": summary}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(doc, indent=2) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--families", action="store_true", help="safety-check statistics per terrain family")
    ap.add_argument("--accuracy", action="store_true", help="raster path vs exact path on five terrains")
    ap.add_argument("--node", action="store_true", help="issue 9: raster path per planner node, new vs old")
    ap.add_argument("--out", default=None, help="JSON path (default results/features.json, --node: features_node.json)")
    args = ap.parse_args()
    results = Path(__file__).parent / "results"
    if args.node:
        args.out = args.out or str(results / "features_node.json")
        node_benchmark(args)
        return
    args.out = args.out or str(results / "features.json")
    rep = 2 if args.quick else 5
    lattice, spec = Lattice(), default_spec()
    rng = np.random.default_rng(0)

    cloud = make_cloud()
    t = time.perf_counter()
    cloud_data(cloud)
    t_index = time.perf_counter() - t

    big_poses, big_prims = random_edges(4096, rng)
    t_big = timed(lambda: edge_features(cloud, big_poses, big_prims, lattice, spec), rep, "batch_4096")
    huge_poses, huge_prims = random_edges(20480, rng)
    t_huge = timed(lambda: edge_features(cloud, huge_poses, huge_prims, lattice, spec), max(1, rep // 2), "batch_20480")

    nodes = rng.uniform(3.0, SIZE - 3.0, (200, 3))
    nine = np.arange(9)

    def planner() -> None:
        for node in nodes:
            edge_features(cloud, np.repeat(node[None], 9, axis=0), nine, lattice, spec)

    t_nine = timed(planner, max(1, rep // 2), "batch_9")

    # The raster path (the planner's), same cloud and edges, same run.
    t = time.perf_counter()
    cloud_raster(cloud, RASTER_SUB)
    t_raster_build = time.perf_counter() - t
    t_rbig = timed(lambda: raster_features(cloud, big_poses, big_prims, lattice, spec), rep, "raster_batch_4096")

    def raster_planner(per_call: int = 1) -> None:
        for i in range(0, len(nodes), per_call):
            group = nodes[i : i + per_call]
            raster_features(cloud, np.repeat(group, 9, axis=0), np.tile(nine, len(group)), lattice, spec)

    t_rnine = timed(raster_planner, rep, "raster_batch_9")
    t_rnodes16 = timed(lambda: raster_planner(16), rep, "raster_batch_16_nodes")

    loop_poses, loop_prims = big_poses[:300], big_prims[:300]

    def loop() -> None:
        for i in range(300):
            edge_features(cloud, loop_poses[i : i + 1], loop_prims[i : i + 1], lattice, spec)

    t_loop = timed(loop, 1, "baseline_loop_edge_features")

    n_ref = 40
    vec = edge_features(cloud, big_poses[:n_ref], big_prims[:n_ref], lattice, spec)
    t = time.perf_counter()
    refs = [
        reference_edge(cloud.points, big_poses[i], lattice.curvatures[big_prims[i]], -spec.geometry.wheelbase / 2)
        for i in range(n_ref)
    ]
    t_ref = time.perf_counter() - t
    grid_err = max(float(np.abs(vec.grids[i] - g).max()) for i, (g, _) in enumerate(refs))
    count_err = max(abs(int(vec.n_points[i]) - c) for i, (_, c) in enumerate(refs))

    rate = {
        "batch_4096": 4096 / t_big,
        "batch_20480": 20480 / t_huge,
        "batch_9": 200 * 9 / t_nine,
        "baseline_loop_edge_features": 300 / t_loop,
        "baseline_reference_per_edge": n_ref / t_ref,
    }
    raster = {
        "sub": RASTER_SUB,
        "build_s": t_raster_build,
        "node_ms_wall": t_rnine / 200 * 1e3,
        "node_ms_cpu": CPU_TIMES["raster_batch_9"] / 200 * 1e3,
        "node_ms_wall_16_nodes_per_call": t_rnodes16 / 200 * 1e3,
        "batch_4096_edges_per_s": 4096 / t_rbig,
        "exact_node_ms_wall": t_nine / 200 * 1e3,
        "exact_node_ms_cpu": CPU_TIMES["batch_9"] / 200 * 1e3,
        "ratio_node_exact_over_raster_wall": t_nine / t_rnine,
        "ratio_node_exact_over_raster_cpu": CPU_TIMES["batch_9"] / CPU_TIMES["raster_batch_9"],
        "ratio_4096_raster_over_exact": t_big / t_rbig,
        "target_node_ms": 0.3,
    }
    result = {
        "cloud_points": len(cloud),
        "density_pts_per_m2": DENSITY,
        "map_size_m": SIZE,
        "index_build_s": t_index,
        "edges_per_s": rate,
        "edges_per_cpu_s": {
            "batch_4096": 4096 / CPU_TIMES["batch_4096"],
            "batch_20480": 20480 / CPU_TIMES["batch_20480"],
            "batch_9": 1800 / CPU_TIMES["batch_9"],
            "baseline_loop_edge_features": 300 / CPU_TIMES["baseline_loop_edge_features"],
        },
        "load_average_1min": os.getloadavg()[0],
        "planner_call_ms": t_nine / 200 * 1e3,
        "ratio_4096_vs_loop": rate["batch_4096"] / rate["baseline_loop_edge_features"],
        "ratio_4096_vs_reference": rate["batch_4096"] / rate["baseline_reference_per_edge"],
        "ratio_9_vs_loop": rate["batch_9"] / rate["baseline_loop_edge_features"],
        "target_edges_per_s": 20000,
        "meets_target": rate["batch_4096"] >= 20000,
        "meets_target_per_cpu_second": 4096 / CPU_TIMES["batch_4096"] >= 20000,
        "raster_path": raster,
        "reference_check": {"edges": n_ref, "max_grid_diff_m": grid_err, "max_point_count_diff": count_err},
        "mean_points_per_edge": float(vec.n_points.mean()),
        "timing": f"best of {rep} (shared 2-core machine)",
        "machine": platform.processor() or platform.machine(),
    }
    print(f"cloud: {len(cloud):,} points ({SIZE:.0f} m × {SIZE:.0f} m at {DENSITY:.0f} pts/m²), index {t_index:.2f} s")
    for k, v in rate.items():
        print(f"  {k:32s} {v:10,.0f} edges/s")
    print(f"  batch_4096 per CPU-second            {result['edges_per_cpu_s']['batch_4096']:10,.0f} edges/s"
          f"  (load average {result['load_average_1min']:.1f} on {os.cpu_count()} CPUs)")
    print(f"  planner call (9 edges)           {result['planner_call_ms']:10.2f} ms")
    print(f"  ratio 4096-batch / per-edge loop {result['ratio_4096_vs_loop']:10.1f}×")
    print(f"  ratio 4096-batch / reference     {result['ratio_4096_vs_reference']:10.1f}×")
    print(f"  ratio 9-batch / per-edge loop    {result['ratio_9_vs_loop']:10.1f}×")
    print(f"  reference check on {n_ref} edges: max grid diff {grid_err:.2e} m, max point-count diff {count_err}")
    print(f"  target ≥ 20,000 edges/s in big batches: wall {'met' if result['meets_target'] else 'NOT met'}, "
          f"per CPU-second {'met' if result['meets_target_per_cpu_second'] else 'NOT met'}")
    print(f"  raster path (sub {RASTER_SUB}, built in {t_raster_build:.2f} s): node (9 edges) "
          f"{raster['node_ms_wall']:.3f} ms wall, {raster['node_ms_cpu']:.3f} ms CPU "
          f"(exact {raster['exact_node_ms_wall']:.3f} / {raster['exact_node_ms_cpu']:.3f}: "
          f"×{raster['ratio_node_exact_over_raster_wall']:.1f} wall, "
          f"×{raster['ratio_node_exact_over_raster_cpu']:.1f} CPU); 16 nodes per call "
          f"{raster['node_ms_wall_16_nodes_per_call']:.3f} ms/node; 4096 batch {raster['batch_4096_edges_per_s']:,.0f} "
          f"edges/s (×{raster['ratio_4096_raster_over_exact']:.1f})")
    if args.families:
        result["families"] = family_stats(lattice, spec)
    if args.accuracy:
        result["raster_vs_exact"] = raster_accuracy(lattice, spec)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
