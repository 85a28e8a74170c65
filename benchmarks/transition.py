"""Fit the transition term on collected primitive pairs and report it on held-out pairs.

    python benchmarks/transition.py DIR [DIR ...] [--write-params]

Each DIR is a pair collection (`joulepath collect --pairs`); the shard files present are read (a collection cut
short contributes the shards it finished). Pairs with sample_id % 4 == 3 are held out; the fit
(`joulepath.models.transition.fit_transition`: NNLS on [1, |Δκ|, Δκ²]) uses the rest. Writes
benchmarks/results/transition.json (fit, held-out R² and MAE per terrain, binned means) and
benchmarks/results/transition_pairs.csv (every usable pair: poses, primitives, energies — enough to re-derive
the fit). Every terrain weighs the same in the fit. ``--write-params`` also replaces the shipped parameters
(models/shipped/transition.json), fitted on all usable pairs.
"""

from __future__ import annotations

import argparse
import csv
import glob
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from joulepath.fileio import atomic_path, write_json
from joulepath.models.transition import SHIPPED_TRANSITION, fit_transition, pair_targets

RESULTS = Path(__file__).parent / "results"
COLUMNS = ("sample_id", "x", "y", "yaw", "prev_primitive", "primitive", "prev_curvature", "curvature", "status",
           "energy_consumed", "energy_recovered", "steering_energy", "prev_energy", "settled_energy",
           "prev_settled_energy")


def read_pairs(path: Path) -> pa.Table:
    files = sorted(glob.glob(str(path / "shards" / "*.parquet")))
    if not files:
        raise SystemExit(f"{path}: no shard files")
    return pa.concat_tables([pq.read_table(f) for f in files])


def scores(y: np.ndarray, pred: np.ndarray) -> dict[str, float]:
    ss = float(np.sum((y - y.mean()) ** 2))
    return {"n": int(y.size), "r2": float(1.0 - np.sum((y - pred) ** 2) / ss) if ss > 0 else float("nan"),
            "mae_j": float(np.mean(np.abs(y - pred))), "mean_j": float(y.mean()),
            "mae_per_edge_protocol_j": float(np.mean(np.abs(y)))}  # T = 0: what the per-edge protocol predicts


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dirs", nargs="+", type=Path)
    ap.add_argument("--write-params", action="store_true")
    args = ap.parse_args()
    parts = {}
    rows = []
    for d in args.dirs:
        t = read_pairs(d)
        name = d.name
        pk, k, y = pair_targets(t)
        ids = t.column("sample_id").to_numpy()
        status = np.asarray(t.column("status").to_pylist())
        prev = t.column("prev_primitive").to_numpy()
        full = {c: t.column(c).to_pylist() for c in COLUMNS}
        tt = (np.asarray(full["prev_energy"], dtype=float) + np.asarray(full["energy_consumed"], dtype=float)
              - np.asarray(full["energy_recovered"], dtype=float) + np.asarray(full["steering_energy"], dtype=float)
              - np.asarray(full["settled_energy"], dtype=float) - np.asarray(full["prev_settled_energy"], dtype=float))
        usable = (status == "ok") & (prev >= 0) & np.isfinite(tt)
        parts[name] = {"prev_k": pk, "k": k, "y": y, "held": ids[usable] % 4 == 3,
                       "n_rows": int(t.num_rows), "status": {s: int((status == s).sum()) for s in sorted(set(status))}}
        for i in np.flatnonzero(usable):
            rows.append([name] + [full[c][i] for c in COLUMNS] + [float(tt[i])])
    cat = {key: np.concatenate([p[key] for p in parts.values()]) for key in ("prev_k", "k", "y", "held")}
    train = ~cat["held"]
    # every terrain weighs the same in the fit, whatever its pair count (the flat pairs are the cleanest, not
    # the most representative)
    size = np.concatenate([np.full(p["y"].size, (~p["held"]).sum()) for p in parts.values()])
    size_all = np.concatenate([np.full(p["y"].size, p["y"].size) for p in parts.values()])
    fits = {}
    for label, intercept in (("with_offset", True), ("no_offset", False)):
        p = fit_transition(cat["prev_k"][train], cat["k"][train], cat["y"][train], intercept=intercept,
                           weights=1.0 / size[train])
        held = {"all": scores(cat["y"][~train], p.pair_energy(cat["prev_k"][~train], cat["k"][~train]))}
        for name, q in parts.items():
            h = q["held"]
            held[name] = scores(q["y"][h], p.pair_energy(q["prev_k"][h], q["k"][h]))
        fits[label] = {"coef_abs_dk": p.coef[0], "coef_dk2": p.coef[1], "offset_per_edge_j": p.offset,
                       "held_out": held}
    bins = {}
    for name, q in parts.items():
        dk = np.abs(q["k"] - q["prev_k"])
        levels = np.unique(np.round(dk, 2))
        bins[name] = [{"abs_dk": float(v), "n": int((np.round(dk, 2) == v).sum()),
                       "mean_j": float(q["y"][np.round(dk, 2) == v].mean()),
                       "sd_j": float(q["y"][np.round(dk, 2) == v].std())} for v in levels]
    report = {"datasets": {n: {"rows": q["n_rows"], "usable": int(q["y"].size), "status": q["status"]}
                           for n, q in parts.items()},
              "held_out_rule": "sample_id % 4 == 3", "fits": fits, "binned": bins}
    RESULTS.mkdir(exist_ok=True)
    write_json(RESULTS / "transition.json", report, indent=1)
    with atomic_path(RESULTS / "transition_pairs.csv") as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["dataset", *COLUMNS, "transition_energy"])
        for r in rows:
            w.writerow([f"{v:.6g}" if isinstance(v, float) else v for v in r])
    if args.write_params:
        p = fit_transition(cat["prev_k"], cat["k"], cat["y"], intercept=True, weights=1.0 / size_all,
                           fit={"pairs": int(cat["y"].size), "datasets": sorted(parts),
                                "held_out": fits["with_offset"]["held_out"],
                                "source": "benchmarks/results/transition_pairs.csv (benchmarks/transition.py)"})
        p.save(SHIPPED_TRANSITION)
    for label, f in fits.items():
        print(label, {k: round(v, 3) for k, v in f.items() if k != "held_out"},
              {n: (round(s["r2"], 3), round(s["mae_j"], 2), round(s["mae_per_edge_protocol_j"], 2), s["n"])
               for n, s in f["held_out"].items()})


if __name__ == "__main__":
    main()
