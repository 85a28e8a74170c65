"""Collection throughput: `joulepath.sim.collect.collect` against a bare `mujoco.rollout` of the same work.

Measured in one run, on the same terrain (a 16 m rough map at 6.25 cm written to a temporary .npz) and the same
N start poses and primitives:

* ``bare_rollout_2t`` / ``bare_rollout_1t``: `mujoco.rollout.Rollout` on the Simulator's own MjModel, initial
  states and control sequences (built beforehand, not timed), in batches of the Simulator's batch size, with 2
  and 1 threads. This is the physics alone.
* ``collect_w1``: the whole collection pipeline in one process (Simulator with its default 2 rollout threads):
  terrain loading, pose sampling, initial states, controls, rollout, energy meter, fault checks, Parquet
  writing, manifest.
* ``collect_w2``: the same with 2 worker processes of one single-threaded Simulator each (process start-up
  included).

Overhead = collect_w1 time / bare_rollout_2t time − 1 (target ≤ 10 %). Worker speed-up = collect_w1 / collect_w2
time; on a 2-core machine both use both cores, so about 1 is expected: workers pay off where cores outnumber
the rollout threads one process can keep busy, and on a Ray cluster.

Every run is repeated ``--rounds`` times in rotated order and the best wall time is reported (the machine is
shared); CPU seconds (this process, its threads and its finished worker processes) are reported beside it.

Run: ``.venv/bin/python benchmarks/sim.py [--trajectories 16] [--rounds 3] [--timestep 0.001]`` (≈ 2 min here).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from joulepath.lattice import Lattice
from joulepath.rover import default_spec
from joulepath.sim import Simulator
from joulepath.sim.collect import PoseSampler, collect, default_run_in, sample_starts
from joulepath.terrain import io as terrain_io
from joulepath.terrain.heightmap import HeightMap

RESULTS = Path(__file__).resolve().parent / "results" / "sim.json"
SEED = 2024


def rough_map(size: float = 16.0, res: float = 0.0625) -> HeightMap:
    """Rolling terrain: two slopes of a few degrees and 3 cm bumps (deterministic)."""
    n = int(round(size / res)) + 1
    x = np.arange(n) * res
    xx, yy = np.meshgrid(x, x)
    z = 0.4 * np.sin(xx / 3.0) * np.cos(yy / 4.0) + 0.03 * np.sin(3.1 * xx + 1.0) * np.sin(2.7 * yy)
    return HeightMap(z=z, resolution=res, origin=(0.0, 0.0))


def _cpu() -> float:
    """CPU seconds used so far by this process (all threads) and its finished children."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def bare_rollout(sim: Simulator, hm: HeightMap, n: int, nthread: int) -> tuple[float, float, int]:
    """Wall s, CPU s and total steps of rolling out the same n drives as `collect` with plain `mujoco.rollout`."""
    spec, lattice = sim.spec, sim.lattice
    sampler = PoseSampler.for_rover(spec, lattice, default_run_in(spec))
    poses, prims = sample_starts(hm, sampler, SEED, np.arange(n))
    k = lattice.curvature(prims)
    place = lattice.sample(poses, prims, np.array([-sim.protocol.run_in_distance(sim.speed)]))[:, 0, :]
    x0 = sim.initial_states(place, k)
    u = sim.controls(k)
    datas = [mujoco.MjData(sim.model) for _ in range(nthread)]
    steps = 0
    with mj_rollout.Rollout(nthread=nthread) as ro:
        t0, c0 = time.perf_counter(), _cpu()
        for lo in range(0, n, sim.batch_size):
            hi = min(n, lo + sim.batch_size)
            ro.rollout(sim.model, datas, x0[lo:hi], u[lo:hi], control_spec=mujoco.mjtState.mjSTATE_CTRL,
                       nstep=u.shape[1])
            steps += (hi - lo) * u.shape[1]
        return time.perf_counter() - t0, _cpu() - c0, steps


def timed_collect(terrain: Path, out: Path, n: int, workers: int, timestep: float) -> tuple[float, float, dict]:
    """Wall s, CPU s (this process and its worker processes) and status counts of one collection."""
    t0, c0 = time.perf_counter(), _cpu()
    summary = collect(terrain, out, n, SEED, workers=workers, timestep=timestep, shard_size=max(1, n // 4))
    return time.perf_counter() - t0, _cpu() - c0, summary.status_counts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trajectories", type=int, default=16)
    ap.add_argument("--timestep", type=float, default=0.001)
    ap.add_argument("--rounds", type=int, default=3, help="repeats of every run; the best is reported")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()
    n, dt = args.trajectories, args.timestep

    hm = rough_map()
    spec, lattice = default_spec(), Lattice()
    names = ["bare_rollout_2t", "collect_w1", "collect_w2", "bare_rollout_1t"]
    wall: dict[str, list[float]] = {k: [] for k in names}
    cpu: dict[str, list[float]] = {k: [] for k in names}
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        terrain = Path(tmp) / "rough.npz"
        terrain_io.write(hm, terrain)
        sim = Simulator(hm, spec=spec, lattice=lattice, timestep=dt)
        steps_per_traj = int(sim.controls(np.zeros(1)).shape[1])
        steps = n * steps_per_traj
        for r in range(args.rounds):
            # Rotated order each round, so that load from other processes hits every run alike.
            for name in names[r % 4:] + names[: r % 4]:
                if name.startswith("bare"):
                    w, c, _ = bare_rollout(sim, hm, n, 2 if name.endswith("2t") else 1)
                else:
                    w, c, counts = timed_collect(terrain, Path(tmp) / f"{name}-{r}", n, int(name[-1]), dt)
                wall[name].append(w)
                cpu[name].append(c)
        sim.close()
    load = max(load, os.getloadavg()[0])

    best = {k: min(v) for k, v in wall.items()}
    best_cpu = {k: min(v) for k, v in cpu.items()}
    result = {
        "trajectories": n,
        "timestep_s": dt,
        "steps_per_trajectory": steps_per_traj,
        "rounds": args.rounds,
        "map": {"size_m": 16.0, "resolution_m": 0.0625},
        "wall_s_best": best,
        "wall_s_all": wall,
        "cpu_s_best": best_cpu,
        "trajectories_per_s": {k: n / v for k, v in best.items()},
        "steps_per_s": {k: steps / v for k, v in best.items()},
        "collect_overhead_vs_bare_wall": best["collect_w1"] / best["bare_rollout_2t"] - 1.0,
        "collect_overhead_vs_bare_cpu": best_cpu["collect_w1"] / best_cpu["bare_rollout_2t"] - 1.0,
        "speedup_2_workers_vs_1": best["collect_w1"] / best["collect_w2"],
        "rollout_thread_speedup_2_vs_1": best["bare_rollout_1t"] / best["bare_rollout_2t"],
        "status_counts": counts,
        "machine": {"cpus": os.cpu_count(), "load_avg_1min_max": load, "python": platform.python_version(),
                    "mujoco": mujoco.__version__},
    }
    print(f"collection benchmark: {n} trajectories × {steps_per_traj} steps at {dt * 1e3:g} ms, 16 m map, "
          f"best of {args.rounds}; {os.cpu_count()} CPUs, load average up to {load:.1f}")
    print(f"{'run':18s} {'wall s':>8s} {'CPU s':>8s} {'traj/s':>8s} {'steps/s':>10s}")
    for k in names:
        print(f"{k:18s} {best[k]:8.2f} {best_cpu[k]:8.2f} {n / best[k]:8.2f} {steps / best[k]:10.0f}")
    ow, oc = result["collect_overhead_vs_bare_wall"], result["collect_overhead_vs_bare_cpu"]
    print(f"collect overhead vs bare rollout (2 threads each): wall {100 * ow:+.1f} %, CPU {100 * oc:+.1f} % "
          "(target ≤ 10 %)")
    print(f"speed-up 2 workers vs 1: {result['speedup_2_workers_vs_1']:.2f}×;  "
          f"bare rollout 2 threads vs 1: {result['rollout_thread_speedup_2_vs_1']:.2f}×")
    print(f"status: {counts}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
