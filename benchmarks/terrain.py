"""Terrain benchmark: oriented-band queries on a 10-million-point cloud, and rasterisation.

Prints its figures and writes ``benchmarks/results/terrain.json``. Baselines measured in the same run:

* band queries: brute force (arc coordinates of every point, vectorised numpy) against the `GridIndex`-backed
  `PointCloud.query_band`, both on the same subset (brute force on 10 M points per band would take minutes);
* rasterisation: `scipy.stats.binned_statistic_2d` (cell means, no hole filling) against `rasterise`
  (cell means + linear hole filling).

Usage: ``python benchmarks/terrain.py [--points 10000000] [--subset 1000000]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from joulepath.features.grid import SWATH_HALF_WIDTH as HALF_WIDTH  # the 0.75 m wheel-trace swath
from joulepath.lattice import Lattice
from joulepath.terrain import PointCloud, rasterise, sample_cloud
from joulepath.terrain.families import generate
from joulepath.terrain.pointcloud import arc_coordinates

START, LENGTH = -0.3125, 2.0  # rear axle at the start to front axle at the end of a 1.375 m primitive


def best_of(fn, repeat: int) -> float:
    """Least wall time [s] of ``repeat`` calls (the least disturbed by other load)."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def random_edges(rng: np.random.Generator, m: int, side: float) -> tuple[np.ndarray, np.ndarray]:
    lat = Lattice()
    poses = np.c_[rng.uniform(3.0, side - 3.0, (m, 2)), rng.uniform(-np.pi, np.pi, m)]
    return poses, lat.curvature(rng.integers(0, lat.n, m))


def brute_force(cloud: PointCloud, poses: np.ndarray, k: np.ndarray) -> list[np.ndarray]:
    """Point indices inside each band by testing every point against every band."""
    xy = cloud.points[:, :2]
    out = []
    for b in range(len(poses)):
        s, d = arc_coordinates(xy, poses[b : b + 1], k[b : b + 1], START + LENGTH / 2, np.zeros(len(xy), int))
        out.append(np.flatnonzero((np.abs(d) <= HALF_WIDTH) & (s >= START) & (s <= START + LENGTH)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=10_000_000)
    ap.add_argument("--subset", type=int, default=1_000_000, help="points of the brute-force comparison")
    ap.add_argument("--density", type=float, default=256.0)
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("results") / "terrain.json")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    res: dict = {"machine": {"cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0],
                             "python": platform.python_version(), "numpy": np.__version__}}

    side = float(np.sqrt(args.points / args.density))
    t = time.perf_counter()
    hm = generate("met", size=round(side, 1), resolution=0.125, seed=0)
    t_gen = time.perf_counter() - t
    t = time.perf_counter()
    cloud = sample_cloud(hm, density=args.points / (hm.bounds[2] * hm.bounds[3]), noise=0.005, seed=0)
    t_sample = time.perf_counter() - t
    t = time.perf_counter()
    cloud.index  # noqa: B018  (build the grid index and its bucket-sorted copy)
    cloud._sorted_xy  # noqa: B018
    t_index = time.perf_counter() - t
    print(f"cloud: {len(cloud):,} points over {side:.0f} × {side:.0f} m "
          f"(generate {t_gen:.1f} s, sample {t_sample:.1f} s, index {t_index:.2f} s)")
    res["cloud"] = {"points": len(cloud), "side_m": side, "generate_s": t_gen, "sample_s": t_sample,
                    "index_build_s": t_index}

    # ---- band queries on the full cloud
    res["band_query"] = {}
    for m in (9, 1000):
        poses, k = random_edges(rng, m, side)
        hits = cloud.query_band(poses, k, LENGTH, HALF_WIDTH, start=START)
        dt = best_of(lambda poses=poses, k=k: cloud.query_band(poses, k, LENGTH, HALF_WIDTH, start=START), 5)
        per_band = len(hits.point_idx) / m
        res["band_query"][f"batch_{m}"] = {"bands_per_s": m / dt, "s_per_call": dt, "points_per_band": per_band}
        print(f"band queries, batches of {m:4d}: {m / dt:9.0f} bands/s ({1e3 * dt:.2f} ms per call, "
              f"{per_band:.0f} points per band)")

    # ---- brute force vs index on a subset
    # A compact square of the cloud at the full density, so each band holds as many points as on the full cloud.
    sub_side = float(np.sqrt(args.subset / args.density))
    inside = np.all(cloud.points[:, :2] < sub_side, axis=1)
    sub = PointCloud(cloud.points[inside])
    poses, k = random_edges(rng, 20, sub_side)
    truth = brute_force(sub, poses, k)
    hits = sub.query_band(poses, k, LENGTH, HALF_WIDTH, start=START)
    for b in range(len(poses)):  # the benchmark checks itself: same points either way
        assert np.array_equal(np.sort(hits.point_idx[hits.band_idx == b]), truth[b])
    t_brute = best_of(lambda: brute_force(sub, poses, k), 2) / len(poses)
    t_index = best_of(lambda: sub.query_band(poses, k, LENGTH, HALF_WIDTH, start=START), 5) / len(poses)
    res["band_query"]["brute_force_subset"] = {"points": len(sub), "side_m": sub_side, "brute_s_per_band": t_brute,
                                               "index_s_per_band": t_index, "speedup": t_brute / t_index}
    print(f"brute force on {len(sub):,} points: {1e3 * t_brute:.1f} ms/band vs index {1e3 * t_index:.3f} ms/band "
          f"→ {t_brute / t_index:.0f}× faster (same hits)")

    # ---- rasterisation
    from scipy.stats import binned_statistic_2d

    res["rasterise"] = {}
    for r in (0.125, 0.0625):
        t = time.perf_counter()
        out = rasterise(cloud, r)
        t_ras = time.perf_counter() - t
        x0, y0 = out.origin
        edges_x = x0 - r / 2 + r * np.arange(out.shape[1] + 1)
        edges_y = y0 - r / 2 + r * np.arange(out.shape[0] + 1)
        t = time.perf_counter()
        ref = binned_statistic_2d(cloud.points[:, 1], cloud.points[:, 0], cloud.points[:, 2], "mean",
                                  bins=[edges_y, edges_x]).statistic
        t_ref = time.perf_counter() - t
        ok = np.isfinite(ref)
        agree = float(np.max(np.abs(ref[ok] - out.z[ok])))
        res["rasterise"][f"res_{r}"] = {"cells": int(out.z.size), "coverage": float(ok.mean()), "rasterise_s": t_ras,
                                        "binned_statistic_2d_s": t_ref, "ratio": t_ref / t_ras,
                                        "max_diff_on_covered_cells_m": agree}
        print(f"rasterise at {r} m: {out.shape[1]}×{out.shape[0]} cells, {100 * ok.mean():.0f}% covered, "
              f"{t_ras:.2f} s incl. hole filling; binned_statistic_2d (means only) {t_ref:.2f} s "
              f"→ ratio {t_ref / t_ras:.1f}; max |Δ| on covered cells {agree:.1e} m")

    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
