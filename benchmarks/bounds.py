"""Validate the physics lower bound of `joulepath.rover.bounds` on simulated edges.

Drives seeded random edges (uniform primitive, heading and admissible position, as dataset collection draws
them) on small maps of the met, utias, quarry and ramps families with the MuJoCo simulator, and compares each
fault-free edge's net energy with the bound *without* slack: violations, the worst shortfall (which sets the
slack) and the margin. Prints figures and writes JSON.

    python benchmarks/bounds.py --per-terrain 80 --out benchmarks/results/bounds.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from joulepath.lattice import Lattice
from joulepath.rover import default_spec
from joulepath.rover.bounds import BOUND_RISE_FACTOR, BOUND_SLACK_J, EnergyBound, wheel_height
from joulepath.sim.collection.sampling import PoseSampler, sample_starts
from joulepath.sim.simulator import Protocol, Simulator
from joulepath.terrain.families import generate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-terrain", type=int, default=80)
    ap.add_argument("--size", type=float, default=12.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/bounds.json"))
    args = ap.parse_args()
    spec, lattice = default_spec(), Lattice()
    rows = []
    t0 = time.perf_counter()
    for k, family in enumerate(("met", "utias", "quarry", "ramps")):
        hm = generate(family, size=args.size, seed=args.seed + k)
        sim = Simulator(hm, spec, lattice)
        sampler = PoseSampler.for_rover(spec, lattice, Protocol().run_in_distance(spec.control.speed))
        poses, prims = sample_starts(hm, sampler, args.seed + 100 * k, np.arange(args.per_terrain))
        res = sim.drive(poses, prims)
        ends = lattice.end_poses(poses, prims)
        rise = wheel_height(hm, ends, spec) - wheel_height(hm, poses, spec)
        for i in np.flatnonzero(res.ok):
            rows.append((family, float(res.energy_net[i]), float(rise[i])))
        sim.close()
    fam = np.array([r[0] for r in rows])
    net, rise = np.array([r[1] for r in rows]), np.array([r[2] for r in rows])

    def margin(rise_factor: float) -> np.ndarray:
        return net - EnergyBound.from_spec(spec, 0.0, rise_factor).net(rise, lattice.length)

    short = margin(BOUND_RISE_FACTOR)
    out = {
        "rise_factor": BOUND_RISE_FACTOR,
        "worst_shortfall_by_rise_factor_j": {f"{r:.2f}": float(-margin(r).min()) for r in (1.0, 0.95, 0.9, 0.85, 0.8)},
        "edges_ok": len(rows),
        "seconds": time.perf_counter() - t0,
        "slack_j": BOUND_SLACK_J,
        "violations_no_slack": int((short < 0).sum()),
        "violations_with_slack": int((short < -BOUND_SLACK_J).sum()),
        "worst_shortfall_j": float(-short.min()),
        "margin_median_j": float(np.median(short)),
        "margin_p10_j": float(np.percentile(short, 10)),
        "net_median_j": float(np.median(net)),
        "per_family": {
            f: {"edges": int((fam == f).sum()), "violations_no_slack": int((short[fam == f] < 0).sum()),
                "min_margin_j": float(short[fam == f].min()), "median_margin_j": float(np.median(short[fam == f]))}
            for f in np.unique(fam)
        },
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2))
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
