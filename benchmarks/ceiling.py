"""Ground-truth ceiling: how repeatable the simulator's energy is, and the R² a perfect model could reach (issue 12).

On each test family (met, utias, seeker, quarry, gravelpit, at a seed no training mixture uses) and one held-out
kind (``boulders``, `joulepath.terrain.heldout`), draws ``--edges`` traversable edges as collection draws them and
drives each from ``--perturbations`` starts perturbed by N(0, 3 mm) in x and y and N(0, 0.5°) in heading
(`joulepath.evaluation.ceiling`). Reports per terrain and target (E_c, E_r, net) the ceiling R² = 1 − σ²_within /
σ²_total, the within-edge and total standard deviations and the MAE floor, and writes JSON (atomically). Each
terrain's result is written as it finishes, and a rerun skips the terrains already in the file with the same
settings (resumable); ``--merge`` adds the terrains of other runs' files (each row keeps its own settings), so
terrains can run in parallel processes or with fewer edges where time is short.

    nice -n 19 python benchmarks/ceiling.py --edges 100 --perturbations 5 --out benchmarks/results/ceiling.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

from joulepath.evaluation.ceiling import Perturbation, measure_ceiling
from joulepath.fileio import write_json
from joulepath.terrain.families import generate
from joulepath.terrain.heldout import generate_heldout

TERRAINS = ("met", "utias", "seeker", "quarry", "gravelpit", "heldout:boulders")
SEED = 9001
"""Terrain seed: outside every seed range of the training mixture (`joulepath.sim.collection.mixture`)."""


def terrain(name: str, size: float, seed: int):
    if name.startswith("heldout:"):
        return generate_heldout(name.split(":", 1)[1], size=size, seed=seed)
    return generate(name, size=size, seed=seed)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--edges", type=int, default=100)
    ap.add_argument("--perturbations", type=int, default=5)
    ap.add_argument("--size", type=float, default=20.0)
    ap.add_argument("--seed", type=int, default=SEED)
    ap.add_argument("--terrains", nargs="*", default=list(TERRAINS))
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/ceiling.json"))
    ap.add_argument("--table", action="store_true", help="print the Markdown table of --out and exit (no drives)")
    ap.add_argument("--merge", type=Path, nargs="*", default=None,
                    help="add the terrains of these result files to --out (a later file wins) and exit")
    args = ap.parse_args()
    if args.table:
        print(markdown_table(json.loads(args.out.read_text())))
        return
    if args.merge is not None:
        doc = json.loads(args.out.read_text()) if args.out.is_file() else {"terrains": {}}
        for name, row in doc["terrains"].items():  # rows of a single run: give them their run's settings
            row.setdefault("settings", doc.get("settings"))
            if name in TERRAINS and row["settings"]:
                row.setdefault("terrain_seed", row["settings"]["seed"] + TERRAINS.index(name))
        for part in args.merge:
            other = json.loads(part.read_text())
            for name, row in other["terrains"].items():
                row.setdefault("settings", other.get("settings"))
                doc["terrains"][name] = row
        write_json(args.out, doc)
        return
    pert = Perturbation()
    settings = {"edges": args.edges, "perturbations": args.perturbations, "size": args.size, "seed": args.seed,
                "position_sigma_m": pert.position_sigma, "yaw_sigma_rad": pert.yaw_sigma, "resolution": 0.0625}
    old = json.loads(args.out.read_text()) if args.out.is_file() else {}
    results = old.get("terrains", {}) if old.get("settings") == settings else {}
    for row in results.values():
        row.setdefault("settings", settings)
    doc = {"settings": settings, "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                                            "load_average_start": os.getloadavg()[0]}, "terrains": results}
    t_all = time.perf_counter()
    for i, name in enumerate(args.terrains):
        if name in results:
            print(f"{name}: kept from {args.out}")
            continue
        k = TERRAINS.index(name) if name in TERRAINS else i  # a terrain's seed does not depend on --terrains
        hm = terrain(name, args.size, args.seed + k)
        t0 = time.perf_counter()
        cpu0 = time.process_time()
        res = measure_ceiling(hm, name, args.edges, args.perturbations, seed=args.seed + k, perturbation=pert)
        row = res.to_json()
        row["wall_seconds"] = time.perf_counter() - t0
        row["cpu_seconds"] = time.process_time() - cpu0
        row["load_average_end"] = os.getloadavg()[0]
        row["terrain_seed"] = args.seed + k
        row["settings"] = settings  # per terrain: a merged file may hold terrains run with fewer edges
        results[name] = row
        write_json(args.out, doc)
        f = row["targets"]
        print(f"{name}: {row['edges']} edges × {row['perturbations']} drives ({row['drive_seconds']:.0f} s); "
              + "; ".join(f"{t} R²_ceil {f[t]['r2_ceiling']:.4f} sd_w {f[t]['sd_within']:.3f} J "
                          f"sd_tot {f[t]['sd_total']:.2f} J" for t in f), flush=True)
    doc["wall_seconds_this_run"] = time.perf_counter() - t_all
    write_json(args.out, doc)


def markdown_table(doc: dict) -> str:
    """docs/models.md's Ceiling table from a results document."""
    lines = ["| terrain | edges × drives | ok drives | R²_ceil E_c | R²_ceil E_r | R²_ceil net | σ_within net [J] | "
             "σ_total net [J] | MAE floor net [J] | mean net [J] | CPU s |",
             "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for name, row in doc["terrains"].items():
        f = row["targets"]
        n_drives = row["edges_requested_driven"] * row["perturbations"]
        ok = row["status_counts"].get("ok", 0)
        lines.append(
            f"| {name} | {row['edges']} × {row['perturbations']} | {ok}/{n_drives} | "
            f"{f['consumption']['r2_ceiling']:.4f} | {f['recovery']['r2_ceiling']:.4f} | "
            f"{f['total']['r2_ceiling']:.4f} | {f['total']['sd_within']:.2f} | {f['total']['sd_total']:.2f} | "
            f"{f['total']['mae_floor']:.2f} | {f['total']['mean']:.2f} | {row['cpu_seconds']:.0f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
