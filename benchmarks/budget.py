"""Fit and check the per-edge uncertainty of the shipped models, and the path-energy distribution of docs/battery.md.

1. Held-out edges: two datasets collected on MET terrains the shipped models never trained on (terrain and sample
   seeds 150 and 151, 20 m maps; training used seeds 100 and 101, docs/reproduce.md)::

       T=runs/battery/terrains/met-150.npz
       joulepath terrain generate --family met --size 20 --resolution 0.0625 --seed 150 --out $T
       joulepath collect --terrain $T -n 400 --seed 150 --out runs/battery/data/met-150 --timestep 0.002
       (the same with 151; scripts: runs/battery/collect.sh is not kept, these lines are the recipe)

   The `ResidualSpread` of each model is fitted on met-150 and its calibration (fraction of edges inside their
   central P-interval, P = 0.5, 0.8, 0.95; NLL) measured on met-151, against a constant-σ baseline.
2. Held-out drives: ``--paths`` seeded start–goal problems (``--min-distance``–``--max-distance`` m) on met-151,
   planned with conv1d (the default planner), every edge driven alone from its nominal pose (per-edge) and the
   whole path in one closed-loop drive (driven). The correlation of consecutive edges' standardised residuals
   (per-edge truth) checks the independence assumption; path-level calibration: the fraction of driven paths
   within their P-quantile, with ρ = 0 and with the measured ρ.
3. Writes each model's spread (with its measured ρ) to ``src/joulepath/models/shipped/<model>.spread.json`` and
   the figures to ``--out``.

    PYTHONPATH=src python benchmarks/budget.py --data runs/battery/data --out benchmarks/results/budget.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from scipy.stats import norm

from joulepath.dataset import dataset_terrain
from joulepath.models import load_model
from joulepath.models.data import load_dataset
from joulepath.models.uncertainty import (
    ResidualSpread,
    UncertainEnergyModel,
    gaussian_nll,
    interval_coverage,
    spread_features,
    spread_path,
)
from joulepath.planning import Planner
from joulepath.planning.budget import path_energy
from joulepath.planning.problems import sample_problems
from joulepath.rover import default_spec
from joulepath.sim import Simulator

MODELS = ("conv1d", "conv1d+", "ramp")
LEVELS = (0.5, 0.8, 0.95)


def _lag_corr(seqs: list[np.ndarray], lag: int) -> tuple[float, int]:
    a = np.concatenate([s[:-lag] for s in seqs if s.size > lag] or [np.zeros(0)])
    b = np.concatenate([s[lag:] for s in seqs if s.size > lag] or [np.zeros(0)])
    if a.size < 3:
        return float("nan"), int(a.size)
    return float(np.corrcoef(a, b)[0, 1]), int(a.size)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("runs/battery/data"))
    ap.add_argument("--fit", default="met-150")
    ap.add_argument("--test", default="met-151")
    ap.add_argument("--paths", type=int, default=24)
    ap.add_argument("--min-distance", type=float, default=5.0)
    ap.add_argument("--max-distance", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/budget.json"))
    ap.add_argument("--no-write-spreads", action="store_true")
    args = ap.parse_args()
    t0 = time.perf_counter()
    spec = default_spec()
    fit, test = (load_dataset(args.data / n, spec=spec) for n in (args.fit, args.test))
    report: dict = {"fit_dataset": f"{args.fit} ({len(fit)} edges)", "test_dataset": f"{args.test} ({len(test)} edges)",
                    "models": {}}
    models = {m: load_model(m, spec=spec) for m in MODELS}
    spreads: dict[str, ResidualSpread] = {}
    for name, model in models.items():
        rows = {}
        for key, data in (("fit", fit), ("test", test)):
            edges = data.edges()
            pred = model.predict(edges)
            res = (data.energy_consumed - data.energy_recovered) - pred.net
            rows[key] = (spread_features(edges, pred), res)
        sp = ResidualSpread().fit(*rows["fit"])
        sp.meta = {"model": name, "fitted_on": f"{args.data.name}/{args.fit}", "n": len(fit)}
        spreads[name] = sp
        x, r = rows["test"]
        std = sp.std(x)
        const = np.full(r.size, float(np.std(rows["fit"][1])))
        report["models"][name] = {
            "coef": sp.coef_.tolist(),
            "test_residual_mean_j": float(np.mean(r)), "test_residual_std_j": float(np.std(r)),
            "test_mae_j": float(np.mean(np.abs(r))),
            "coverage_spread": interval_coverage(r, std, LEVELS), "nll_spread": gaussian_nll(r, std),
            "coverage_constant": interval_coverage(r, const, LEVELS), "nll_constant": gaussian_nll(r, const),
            "coverage_spread_fit": interval_coverage(rows["fit"][1], sp.std(rows["fit"][0]), LEVELS),
            "mean_std_j": float(np.mean(std)), "constant_std_j": float(const[0]),
        }
        row = report["models"][name]
        print(name, json.dumps(row["coverage_spread"]), f"nll {row['nll_spread']:.3f}",
              f"(const {row['nll_constant']:.3f})",
              flush=True)

    # --- held-out drives on the test terrain -------------------------------------------------------------------
    terrain = dataset_terrain(args.data / args.test)
    sim = Simulator(terrain.heightmap, spec, timestep=test.timestep)
    problems = sample_problems([terrain], args.paths, seed=args.seed, min_distance=args.min_distance,
                               max_distance=args.max_distance)
    planner = Planner(models["conv1d"], terrain)
    paths = []
    for pr in problems:
        res = planner.plan(np.array(pr.start), np.array(pr.goal))
        if not res.found or len(res.primitives) < 2:
            continue
        per = sim.drive(res.poses[:-1], res.primitives)
        drv = sim.drive_path(res.poses, res.primitives, goal=res.goal)
        paths.append({"problem": pr.id, "poses": res.poses, "prims": res.primitives,
                      "per_edge": np.asarray(per.energy_consumed - per.energy_recovered, dtype=float),
                      "per_ok": bool(np.all(np.asarray(per.status) == "ok")),
                      "driven": float(drv.energy), "driven_ok": bool(drv.complete),
                      "driven_edges": np.asarray(drv.per_edge, dtype=float)})
        print(f"{pr.id}: {len(res.primitives)} edges, per-edge {paths[-1]['per_edge'].sum():.1f} J, driven "
              f"{drv.energy:.1f} J ({drv.status})", flush=True)
    from joulepath.features.edges import EdgeBatch

    report["paths"] = {"n": len(paths), "planned_with": "conv1d (default planner)",
                       "problems": f"{args.paths} seeded ({args.seed}), {args.min_distance}-{args.max_distance} m"}
    for name, model in models.items():
        um = UncertainEnergyModel(model, spreads[name])
        z_seq, zd_seq, stats = [], [], []
        for p in paths:
            edges = EdgeBatch(p["poses"][:-1], p["prims"], terrain, spec=spec)
            pred, std = um.predict_distribution(edges)
            p.setdefault("pred", {})[name] = (np.asarray(pred.net), std)
            if p["per_ok"]:
                z_seq.append((p["per_edge"] - pred.net) / std)
            if p["driven_ok"]:
                zd_seq.append((p["driven_edges"] - pred.net) / std)
        rho1, n1 = _lag_corr(z_seq, 1)
        rho2, n2 = _lag_corr(z_seq, 2)
        rho1d, _ = _lag_corr(zd_seq, 1)
        rho = float(np.clip(rho1, 0.0, 0.99)) if np.isfinite(rho1) else 0.0
        spreads[name].edge_correlation = rho
        calib = {}
        for label, r in (("independent", 0.0), ("ar1_measured", rho), ("full", 1.0)):
            within = {f"{lv:g}": [] for lv in LEVELS}
            for p in paths:
                if not p["driven_ok"]:
                    continue
                mu, s = p["pred"][name]
                dist = path_energy(mu, s, rho=r)
                for lv in LEVELS:
                    within[f"{lv:g}"].append(p["driven"] <= dist.quantile(lv))
            calib[label] = {k: float(np.mean(v)) if v else float("nan") for k, v in within.items()}
        pe_paths = [p for p in paths if p["per_ok"]]
        pe_cal = {}
        for lv in LEVELS:
            pe_cal[f"{lv:g}"] = float(np.mean([p["per_edge"].sum() <= path_energy(*p["pred"][name], rho=rho)
                                               .quantile(lv) for p in pe_paths])) if pe_paths else float("nan")
        stats = {"lag1_corr_per_edge": rho1, "lag1_pairs": n1, "lag2_corr_per_edge": rho2, "lag2_pairs": n2,
                 "lag1_corr_driven": rho1d, "rho_used": rho,
                 "path_within_quantile_driven": calib, "path_within_quantile_per_edge_ar1": pe_cal,
                 "driven_paths": int(sum(p["driven_ok"] for p in paths)),
                 "path_z_driven": [float((p["driven"] - p["pred"][name][0].sum())
                                         / path_energy(*p["pred"][name], rho=rho).std)
                                   for p in paths if p["driven_ok"]]}
        report["models"][name]["paths"] = stats
        print(name, f"rho1 {rho1:.3f} (n {n1}) rho2 {rho2:.3f} driven rho1 {rho1d:.3f}", json.dumps(calib), flush=True)
    report["z_for_levels"] = {f"{lv:g}": float(norm.ppf(lv)) for lv in LEVELS}
    report["wall_s"] = time.perf_counter() - t0
    if not args.no_write_spreads:
        for name, sp in spreads.items():
            sp.save(spread_path(name))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {args.out} ({report['wall_s']:.0f} s)")


if __name__ == "__main__":
    main()
