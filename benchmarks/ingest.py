"""Ingest error against the simulator's own meter, by telemetry rate and cut mode (docs/ros.md, section 3).

Two lattice drives (``seeker`` seed 3: 4 edges; ``utias`` seed 2: 5 edges) are
recorded with `record_drive`, written as bags at 1000 … 20 Hz with and without the ``/plan`` topic, ingested, and
each segment's E_c and E_r compared with `Simulator.drive_path`'s wheel meter, relative to the segment's E_c + E_r.

    .venv/bin/python benchmarks/ingest.py

Prints one Markdown table row per (rate, cut mode); about 30 s on 2 cores.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from joulepath.lattice import Lattice
from joulepath.sim import Simulator
from joulepath.sim.ingest import ingest, record_drive, write_drive_bag
from joulepath.terrain.convert import sample_cloud
from joulepath.terrain.families import generate

DRIVES = (("seeker", 3, [4, 6, 3, 4], (3.0, 3.0, 0.4)), ("utias", 2, [4, 3, 4, 5, 4], (3.0, 4.0, 0.0)))
EVERY = (1, 2, 5, 10, 20, 50)  # of the 1 ms physics steps: 1000 … 20 Hz


def main() -> None:
    lattice = Lattice()
    rows: dict[tuple[bool, int], list[tuple]] = {}
    for family, seed, prims, start in DRIVES:
        hm = generate(family, size=12.0, resolution=0.0625, seed=seed)
        plan = [np.array(start)]
        for p in prims:
            plan.append(lattice.end_poses(plan[-1][None], np.array([p]))[0])
        plan = np.array(plan)
        with Simulator(hm) as sim:
            log, res = record_drive(sim, plan[:-1], np.array(prims))
        cloud = sample_cloud(hm, density=64.0, seed=0).points
        kept = res.edges_completed
        e_c, e_r = res.wheel_consumed, res.wheel_recovered
        with tempfile.TemporaryDirectory() as tmp:
            d = Path(tmp)
            for every in EVERY:
                for with_plan in (True, False):
                    name = f"{every}{'p' if with_plan else 'f'}"
                    bag = write_drive_bag(log, d / f"bag{name}", cloud=cloud, every=every,
                                          plan=plan if with_plan else None)
                    s = ingest(bag, d / f"ds{name}")
                    m = s.n_segments
                    throughput = e_c[:m] + e_r[:m]
                    dc = np.abs(s.energy_consumed - e_c[:m])
                    dr = np.abs(s.energy_recovered - e_r[:m])
                    rows.setdefault((not with_plan, every), []).append(
                        (m, kept, (dc / throughput).max(), (dc / throughput).mean(), (dr / throughput).max(),
                         dc.max(), dr.max()))
    print("| telemetry | cut on | segments found | max ΔE_c | mean ΔE_c | max ΔE_r | max ΔE_c [J] | max ΔE_r [J] |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for (free, every), v in sorted(rows.items()):
        print(f"| {1000 / every:.0f} Hz | {'free drive' if free else 'plan'} | {sum(x[0] for x in v)}/"
              f"{sum(x[1] for x in v)} | {100 * max(x[2] for x in v):.2f} % | {100 * np.mean([x[3] for x in v]):.2f} % "
              f"| {100 * max(x[4] for x in v):.2f} % | {max(x[5] for x in v):.2f} J | {max(x[6] for x in v):.2f} J |")


if __name__ == "__main__":
    main()
