"""Wheel-trace feature extraction throughput: edges/s on a 40 m × 40 m map sampled at 256 pts/m².

Patterns measured in one run on the same cloud:
  * planner: 9 successors of one node per call;
  * training: 4096 edges per call (and one 20,480-edge call, chunked internally);
  * baseline A: a Python loop calling ``edge_features`` on one edge at a time;
  * baseline B: a straightforward per-edge reference (boolean box mask over the whole cloud, polar coordinates
    around the turning centre, ``np.linalg.lstsq`` plane, ``np.interp`` hole filling), which also cross-checks
    the vectorised results.

    .venv/bin/python benchmarks/features.py [--quick] [--families]

``--families`` also reports, for 3,000 random edges on each procedural terrain family (seed 1, sampled at
256 pts/m²), the fraction that passes the safety check and how often each flag fires.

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--families", action="store_true", help="safety-check statistics per terrain family")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "features.json"))
    args = ap.parse_args()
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
    if args.families:
        result["families"] = family_stats(lattice, spec)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
