"""Fit and check the per-edge uncertainty of the shipped models, and the path-energy distribution of docs/battery.md.

1. Held-out edges: two datasets collected on MET terrains the shipped models never trained on (terrain and sample
   seeds 150 and 151, 20 m maps; training used seeds 100 and 101, docs/reproduce.md)::

       T=runs/battery/terrains/met-150.npz
       joulepath terrain generate --family met --size 20 --resolution 0.0625 --seed 150 --out $T
       joulepath collect --terrain $T -n 400 --seed 150 --out runs/battery/data/met-150 --timestep 0.002
       (the same with 151; scripts: runs/battery/collect.sh is not kept, these lines are the recipe)

   The `ResidualSpread` of each model is fitted on met-150 and its calibration (fraction of edges inside their
   central P-interval, P = 0.5, 0.8, 0.95; NLL) measured on met-151, against a constant-σ baseline.
2. Held-out drives: ``--paths`` seeded start–goal problems (``--min-distance``–``--max-distance`` m) on each
   terrain, planned with conv1d (the default planner), every edge driven alone from its nominal pose (per-edge) and
   the whole path in one closed-loop drive (driven). On met-150's paths: the correlation of consecutive edges'
   standardised residuals (per-edge truth; checks the independence assumption, gives ρ) and the `DriveOverhead`
   (driven minus per-edge energy of each edge, against the curvature change). On met-151's paths: path-level
   calibration, the fraction of driven paths within their P-quantile, for ρ = 0, the measured ρ and ρ = 1.
3. ``--adapt-only FILE``: the online adaptation core (`AdaptiveEnergyModel`) on rovers the models were not made
   for (12 kg payload; 3× rolling resistance), per-edge error after 5, 10, 20 measured edges (`_adaptation`).
4. Writes each model's spread (with its measured ρ) to ``src/joulepath/models/shipped/<model>.spread.json`` and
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
from joulepath.features.edges import EdgeBatch
from joulepath.lattice import Lattice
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
from joulepath.planning.budget import NO_OVERHEAD, DriveOverhead, path_energy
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


def _drive_paths(data_dir: Path, model: object, spec: object, args: argparse.Namespace, seed: int) -> list[dict]:
    """Plan ``args.paths`` seeded problems on a dataset's terrain with ``model``; drive each path per edge and whole."""
    terrain = dataset_terrain(data_dir)
    from joulepath.dataset import read_manifest

    sim = Simulator(terrain.heightmap, spec, timestep=read_manifest(data_dir)["config"].get("timestep"))
    problems = sample_problems([terrain], args.paths, seed=seed, min_distance=args.min_distance,
                               max_distance=args.max_distance)
    planner = Planner(model, terrain)
    out = []
    for pr in problems:
        res = planner.plan(np.array(pr.start), np.array(pr.goal))
        if not res.found or len(res.primitives) < 2:
            continue
        per = sim.drive(res.poses[:-1], res.primitives)
        drv = sim.drive_path(res.poses, res.primitives, goal=res.goal)
        out.append({"problem": pr.id, "poses": res.poses, "prims": res.primitives, "terrain": terrain,
                    "per_edge": np.asarray(per.energy_consumed - per.energy_recovered, dtype=float),
                    "per_ok": bool(np.all(np.asarray(per.status) == "ok")),
                    "driven": float(drv.energy), "driven_ok": bool(drv.complete),
                    "driven_edges": np.asarray(drv.per_edge, dtype=float)})
        print(f"{data_dir.name} {pr.id}: {len(res.primitives)} edges, per-edge {out[-1]['per_edge'].sum():.1f} J, "
              f"driven {drv.energy:.1f} J ({drv.status})", flush=True)
    return out


def _adaptation(args: argparse.Namespace, spec: object) -> dict:
    """Per-edge error of `AdaptiveEnergyModel` after 5, 10, 20 measured edges on a rover the model was not made for.

    ``args.adapt_edges`` edges of the test dataset (its poses and primitives) are driven by the simulator with a
    changed rover (12 kg payload on the axles; three times the rolling resistance); the model keeps predicting with
    its own rover's features. For each of ``args.adapt_orders`` random orders, the first n edges update the model and
    the error is measured on the edges after the first 20 (the same edges for every n).
    """
    import dataclasses

    from joulepath.models.adaptive import AdaptiveEnergyModel

    test = load_dataset(args.data / args.test, spec=spec)
    idx = np.random.default_rng(args.seed).choice(len(test), size=min(args.adapt_edges, len(test)), replace=False)
    data = test.take(np.sort(idx))
    terrain = dataset_terrain(args.data / args.test)
    rovers = {
        "payload_12kg": dataclasses.replace(spec, mass=dataclasses.replace(
            spec.mass, front_axle=spec.mass.front_axle + 6.0, rear_axle=spec.mass.rear_axle + 6.0)),
        "rolling_x3": dataclasses.replace(spec, contact=dataclasses.replace(
            spec.contact, rolling_friction=3.0 * spec.contact.rolling_friction)),
    }
    out: dict = {"edges": len(data), "orders": args.adapt_orders, "dataset": args.test, "rovers": {}}
    for rname, rover in rovers.items():
        sim = Simulator(terrain.heightmap, rover, timestep=test.timestep)
        res = sim.drive(data.poses, data.primitives)
        ok = np.asarray(res.status) == "ok"
        truth = np.asarray(res.energy_consumed - res.energy_recovered, dtype=float)
        row: dict = {"ok": int(ok.sum()), "mean_net_j": float(np.mean(truth[ok]))}
        for name in ("conv1d", "ramp"):
            model = load_model(name, spec=spec)
            spread = ResidualSpread.load(spread_path(name))
            sub = data.take(np.flatnonzero(ok))
            y = truth[ok]
            edges = sub.edges()
            errs = {n: [] for n in (0, 5, 10, 20)}
            rng = np.random.default_rng(args.seed + 1)
            for _ in range(args.adapt_orders):
                order = rng.permutation(len(sub))
                held = order[20:]
                for n in errs:
                    ad = AdaptiveEnergyModel(model, spread=spread)
                    if n:
                        ad.update(edges.subset(order[:n]), y[order[:n]])
                    pred = ad.predict(edges.subset(held)).net
                    errs[n].append(float(np.mean(np.abs(pred - y[held]))))
            row[name] = {f"mae_after_{n}_j": float(np.mean(v)) for n, v in errs.items()}
            print(rname, name, json.dumps(row[name]), flush=True)
        out["rovers"][rname] = row
    return out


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
    ap.add_argument("--adapt-only", type=Path, default=None,
                    help="Only measure the online adaptation (needs the shipped spreads); write its JSON here.")
    ap.add_argument("--adapt-edges", type=int, default=120)
    ap.add_argument("--adapt-orders", type=int, default=20)
    args = ap.parse_args()
    if args.adapt_only is not None:
        t0 = time.perf_counter()
        res = _adaptation(args, default_spec())
        res["wall_s"] = time.perf_counter() - t0
        args.adapt_only.parent.mkdir(parents=True, exist_ok=True)
        args.adapt_only.write_text(json.dumps(res, indent=1) + "\n")
        print(f"wrote {args.adapt_only} ({res['wall_s']:.0f} s)")
        return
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
        sp.meta = {"model": name, "fitted_on": str(args.data / args.fit), "n": len(fit)}
        spreads[name] = sp
        x, r_raw = rows["test"]
        r = r_raw - sp.bias(x)  # residual about the spread's (bias-corrected) mean
        std = sp.std(x)
        const = np.full(r.size, float(np.std(rows["fit"][1])))
        report["models"][name] = {
            "coef": sp.coef_.tolist(),
            "mean_coef": sp.mean_coef_.tolist(),
            "test_residual_mean_j": float(np.mean(r_raw)), "test_residual_std_j": float(np.std(r_raw)),
            "test_mae_j": float(np.mean(np.abs(r_raw))), "test_mae_bias_corrected_j": float(np.mean(np.abs(r))),
            "coverage_spread": interval_coverage(r, std, LEVELS), "nll_spread": gaussian_nll(r, std),
            "coverage_constant": interval_coverage(r_raw, const, LEVELS), "nll_constant": gaussian_nll(r_raw, const),
            "coverage_spread_fit": interval_coverage(rows["fit"][1] - sp.bias(rows["fit"][0]),
                                                     sp.std(rows["fit"][0]), LEVELS),
            "mean_std_j": float(np.mean(std)), "constant_std_j": float(const[0]),
        }
        row = report["models"][name]
        print(name, json.dumps(row["coverage_spread"]), f"nll {row['nll_spread']:.3f}",
              f"(const {row['nll_constant']:.3f})",
              flush=True)

    # --- held-out drives: fit ρ and the drive overhead on the fit terrain, check calibration on the test terrain ---
    paths = {key: _drive_paths(args.data / name, models["conv1d"], spec, args, seed)
             for key, name, seed in (("fit", args.fit, args.seed), ("test", args.test, args.seed + 1))}
    report["paths"] = {k: {"n": len(v), "driven_ok": int(sum(p["driven_ok"] for p in v))} for k, v in paths.items()}
    report["paths"]["planned_with"] = "conv1d (default planner: lattice, bound heuristic, eps 12)"
    report["paths"]["problems"] = f"{args.paths} per terrain, {args.min_distance}-{args.max_distance} m"
    both = [p for p in paths["fit"] if p["driven_ok"] and p["per_ok"]]
    lat = Lattice()
    o_rows = [(np.abs(np.diff(np.concatenate([[0.0], lat.curvature(p["prims"])]))), p["driven_edges"] - p["per_edge"])
              for p in both]
    dk = np.concatenate([r[0] for r in o_rows])
    o = np.concatenate([r[1] for r in o_rows])
    a_mat = np.column_stack([np.ones_like(dk), dk])
    coef, *_ = np.linalg.lstsq(a_mat, o, rcond=None)
    tau = float(np.std(o - a_mat @ coef, ddof=2))
    overhead = DriveOverhead(offset_j=float(coef[0]), per_turn_j=float(coef[1]), std_j=tau)
    report["drive_overhead"] = {"offset_j": overhead.offset_j, "per_turn_j": overhead.per_turn_j,
                                "std_j": overhead.std_j, "edges": int(o.size),
                                "mean_overhead_j": float(np.mean(o)),
                                "lag1_corr": _lag_corr([r[1] - np.column_stack([np.ones_like(r[0]), r[0]]) @ coef
                                                        for r in o_rows], 1)[0]}
    print("drive overhead", json.dumps(report["drive_overhead"]), flush=True)
    for name, model in models.items():
        um = UncertainEnergyModel(model, spreads[name])
        for key in paths:
            for p in paths[key]:
                edges = EdgeBatch(p["poses"][:-1], p["prims"], p["terrain"], spec=spec)
                pred, std = um.predict_distribution(edges)
                p.setdefault("pred", {})[name] = (np.asarray(pred.net), std)
        z_fit = [(p["per_edge"] - p["pred"][name][0]) / p["pred"][name][1] for p in paths["fit"] if p["per_ok"]]
        z_test = [(p["per_edge"] - p["pred"][name][0]) / p["pred"][name][1] for p in paths["test"] if p["per_ok"]]
        rho1, n1 = _lag_corr(z_fit, 1)
        rho2, n2 = _lag_corr(z_fit, 2)
        rho1t, n1t = _lag_corr(z_test, 1)
        rho = float(np.clip(rho1, 0.0, 0.99)) if np.isfinite(rho1) else 0.0
        spreads[name].edge_correlation = rho
        calib = {}
        variants = (("independent_no_overhead", 0.0, NO_OVERHEAD), ("independent", 0.0, overhead),
                    ("ar1_measured", rho, overhead), ("full_correlation", 1.0, overhead))
        test_ok = [p for p in paths["test"] if p["driven_ok"]]
        for label, r, ov in variants:
            within = {f"{lv:g}": [] for lv in LEVELS}
            for p in test_ok:
                mu, sd = p["pred"][name]
                dist = path_energy(mu, sd, rho=r, curvatures=lat.curvature(p["prims"]), overhead=ov)
                for lv in LEVELS:
                    within[f"{lv:g}"].append(p["driven"] <= dist.quantile(lv))
            calib[label] = {k: float(np.mean(v)) if v else float("nan") for k, v in within.items()}
        per_ok = [p for p in paths["test"] if p["per_ok"]]
        pe_cal = {f"{lv:g}": float(np.mean([p["per_edge"].sum() <= path_energy(*p["pred"][name], rho=rho)
                                            .quantile(lv) for p in per_ok])) if per_ok else float("nan")
                  for lv in LEVELS}
        report["models"][name]["paths"] = {
            "lag1_corr_fit": rho1, "lag1_pairs_fit": n1, "lag2_corr_fit": rho2, "lag2_pairs_fit": n2,
            "lag1_corr_test": rho1t, "lag1_pairs_test": n1t, "rho_used": rho,
            "driven_within_quantile_test": calib, "per_edge_total_within_quantile_test": pe_cal,
            "driven_paths_test": len(test_ok)}
        print(name, f"rho1 {rho1:.3f} (n {n1}) rho2 {rho2:.3f} test rho1 {rho1t:.3f}", json.dumps(calib),
              json.dumps(pe_cal), flush=True)
    report["z_for_levels"] = {f"{lv:g}": float(norm.ppf(lv)) for lv in LEVELS}
    report["wall_s"] = time.perf_counter() - t0
    if not args.no_write_spreads:
        for name, sp in spreads.items():
            sp.meta["drive_overhead"] = report["drive_overhead"]
            sp.save(spread_path(name))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {args.out} ({report['wall_s']:.0f} s)")


if __name__ == "__main__":
    main()
