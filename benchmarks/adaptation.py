"""Battery-aware missions, issue 13: the online-adaptation matrix and path-level calibration on closed-loop missions.

Every mission is `run_mission` — what ``joulepath drive`` runs — with the shipped conv1d (made for the default
rover, trained on MET seeds 100/101), its shipped spread, ``--replan-every 2`` and the 1 ms physics step, on a 16 m
terrain generated for the mission's seed (never a training seed) between a start and a goal ~10 m apart
(`sample_problems`, 9.5–10.5 m). Situations (the simulated rover is the truth; the model keeps its own spec):

* ``nominal``: the default rover on MET (the control, and held-out drives for the calibration);
* ``payload_12kg``: front and rear axle bodies 9 → 15 kg (a 12 kg payload, 25 → 37 kg);
* ``rolling_x3``: three times the rolling resistance: ``contact.rolling_friction`` 0.002 → 0.006 m (the simulator
  applies it as a Coulomb friction torque rolling_friction · m·g/4 on every wheel joint, `joulepath.rover.mjcf`),
  i.e. Crr 0.02 → 0.06, softer ground;
* ``gravelpit``: the default rover on the Gravelpit family (dense 2–5 cm stones), which the model never trained on;
* ``utias`` (calibration only, no adaptation runs): the default rover on the UTIAS family.

Each mission is driven as ``plain`` (no adaptation: the baseline) and ``adapt`` (``drive --adapt``: a fresh
`AdaptiveEnergyModel` per mission); the payload and rolling-resistance missions also as ``campaign`` (adaptation
carried over the situation's missions in seed order: a field team driving one rover all day; the only way 10 m
missions of ~8 edges reach "after 20 edges"). Per mission: each edge's prediction before it was driven (the plan's, and
the predictive mean and σ), its measured energy, the per-edge error in windows of 5 edges after 0, 5, 10, 20 edges
(campaign: counted over the campaign), the second-half error, the mission energies predicted and measured, reached.

Path-level calibration: over the ``plain`` missions of the default rover on held-out terrains, the fraction of
driven mission energies within their P-quantile (`Mission.energy_band`: spread σ, AR(1) ρ, drive overhead) for
P ∈ {0.5, 0.8, 0.9, 0.95}, per family and for ρ = 0 / measured / 1; and the lag-1 correlation of consecutive edges'
standardised driven residuals (the AR(1) assumption, checked on those drives).

Resumable per mission: every finished mission is written into ``--out`` at once (atomically) and skipped on a
re-run; a campaign resumes from its stored posterior. Run it under ``nice -n 19``::

    PYTHONPATH=src nice -n 19 python benchmarks/adaptation.py --out benchmarks/results/adaptation.json

Fresh seeds for a candidate adaptation (``EXTRA_ADAPTATIONS``), never used to select it (docs/battery.md, "A second
round")::

    PYTHONPATH=src nice -n 19 python benchmarks/adaptation.py --situations payload_12kg --seed-offset 30 \\
        --missions 20 --variants plain adapt adapt_net --skip-per-edge --out benchmarks/results/adaptation_fresh.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import norm

from joulepath.fileio import write_json
from joulepath.models import load_model
from joulepath.models.adaptive import AdaptiveEnergyModel, net_basis
from joulepath.models.uncertainty import ResidualSpread, spread_path
from joulepath.planning.budget import DRIVE_OVERHEAD
from joulepath.planning.mission import Mission, run_mission
from joulepath.planning.problems import sample_problems
from joulepath.rover import RoverSpec, default_spec
from joulepath.sim import Simulator
from joulepath.terrain import families
from joulepath.terrain.bundle import Terrain

MODEL = "conv1d"
LEVELS = (0.5, 0.8, 0.9, 0.95)
WINDOWS = (0, 5, 10, 20)
WINDOW = 5
VARIANTS = ("plain", "adapt", "campaign")
EXTRA_ADAPTATIONS: dict[str, dict[str, Any]] = {
    "adapt_net": {"basis": net_basis, "prior_std": [10.0, 2.0], "relative_std": 0.3},
    "adapt_net5": {"basis": net_basis, "prior_std": [10.0, 5.0], "relative_std": 0.0},
}
"""Candidate adaptations, driven only when named in ``--variants`` (a fresh posterior per mission, like ``adapt``,
which is the default `AdaptiveEnergyModel`): label → its keyword arguments."""
EXTRA_VARIANTS = tuple(EXTRA_ADAPTATIONS)


def rovers() -> dict[str, RoverSpec]:
    spec = default_spec()
    return {
        "default": spec,
        "payload_12kg": dataclasses.replace(spec, name="marcel-payload12", mass=dataclasses.replace(
            spec.mass, front_axle=spec.mass.front_axle + 6.0, rear_axle=spec.mass.rear_axle + 6.0)),
        "rolling_x3": dataclasses.replace(spec, name="marcel-rolling3", contact=dataclasses.replace(
            spec.contact, rolling_friction=3.0 * spec.contact.rolling_friction)),
    }


SITUATIONS: dict[str, dict[str, Any]] = {
    "nominal": {"family": "met", "rover": "default", "seed0": 260, "variants": ("plain", "adapt")},
    "payload_12kg": {"family": "met", "rover": "payload_12kg", "seed0": 270, "variants": VARIANTS},
    "rolling_x3": {"family": "met", "rover": "rolling_x3", "seed0": 280, "variants": VARIANTS},
    "gravelpit": {"family": "gravelpit", "rover": "default", "seed0": 290, "variants": ("plain", "adapt")},
    "utias": {"family": "utias", "rover": "default", "seed0": 210, "variants": ("plain",)},
}
"""Situation → terrain family, simulated rover, first terrain seed (seed0 + i for mission i), variants driven."""


def _terrain(family: str, seed: int, size: float) -> Terrain:
    return Terrain.from_heightmap(families.generate(family, size=size, resolution=0.0625, seed=seed),
                                  name=f"{family}-{seed}")


def _edges_json(m: Mission) -> list[dict[str, Any]]:
    return [{"predicted": e.predicted_energy, "mean": e.predicted_mean, "std": e.predicted_std,
             "measured": e.measured_energy, "curvature": e.curvature, "plan": e.plan, "status": e.status,
             "pose": [float(v) for v in e.pose], "primitive": int(e.primitive)}
            for e in m.edges]


def _mae(rows: list[dict[str, Any]], key: str = "predicted") -> float | None:
    ok = [r for r in rows if r["status"] == "ok"]
    return float(np.mean([abs(r["measured"] - r[key]) for r in ok])) if ok else None


def _windows(rows: list[dict[str, Any]], offset: int = 0) -> dict[str, float | None]:
    """MAE [J] of the edges k (counted from ``offset``) with n ≤ k < n + WINDOW, for n in WINDOWS."""
    out = {}
    for n in WINDOWS:
        sel = [r for i, r in enumerate(rows) if n <= i + offset < n + WINDOW]
        out[f"after_{n}"] = _mae(sel)
    return out


def _in_drive(rows: list[dict[str, Any]], overhead: bool = True) -> list[float]:
    """Each edge's predictive mean plus its drive-overhead mean [J] (what it should cost inside one drive); without
    ``overhead`` (an adapted mission, whose posterior learned it) the predictive mean alone."""
    if not overhead:
        return [r["mean"] for r in rows]
    out, prev_plan, prev_k = [], None, 0.0
    for r in rows:
        k0 = prev_k if r["plan"] == prev_plan else 0.0
        out.append(r["mean"] + DRIVE_OVERHEAD.offset_j + DRIVE_OVERHEAD.per_turn_j * abs(r["curvature"] - k0))
        prev_plan, prev_k = r["plan"], r["curvature"]
    return out


def _record(m: Mission, situation: str, seed: int, variant: str, offset: int, wall: float) -> dict[str, Any]:
    rows = _edges_json(m)
    half = len(rows) // 2
    band_mean, band_std = m.energy_band()
    drive_pred = _in_drive(rows, overhead=variant == "plain")
    rec = {
        "situation": situation, "seed": seed, "variant": variant, "reached": m.reached, "reason": m.reason,
        "fault": m.fault, "edges": len(rows), "campaign_offset": offset,
        "predicted_total_j": m.total_predicted_energy, "measured_total_j": m.total_measured_energy,
        "predicted_in_drive_j": float(band_mean[-1]) if len(rows) else None,
        "predicted_in_drive_std_j": float(band_std[-1]) if len(rows) else None,
        "mae_j": _mae(rows), "mae_first_half_j": _mae(rows[:half]), "mae_second_half_j": _mae(rows[half:]),
        "mae_second_half_vs_in_drive_mean_j": _mae([{**r, "d": d} for r, d in zip(rows, drive_pred, strict=True)]
                                                   [half:], "d"),
        "windows": _windows(rows), "campaign_windows": _windows(rows, offset) if variant == "campaign" else None,
        "edge_correlation": m.edge_correlation, "wall_s": wall, "edge_rows": rows,
    }
    if m.adaptation:
        rec["posterior"] = m.adaptation["posterior"]
    return rec


def _clean(obj: Any) -> Any:
    """NaN → None, recursively (strict JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    return obj


def run_missions(args: argparse.Namespace, doc: dict[str, Any]) -> None:
    spec = default_spec()
    model = load_model(MODEL, spec=spec)
    spread = ResidualSpread.load(spread_path(MODEL))
    rv = rovers()
    missions = doc.setdefault("missions", {})
    for sname in args.situations:
        sit = SITUATIONS[sname]
        rover = rv[sit["rover"]]
        n = args.missions if sname not in ("nominal", "utias", "gravelpit") else args.calibration_missions
        campaign: AdaptiveEnergyModel | None = None
        offset = 0
        for i in range(n):
            seed = sit["seed0"] + args.seed_offset + i
            terrain = None
            for variant in args.variants or sit["variants"]:
                key = f"{sname}/{seed}/{variant}"
                if variant == "campaign" and campaign is None:
                    campaign = AdaptiveEnergyModel(model, spread=spread, extra_std=DRIVE_OVERHEAD.std_j)
                if key in missions:  # resumed
                    if variant == "campaign" and missions[key].get("posterior"):
                        campaign.load_state(missions[key]["posterior"])
                        offset = missions[key]["campaign_offset"] + missions[key]["edges"]
                    continue
                if variant != "plain" and sit["rover"] == "default" and i >= args.adapt_seeds:
                    continue  # the extra default-rover seeds are for the calibration only
                if terrain is None:
                    terrain = _terrain(sit["family"], seed, args.size)
                    prob = sample_problems([terrain], 1, seed=seed, min_distance=9.5, max_distance=10.5, margin=2.0)[0]
                sim = Simulator(terrain.heightmap, rover)
                t0 = time.perf_counter()
                adapt: bool | AdaptiveEnergyModel = (
                    AdaptiveEnergyModel(model, spread=spread, extra_std=DRIVE_OVERHEAD.std_j,
                                        **EXTRA_ADAPTATIONS[variant]) if variant in EXTRA_ADAPTATIONS
                    else {"plain": False, "adapt": True, "campaign": campaign}[variant])
                try:
                    m = run_mission(model, terrain, np.array(prob.start), np.array(prob.goal), sim,
                                    replan_every=args.replan_every, max_edges=args.max_edges, adapt=adapt,
                                    spread=spread)
                finally:
                    sim.close()
                rec = _record(m, sname, seed, variant, offset, time.perf_counter() - t0)
                rec["problem"] = {"start": list(prob.start), "goal": list(prob.goal),
                                  "distance_m": float(np.hypot(*(np.array(prob.goal) - np.array(prob.start)[:2])))}
                if variant == "campaign":
                    offset += len(m.edges)
                missions[key] = _clean(rec)
                write_json(args.out, _clean({k: v for k, v in doc.items() if k != "_out"}))
                print(f"{key}: {m.reason}, {len(m.edges)} edges, predicted {m.total_predicted_energy:.1f} J, "
                      f"measured {m.total_measured_energy:.1f} J, 2nd-half MAE {rec['mae_second_half_j']} J "
                      f"({rec['wall_s']:.1f} s)", flush=True)


def per_edge_truth(doc: dict[str, Any], situations: list[str]) -> None:
    """Drive every edge of the default rover's ``plain`` missions alone from its nominal pose (the per-edge truth the
    models and the spread describe), into each edge row's ``alone``; resumable per mission."""
    spec = default_spec()
    for key, r in doc["missions"].items():
        if r["situation"] not in situations or r["variant"] != "plain" or not r["edge_rows"]:
            continue
        rows = r["edge_rows"]
        if "pose" not in rows[0] or "alone" in rows[0]:
            continue
        terrain = _terrain(SITUATIONS[r["situation"]]["family"], r["seed"], doc["setup"]["terrain_size_m"])
        sim = Simulator(terrain.heightmap, spec)
        try:
            res = sim.drive(np.array([x["pose"] for x in rows]), np.array([x["primitive"] for x in rows]))
        finally:
            sim.close()
        net = np.asarray(res.energy_consumed - res.energy_recovered, dtype=float)
        for x, v, st in zip(rows, net, res.status, strict=True):
            x["alone"] = float(v) if st == "ok" else None
        write_json(doc["_out"], _clean({k: v for k, v in doc.items() if k != "_out"}))
        print(f"{key}: per-edge truth of {len(rows)} edges", flush=True)


def _restd(doc: dict[str, Any], spread: ResidualSpread, keys: list[str]) -> dict[str, Any]:
    """A copy of the missions ``keys`` with each edge's predictive mean and σ recomputed with ``spread`` (the
    ``plain`` missions' plans do not depend on the spread, so this is what they would have recorded)."""
    from joulepath.features.edges import EdgeBatch
    from joulepath.models.uncertainty import UncertainEnergyModel

    model = UncertainEnergyModel(load_model(MODEL, spec=default_spec()), spread)
    out = {}
    for key in keys:
        r = json.loads(json.dumps(doc["missions"][key]))
        rows = r["edge_rows"]
        terrain = _terrain(SITUATIONS[r["situation"]]["family"], r["seed"], doc["setup"]["terrain_size_m"])
        edges = EdgeBatch(np.array([x["pose"] for x in rows]), np.array([x["primitive"] for x in rows]), terrain)
        pred, std = model.predict_distribution(edges)
        for x, mu, sd in zip(rows, np.asarray(pred.net), np.asarray(std), strict=True):
            x["mean"], x["std"] = float(mu), float(sd)
        r["edge_correlation"] = spread.edge_correlation
        out[key] = r
    return out


def refit(doc: dict[str, Any]) -> dict[str, Any]:
    """Refit conv1d's spread on the per-edge truth of MET + Gravelpit + UTIAS ``plain`` missions with even seeds,
    check per-edge and path-level calibration of the shipped (MET-only) and the refitted spread on the odd seeds."""
    from joulepath.features.edges import EdgeBatch
    from joulepath.models.uncertainty import interval_coverage, spread_features

    model = load_model(MODEL, spec=default_spec())
    shipped = ResidualSpread.load(spread_path(MODEL))
    keys = [k for k, r in doc["missions"].items() if r["variant"] == "plain" and r["fault"] is None
            and r["situation"] in ("nominal", "gravelpit", "utias") and r["edge_rows"]
            and "alone" in r["edge_rows"][0]]
    fit_keys = [k for k in keys if doc["missions"][k]["seed"] % 2 == 0]
    test_keys = [k for k in keys if doc["missions"][k]["seed"] % 2 == 1]

    def data(ks: list[str]) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
        xs, rs, seqs = [], [], []
        for k in ks:
            r = doc["missions"][k]
            rows = [x for x in r["edge_rows"] if x.get("alone") is not None]
            if not rows:
                continue
            terrain = _terrain(SITUATIONS[r["situation"]]["family"], r["seed"], doc["setup"]["terrain_size_m"])
            edges = EdgeBatch(np.array([x["pose"] for x in rows]), np.array([x["primitive"] for x in rows]), terrain)
            pred = model.predict(edges)
            xs.append(spread_features(edges, pred))
            rs.append(np.array([x["alone"] for x in rows]) - np.asarray(pred.net))
            seqs.append(len(rows))
        return np.concatenate(xs), np.concatenate(rs), seqs

    xf, rf, nf = data(fit_keys)
    xt, rt, nt = data(test_keys)
    new = ResidualSpread().fit(xf, rf)
    out: dict[str, Any] = {"fit_missions": len(fit_keys), "fit_edges": int(rf.size), "test_missions": len(test_keys),
                           "test_edges": int(rt.size)}
    for label, sp in (("shipped_met_only", shipped), ("refit_met_gravelpit_utias", new)):
        z = (rt - sp.bias(xt)) / sp.std(xt)
        seqs = np.split(z, np.cumsum(nt)[:-1])
        rho, pairs = _lag1(seqs)
        out[label] = {"per_edge_coverage_test": interval_coverage(rt - sp.bias(xt), sp.std(xt), LEVELS),
                      "per_edge_residual_mean_test_j": float(np.mean(rt - sp.bias(xt))),
                      "lag1_corr_alone_test": rho, "lag1_pairs": pairs}
    zf = (rf - new.bias(xf)) / new.std(xf)
    rho_fit, _ = _lag1(np.split(zf, np.cumsum(nf)[:-1]))
    new.edge_correlation = float(np.clip(rho_fit, 0.0, 0.99)) if rho_fit is not None else 0.0
    new.meta = {"model": MODEL, "fitted_on": "per-edge truth of the plain missions with even seeds of "
                "benchmarks/results/adaptation.json (MET 260-, Gravelpit 290-, UTIAS 210-)", "n": int(rf.size)}
    out["refit_spread"] = new.to_dict()
    for label, sp in (("shipped_met_only", shipped), ("refit_met_gravelpit_utias", new)):
        sub = {"missions": _restd(doc, sp, test_keys)}
        out[label]["path_calibration_test"] = calibration(sub, {"all": ["nominal", "gravelpit", "utias"],
                                                               "met": ["nominal"], "gravelpit": ["gravelpit"],
                                                               "utias": ["utias"]})
    return out


def replay(doc: dict[str, Any], adaptations: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Adaptation on the *same* edges as the baseline: each ``plain`` mission's edges in order, the measured energies
    of the first 2j edges (its re-plan cadence) updating a fresh `AdaptiveEnergyModel` before edges 2j, 2j+1 are
    predicted. The ``adapt`` missions drive other edges than ``plain`` ones (the posterior changes the plans), so
    this isolates the error of the predictions from the choice of edges. ``adaptations``: label → keyword arguments
    of `AdaptiveEnergyModel` (basis, prior_std, relative_std). Per situation and label: second-half MAE [J]."""
    from joulepath.features.edges import EdgeBatch

    model = load_model(MODEL, spec=default_spec())
    spread = ResidualSpread.load(spread_path(MODEL))
    every = int(doc["setup"]["replan_every"])
    out: dict[str, Any] = {}
    for _key, r in sorted(doc["missions"].items()):
        rows = r["edge_rows"]
        if r["variant"] != "plain" or not rows or "pose" not in rows[0] or r["fault"] is not None:
            continue
        terrain = _terrain(SITUATIONS[r["situation"]]["family"], r["seed"], doc["setup"]["terrain_size_m"])
        edges = EdgeBatch(np.array([x["pose"] for x in rows]), np.array([x["primitive"] for x in rows]), terrain)
        y = np.array([x["measured"] for x in rows])
        half = len(rows) // 2
        res = {"plain": float(np.mean(np.abs(y[half:] - np.array([x["predicted"] for x in rows])[half:])))}
        for label, kw in adaptations.items():
            ad = AdaptiveEnergyModel(model, spread=spread, extra_std=DRIVE_OVERHEAD.std_j, **kw)
            pred = np.zeros(len(rows))
            for j in range(0, len(rows), every):
                idx = np.arange(j, min(j + every, len(rows)))
                pred[idx] = ad.predict(edges.subset(idx)).net
                ad.update(edges.subset(idx), y[idx])
            res[label] = float(np.mean(np.abs(y[half:] - pred[half:])))
        out.setdefault(r["situation"], {})[str(r["seed"])] = res
    for per in out.values():
        labels = next(iter(per.values())).keys()
        per["mean"] = {k: float(np.mean([v[k] for s, v in per.items() if s != "mean"])) for k in labels}
    return out


REPLAY_ADAPTATIONS: dict[str, dict[str, Any]] = {
    "prior_10_5_5": {},  # the default: [1, E_c/10 J, E_r/10 J], prior (10, 5, 5)
    "prior_10_1_1": {"prior_std": [10.0, 1.0, 1.0]},  # the default before the mission benchmark
    "net_10_2_rel03": EXTRA_ADAPTATIONS["adapt_net"],  # net_basis [1, net/10 J], relative noise 0.3·|net|
    "net_10_2": {**EXTRA_ADAPTATIONS["adapt_net"], "relative_std": 0.0},
    "net_10_5": EXTRA_ADAPTATIONS["adapt_net5"],
}
"""The adaptations `replay` compares (label → `AdaptiveEnergyModel` keyword arguments)."""


def _lag1(seqs: list[np.ndarray]) -> tuple[float | None, int]:
    a = np.concatenate([s[:-1] for s in seqs if s.size > 1] or [np.zeros(0)])
    b = np.concatenate([s[1:] for s in seqs if s.size > 1] or [np.zeros(0)])
    return (float(np.corrcoef(a, b)[0, 1]) if a.size >= 3 else None), int(a.size)


def calibration(doc: dict[str, Any], groups: dict[str, list[str]]) -> dict[str, Any]:
    """Path-level calibration of the ``plain`` missions of the default rover: fraction of mission energies within
    their P-quantile, for each group of situations, under ρ = 0, the spread's ρ and ρ = 1; and the lag-1
    correlation of the standardised driven residuals (measured − mean − overhead) / sqrt(σ² + τ²)."""
    out: dict[str, Any] = {}
    tau = DRIVE_OVERHEAD.std_j
    for gname, sits in groups.items():
        recs = [r for r in doc["missions"].values()
                if r["situation"] in sits and r["variant"] == "plain" and r["fault"] is None and r["edges"] > 0]
        if not recs:
            continue
        res: dict[str, Any] = {"missions": len(recs)}
        z_seqs = []
        for r in recs:
            rows = r["edge_rows"]
            d = np.array(_in_drive(rows))
            sd = np.sqrt(np.array([x["std"] for x in rows]) ** 2 + tau**2)
            z_seqs.append((np.array([x["measured"] for x in rows]) - d) / sd)
        rho_hat, pairs = _lag1(z_seqs)
        zall = np.concatenate(z_seqs)
        res["lag1_corr_driven"] = rho_hat
        res["lag1_pairs"] = pairs
        res["lag1_band_95"] = float(1.96 / math.sqrt(pairs)) if pairs else None
        res["edge_z_mean"] = float(np.mean(zall))
        res["edge_z_std"] = float(np.std(zall))
        res["edges"] = int(zall.size)
        res["edge_within_central"] = {f"{p:g}": float(np.mean(np.abs(zall) <= norm.ppf(0.5 + 0.5 * p)))
                                      for p in LEVELS}
        rho_used = recs[0]["edge_correlation"]
        for label, rho in (("independent", 0.0), ("ar1_spread", rho_used), ("full_correlation", 1.0)):
            within = {f"{p:g}": [] for p in LEVELS}
            for r in recs:
                rows = r["edge_rows"]
                mu = np.array(_in_drive(rows))
                s = np.array([x["std"] for x in rows])
                lag = np.abs(np.subtract.outer(np.arange(s.size), np.arange(s.size)))
                var = float(s @ (rho**lag) @ s) + s.size * tau**2
                total = float(mu.sum())
                for p in LEVELS:
                    within[f"{p:g}"].append(r["measured_total_j"] <= total + norm.ppf(p) * math.sqrt(var))
            res[f"within_quantile_{label}"] = {k: float(np.mean(v)) for k, v in within.items()}
        res["rho_spread"] = rho_used
        res["measured_over_predicted_in_drive"] = float(np.mean([r["measured_total_j"] / r["predicted_in_drive_j"]
                                                                 for r in recs]))
        out[gname] = res
    return out


def summary(doc: dict[str, Any]) -> dict[str, Any]:
    """Per situation and variant: mean over missions of the window errors, second-half error, totals, reached."""
    out: dict[str, Any] = {}
    for sname in SITUATIONS:
        for variant in VARIANTS + EXTRA_VARIANTS:
            recs = [r for r in doc["missions"].values() if r["situation"] == sname and r["variant"] == variant]
            if not recs:
                continue

            def mean(vals: list[Any]) -> float | None:
                v = [x for x in vals if x is not None]
                return float(np.mean(v)) if v else None

            wkey = "campaign_windows" if variant == "campaign" else "windows"
            out.setdefault(sname, {})[variant] = {
                "missions": len(recs), "reached": sum(r["reached"] for r in recs),
                "mae_second_half_j": mean([r["mae_second_half_j"] for r in recs]),
                "mae_j": mean([r["mae_j"] for r in recs]),
                # pooled over every edge of the variant's missions in each window (campaign: campaign edge count)
                "windows_pooled": _pooled_windows(recs, campaign=variant == "campaign"),
                "windows_mean_of_missions": {k: mean([r[wkey][k] for r in recs]) for k in recs[0][wkey]},
                "predicted_total_j": mean([r["predicted_total_j"] for r in recs]),
                "measured_total_j": mean([r["measured_total_j"] for r in recs]),
                "edges": mean([r["edges"] for r in recs]),
            }
    return out


def _pooled_windows(recs: list[dict[str, Any]], *, campaign: bool) -> dict[str, Any]:
    errs: dict[int, list[float]] = {n: [] for n in WINDOWS}
    for r in sorted(recs, key=lambda r: r["seed"]):
        off = r["campaign_offset"] if campaign else 0
        for i, e in enumerate(r["edge_rows"]):
            for n in WINDOWS:
                if n <= i + off < n + WINDOW and e["status"] == "ok":
                    errs[n].append(abs(e["measured"] - e["predicted"]))
    return {f"after_{n}": {"mae_j": float(np.mean(v)) if v else None, "edges": len(v)} for n, v in errs.items()}


def _f(v: Any, spec: str = ".1f") -> str:
    return "—" if v is None else format(v, spec)


def markdown(doc: dict[str, Any]) -> str:
    """The tables of docs/battery.md from a results file: per mission, the windows, the calibration."""
    lines = ["| situation | seed | edges plain / adapt / campaign | 2nd-half error plain → adapt (campaign) [J] | "
             "ratio | mission energy measured / predicted, plain; adapt [J] | reached |",
             "| --- | ---: | --- | --- | ---: | --- | --- |"]
    ms = doc["missions"]
    for sname, sit in SITUATIONS.items():
        if "adapt" not in sit["variants"]:
            continue
        seeds = sorted({r["seed"] for r in ms.values() if r["situation"] == sname})
        for seed in seeds:
            rec = {v: ms.get(f"{sname}/{seed}/{v}") for v in sit["variants"]}
            if rec.get("plain") is None or rec.get("adapt") is None:
                continue
            p, a, c = rec["plain"], rec["adapt"], rec.get("campaign")
            camp = f" ({_f(c['mae_second_half_j'])})" if c else ""
            ratio = (a["mae_second_half_j"] / p["mae_second_half_j"]
                     if p["mae_second_half_j"] and a["mae_second_half_j"] is not None else None)
            lines.append(
                f"| {sname} | {seed} | {p['edges']} / {a['edges']} / {c['edges'] if c else '—'} | "
                f"{_f(p['mae_second_half_j'])} → {_f(a['mae_second_half_j'])}"
                f"{camp} | "
                f"{_f(ratio, '.2f')} | {p['measured_total_j']:.0f} / {p['predicted_total_j']:.0f}; "
                f"{a['measured_total_j']:.0f} / {a['predicted_total_j']:.0f} | "
                f"{'yes' if p['reached'] else p['reason']} / {'yes' if a['reached'] else a['reason']}"
                + (f" / {'yes' if c['reached'] else c['reason']}" if c else "") + " |")
    prev = sorted((r["situation"], r["seed"]) for r in ms.values() if r["variant"] == "adapt_net")
    if prev:
        lines += ["", "| situation | seed | edges plain / adapt / adapt_net "
                  "| 2nd-half error plain → adapt; adapt_net [J] | ratio adapt; adapt_net "
                  "| halved adapt; adapt_net | reached |",
                  "| --- | ---: | --- | --- | --- | --- | --- |"]
        for sname, seed in prev:
            p, a, q = (ms.get(f"{sname}/{seed}/{v}") for v in ("plain", "adapt", "adapt_net"))
            if p is None or a is None or q is None or not p["mae_second_half_j"]:
                continue
            ra, rq = a["mae_second_half_j"] / p["mae_second_half_j"], q["mae_second_half_j"] / p["mae_second_half_j"]
            lines.append(f"| {sname} | {seed} | {p['edges']} / {a['edges']} / {q['edges']} | "
                         f"{p['mae_second_half_j']:.1f} → {a['mae_second_half_j']:.1f}; {q['mae_second_half_j']:.1f} | "
                         f"{ra:.2f}; {rq:.2f} | {'yes' if ra <= 0.5 else 'no'}; {'yes' if rq <= 0.5 else 'no'} | "
                         + " / ".join("yes" if r["reached"] else r["reason"] for r in (p, a, q)) + " |")
    lines += ["", "| situation | variant | missions | error after 0 / 5 / 10 / 20 edges [J] (edges in window) | "
              "2nd-half error [J] | mission measured / predicted [J] |", "| --- | --- | ---: | --- | ---: | --- |"]
    for sname, rows in doc.get("summary", {}).items():
        for variant, r in rows.items():
            w = r["windows_pooled"]
            win = " / ".join(f"{_f(w[f'after_{n}']['mae_j'])} ({w[f'after_{n}']['edges']})" for n in WINDOWS)
            lines.append(f"| {sname} | {variant} | {r['missions']} | {win} | {_f(r['mae_second_half_j'])} | "
                         f"{_f(r['measured_total_j'], '.0f')} / {_f(r['predicted_total_j'], '.0f')} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/adaptation.json"))
    ap.add_argument("--situations", nargs="+", default=list(SITUATIONS), choices=list(SITUATIONS))
    ap.add_argument("--missions", type=int, default=5, help="Missions (seeds) per adaptation situation.")
    ap.add_argument("--calibration-missions", type=int, default=6,
                    help="Missions (seeds) per default-rover situation (nominal, gravelpit, utias).")
    ap.add_argument("--adapt-seeds", type=int, default=3,
                    help="Of the default-rover situations' missions, the first N are also driven with adaptation.")
    ap.add_argument("--seed-offset", type=int, default=0,
                    help="Mission i of a situation uses terrain seed seed0 + offset + i (fresh seeds: e.g. 5).")
    ap.add_argument("--variants", nargs="+", choices=VARIANTS + EXTRA_VARIANTS,
                    help="Drive these variants (default: the situation's).")
    ap.add_argument("--replan-every", type=int, default=2)
    ap.add_argument("--max-edges", type=int, default=20)
    ap.add_argument("--size", type=float, default=16.0)
    ap.add_argument("--skip-per-edge", action="store_true", help="Skip the per-edge truth and the spread refit.")
    ap.add_argument("--markdown", action="store_true", help="Only print the tables of an existing --out file.")
    args = ap.parse_args()
    doc: dict[str, Any] = json.loads(args.out.read_text()) if args.out.is_file() else {}
    if args.markdown:
        print(markdown(doc), end="")
        return
    doc["setup"] = {"model": MODEL, "replan_every": args.replan_every, "max_edges": args.max_edges,
                    "terrain_size_m": args.size, "problem_distance_m": [9.5, 10.5], "timestep_s": 0.001,
                    "window_edges": WINDOW, "situations": SITUATIONS,
                    "drive_overhead": dataclasses.asdict(DRIVE_OVERHEAD)}
    t0 = time.perf_counter()
    doc["_out"] = args.out
    run_missions(args, doc)
    if not args.skip_per_edge:
        per_edge_truth(doc, ["nominal", "gravelpit", "utias"])
    doc.pop("_out", None)
    doc["summary"] = summary(doc)
    doc["calibration"] = calibration(doc, {"met": ["nominal"], "gravelpit": ["gravelpit"], "utias": ["utias"],
                                           "all": ["nominal", "gravelpit", "utias"]})
    doc["replay"] = replay(doc, REPLAY_ADAPTATIONS)
    if not args.skip_per_edge:
        doc["refit"] = refit(doc)
    doc["wall_s_last_run"] = time.perf_counter() - t0
    write_json(args.out, _clean(doc))
    print(json.dumps(doc["summary"], indent=1))
    print(json.dumps(doc["calibration"], indent=1))


if __name__ == "__main__":
    main()
