"""Path tracking of planned paths (issue 10): cross-track error, goal miss, completed drives, faults by kind.

Problems of 5–15 m (`sample_problems`, seed ``--seed``) on ``met`` terrains (20 m, seeds ``--met-seeds``) and a few
on held-out rough families (``utias``, ``seeker``, ``quarry``, ``gravelpit``; 20 m, seed 3); each is planned with
the shipped ``conv1d`` model (the `Planner` defaults, goal radius 0.5 m) and the found path is driven once
closed-loop at the rover's 0.2 m/s (`Simulator.drive_path`, `PreviewTracker`, terminal approach to the goal
point). Per drive: status, cross-track RMS / max over the planned edges [m], the pivot's distance to the goal
where the last planned edge ended ("plan end miss") and after the terminal approach ("goal miss", the issue's
definition), the approach's manoeuvre, energy and time, the driven energy of the planned edges.

    nice -n 19 .venv/bin/python benchmarks/tracking.py [--quick] [--resume]

Prints the figures and writes benchmarks/results/tracking.json (rewritten atomically after every drive;
``--resume`` keeps the drives already in it for the same settings).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from joulepath.fileio import write_json
from joulepath.models import load_model
from joulepath.planning import Planner
from joulepath.planning.problems import sample_problems
from joulepath.rover import default_spec
from joulepath.sim import Simulator
from joulepath.terrain import Terrain, sample_cloud
from joulepath.terrain.families import generate

OUT = Path(__file__).parent / "results" / "tracking.json"
HELD_OUT = ("utias", "seeker", "quarry", "gravelpit")
TARGETS = {"cross_track_rms_m": 0.05, "cross_track_max_m": 0.15, "goal_miss_m": 0.3}
"""Issue 10's tracking targets on met at 0.2 m/s."""


def terrain(family: str, seed: int, size: float = 20.0) -> Terrain:
    hm = generate(family, size=size, resolution=0.0625, seed=seed)
    return Terrain(sample_cloud(hm, density=256.0, seed=0), hm, f"{family}-{seed}")


def drive_one(planner: Planner, sim: Simulator, start: np.ndarray, goal: np.ndarray) -> dict:
    """Plan, drive and measure one problem."""
    t0 = time.perf_counter()
    plan = planner.plan(start, goal)
    t_plan = time.perf_counter() - t0
    row: dict = {"found": bool(plan.found), "reason": plan.reason, "plan_s": t_plan}
    if not plan.found or len(plan.primitives) == 0:
        return row
    t0 = time.perf_counter()
    r = sim.drive_path(plan.poses, plan.primitives, goal=goal)
    last = r.edge_end_poses[-1]
    row.update(
        edges=len(plan.primitives), path_m=float(len(plan.primitives) * planner.lattice.length),
        status=r.status, complete=r.complete, edges_completed=r.edges_completed,
        cross_track_rms_m=r.cross_track_rms_m, cross_track_max_m=r.cross_track_max_m,
        plan_end_miss_m=float(np.hypot(*(plan.poses[-1, :2] - goal))),
        drive_end_miss_m=float(np.hypot(*(last[:2] - goal))) if np.isfinite(last).all() else None,
        goal_miss_m=r.goal_miss_m, approach_segments=r.approach_segments, approach_energy=r.approach_energy,
        approach_duration_s=r.approach_duration_s, energy=r.energy, steering_energy=r.steering_energy,
        predicted_energy=float(np.sum(plan.energy_net)), duration_s=r.duration_s,
        drive_s=time.perf_counter() - t0,
    )
    return row


def summary(rows: list[dict]) -> dict:
    """Figures over the drives of ``rows`` (found plans only)."""
    driven = [r for r in rows if r.get("found") and "status" in r]
    done = [r for r in driven if r["complete"]]
    faults: dict[str, int] = {}
    for r in driven:
        if not r["complete"]:
            faults[r["status"]] = faults.get(r["status"], 0) + 1

    def rng(key: str, rs: list[dict]) -> list[float] | None:
        v = [r[key] for r in rs if np.isfinite(r[key])]
        return [float(min(v)), float(np.median(v)), float(max(v))] if v else None

    out = {
        "problems": len(rows), "found": sum(bool(r.get("found")) for r in rows), "driven": len(driven),
        "complete": len(done), "complete_share": len(done) / len(driven) if driven else None,
        "faults": faults,
        "min_median_max": {k: rng(k, done) for k in ("cross_track_rms_m", "cross_track_max_m", "plan_end_miss_m",
                                                     "goal_miss_m", "approach_energy", "approach_duration_s")},
    }
    out["meets_targets"] = {k: (sum(r[k] <= v for r in done), len(done)) for k, v in TARGETS.items()}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--met-seeds", default="21,22,23,24")
    ap.add_argument("--per-met", type=int, default=6, help="problems per met terrain")
    ap.add_argument("--held-out", type=int, default=2, help="problems per held-out family")
    ap.add_argument("--seed", type=int, default=0, help="problem sampling seed")
    ap.add_argument("--quick", action="store_true", help="one met terrain, 3 problems, no held-out families")
    ap.add_argument("--resume", action="store_true")
    args = ap.parse_args()
    met_seeds = [int(s) for s in args.met_seeds.split(",")]
    per_met, held = args.per_met, args.held_out
    if args.quick:
        met_seeds, per_met, held = met_seeds[:1], 3, 0
    settings = {"met_seeds": met_seeds, "per_met": per_met, "held_out": held, "seed": args.seed}
    done: dict[str, dict] = {}
    if args.resume and OUT.exists():
        old = json.loads(OUT.read_text())
        if old.get("settings") == settings:
            done = {r["id"]: r for r in old.get("drives", [])}
    spec = default_spec()
    model = load_model("conv1d", spec=spec)
    jobs = [("met", s, per_met) for s in met_seeds] + [(f, 3, held) for f in HELD_OUT if held > 0]
    rows: list[dict] = []
    load0 = os.getloadavg()[0]
    t_all = time.perf_counter()
    for family, tseed, n in jobs:
        ter = terrain(family, tseed)
        problems = sample_problems([ter], n, seed=args.seed, min_distance=5.0, max_distance=15.0)
        planner = Planner(model, ter)
        with Simulator(ter.heightmap, spec=spec) as sim:
            for p in problems:
                pid = f"{ter.name}/{p.id}"
                if pid in done:
                    rows.append(done[pid])
                    continue
                row = {"id": pid, "family": family, "start": list(p.start), "goal": list(p.goal),
                       "distance_m": p.distance}
                row.update(drive_one(planner, sim, np.array(p.start), np.array(p.goal)))
                rows.append(row)
                print(f"{pid:22s} {row.get('status', row['reason']):9s} "
                      + (f"rms {row['cross_track_rms_m'] * 100:4.1f} max {row['cross_track_max_m'] * 100:4.1f} cm  "
                         f"plan end {row['plan_end_miss_m']:.2f} -> goal miss {row['goal_miss_m']:.2f} m "
                         f"({row['approach_segments']} arcs, {row['approach_energy']:.1f} J)"
                         if "status" in row else ""), flush=True)
                write_json(OUT, {"settings": settings, "drives": rows})
    met = [r for r in rows if r["family"] == "met"]
    other = [r for r in rows if r["family"] != "met"]
    doc = {
        "settings": settings, "machine": platform.platform(), "loadavg_start": load0,
        "wall_s": time.perf_counter() - t_all, "model": "conv1d (shipped)", "speed_m_s": spec.control.speed,
        "targets": TARGETS, "met": summary(met), "held_out": summary(other), "drives": rows,
    }
    write_json(OUT, doc)
    for name in ("met", "held_out"):
        s = doc[name]
        if not s["driven"]:
            continue
        print(f"\n{name}: {s['driven']} drives of {s['problems']} problems, {s['complete']} complete "
              f"({s['complete_share']:.0%}), faults {s['faults']}")
        for k, v in s["min_median_max"].items():
            if v:
                print(f"  {k:22s} min {v[0]:.3f}  median {v[1]:.3f}  max {v[2]:.3f}")
        print(f"  within targets (of complete drives): {s['meets_targets']}")


if __name__ == "__main__":
    main()
