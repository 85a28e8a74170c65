"""Collection throughput: `joulepath.sim.collection.collect` against a bare `mujoco.rollout` of the same work.

Measured in one run, on the same terrain (a 16 m rough map at 6.25 cm written to a temporary .npz) and the same
N start poses and primitives:

* ``bare_rollout_2t`` / ``bare_rollout_1t``: `mujoco.rollout.Rollout` on the Simulator's own MjModel, replaying
  the exact calls (initial states, controls, step counts) that `Simulator.drive` makes for these drives,
  recorded beforehand and not timed, with 2 and 1 threads. This is the physics alone, same steps.
* ``sim_drive_2t``: `Simulator.drive` on the same poses (placement, controls, rollout, energy meter, faults).
* ``collect_w1``: the whole collection pipeline in one process (Simulator with its default 2 rollout threads):
  terrain loading, pose sampling, initial states, controls, rollout, energy meter, fault checks, Parquet
  writing, manifest.
* ``collect_w2``: the same with 2 worker processes of one single-threaded Simulator each (process start-up
  included).

Overhead = collect_w1 time / bare_rollout_2t time − 1 (target ≤ 10 %), split into the Simulator's part
(sim_drive_2t / bare) and the collection layer's (collect_w1 / sim_drive_2t). Worker speed-up = collect_w1 / collect_w2
time; on a 2-core machine both use both cores, so about 1 is expected: workers pay off where cores outnumber
the rollout threads one process can keep busy, and on a Ray cluster.

Every run is repeated ``--rounds`` times in rotated order; the table shows the best wall time of each, and the
ratios are medians over rounds of ratios within a round, so that load from other processes (the machine is
shared) cancels as far as it can. CPU seconds (this process, its threads and its finished worker processes) are
reported beside wall time.

Run: ``.venv/bin/python benchmarks/sim.py [--trajectories 16] [--rounds 4] [--timestep 0.001]`` (≈ 2 min here).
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
from typing import Any

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from joulepath.lattice import Lattice
from joulepath.rover import default_spec
from joulepath.sim import Simulator
from joulepath.sim.collection import CollectJob, PoseSampler, collect, default_run_in, sample_starts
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


def record_rollouts(sim: Simulator, hm: HeightMap, n: int) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """The `mujoco.rollout` calls `Simulator.drive` makes for the benchmark's n drives: (x0, controls, nstep).

    Recorded by wrapping `mujoco.rollout.Rollout.rollout` for one untimed drive, so the baseline replays exactly
    the steps the Simulator runs (it may roll out in several stretches, carrying on only unfinished drives).
    """
    sampler = PoseSampler.for_rover(sim.spec, sim.lattice, default_run_in(sim.spec))
    poses, prims = sample_starts(hm, sampler, SEED, np.arange(n))
    calls: list[tuple[np.ndarray, np.ndarray, int]] = []
    original = mj_rollout.Rollout.rollout

    def spy(self: Any, model: Any, data: Any, initial_state: Any, control: Any = None, **kw: Any) -> Any:
        u = np.array(control, copy=True)
        calls.append((np.array(initial_state, copy=True), u, int(kw.get("nstep") or u.shape[1])))
        return original(self, model, data, initial_state, control, **kw)

    mj_rollout.Rollout.rollout = spy  # type: ignore[method-assign]
    try:
        sim.drive(poses, prims)
    finally:
        mj_rollout.Rollout.rollout = original  # type: ignore[method-assign]
    return calls


def bare_rollout(sim: Simulator, calls: list[tuple[np.ndarray, np.ndarray, int]], nthread: int) -> tuple[float, float]:
    """Wall s and CPU s of replaying ``calls`` with plain `mujoco.rollout` on the Simulator's model."""
    datas = [mujoco.MjData(sim.model) for _ in range(nthread)]
    with mj_rollout.Rollout(nthread=nthread) as ro:
        t0, c0 = time.perf_counter(), _cpu()
        for x0, u, nstep in calls:
            ro.rollout(sim.model, datas, x0, u, control_spec=mujoco.mjtState.mjSTATE_CTRL, nstep=nstep)
        return time.perf_counter() - t0, _cpu() - c0


def timed_drive(sim: Simulator, hm: HeightMap, n: int) -> tuple[float, float]:
    """Wall s and CPU s of `Simulator.drive` on the same n drives (placement, controls, rollout, meter, faults)."""
    sampler = PoseSampler.for_rover(sim.spec, sim.lattice, default_run_in(sim.spec))
    poses, prims = sample_starts(hm, sampler, SEED, np.arange(n))
    t0, c0 = time.perf_counter(), _cpu()
    sim.drive(poses, prims)
    return time.perf_counter() - t0, _cpu() - c0


def timed_collect(terrain: Path, out: Path, n: int, workers: int, timestep: float) -> tuple[float, float, dict]:
    """Wall s, CPU s (this process and its worker processes) and status counts of one collection."""
    t0, c0 = time.perf_counter(), _cpu()
    # One shard per worker: the same drive batches as the bare rollout (the Simulator's batch size).
    summary = collect(terrain, out, n, SEED, workers=workers, timestep=timestep, shard_size=-(-n // workers))
    return time.perf_counter() - t0, _cpu() - c0, summary.status_counts


def fixed_costs(terrain: Path, dt: float, n: int = 256) -> dict[str, float]:
    """CPU s of the per-run start-up (terrain load + Simulator build) and per-sample collection-layer work.

    The per-sample part (drawing start poses, assembling the shard table, writing it atomically) is timed on
    one ``n``-sample shard with placeholder physics results, so it isolates this layer's own cost.
    """
    from joulepath.dataset import write_shard
    from joulepath.terrain import load_terrain

    spec, lattice = default_spec(), Lattice()
    c0 = _cpu()
    hm = load_terrain(terrain).heightmap
    Simulator(hm, spec=spec, lattice=lattice, timestep=dt).close()
    startup = _cpu() - c0
    sampler = PoseSampler.for_rover(spec, lattice, default_run_in(spec))
    job = CollectJob(terrain=terrain.name, n_trajectories=n, seed=SEED, shard_size=n, timestep=dt, spec=spec,
                     lattice=lattice, sampler=sampler)
    c0 = _cpu()
    ids = np.arange(n)
    poses, prims = sample_starts(hm, sampler, SEED, ids)
    zeros = np.zeros(n)
    table = job.table(0, ids, poses, prims, zeros, zeros, ["ok"] * n, poses)
    write_shard(table, terrain.parent / "fixed" / "shard.parquet")
    per_sample = (_cpu() - c0) / n
    return {"startup_cpu_s": startup, "layer_cpu_s_per_sample": per_sample}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trajectories", type=int, default=16)
    ap.add_argument("--timestep", type=float, default=0.001)
    ap.add_argument("--rounds", type=int, default=4, help="repeats of every run; the best is reported")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()
    n, dt = args.trajectories, args.timestep

    hm = rough_map()
    spec, lattice = default_spec(), Lattice()
    names = ["bare_rollout_2t", "sim_drive_2t", "collect_w1", "collect_w2", "bare_rollout_1t"]
    wall: dict[str, list[float]] = {k: [] for k in names}
    cpu: dict[str, list[float]] = {k: [] for k in names}
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        terrain = Path(tmp) / "rough.npz"
        terrain_io.write(hm, terrain)
        sim = Simulator(hm, spec=spec, lattice=lattice, timestep=dt)
        calls = record_rollouts(sim, hm, n)
        steps = sum(x0.shape[0] * nstep for x0, _, nstep in calls)
        steps_per_traj = steps / n
        for r in range(args.rounds):
            # Rotated order each round, so that load from other processes hits every run alike.
            for name in names[r % len(names):] + names[: r % len(names)]:
                if name.startswith("bare"):
                    w, c = bare_rollout(sim, calls, 2 if name.endswith("2t") else 1)
                elif name.startswith("sim"):
                    w, c = timed_drive(sim, hm, n)
                else:
                    w, c, counts = timed_collect(terrain, Path(tmp) / f"{name}-{r}", n, int(name[-1]), dt)
                wall[name].append(w)
                cpu[name].append(c)
        sim.close()
        fixed = fixed_costs(terrain, dt)
    load = max(load, os.getloadavg()[0])

    best = {k: min(v) for k, v in wall.items()}
    best_cpu = {k: min(v) for k, v in cpu.items()}

    def paired(a: str, b: str, t: dict[str, list[float]]) -> float:
        """Median over rounds of t[a] / t[b] − 1 (both measured in the same round)."""
        return float(np.median([x / y for x, y in zip(t[a], t[b], strict=True)]) - 1.0)
    result = {
        "trajectories": n,
        "timestep_s": dt,
        "steps_per_trajectory": steps_per_traj,
        "rollout_calls_per_drive": len(calls),
        "rounds": args.rounds,
        "map": {"size_m": 16.0, "resolution_m": 0.0625},
        "wall_s_best": best,
        "wall_s_all": wall,
        "cpu_s_best": best_cpu,
        "trajectories_per_s": {k: n / v for k, v in best.items()},
        "steps_per_s": {k: steps / v for k, v in best.items()},
        "cpu_s_all": cpu,
        # Ratios: median over rounds of the ratio within a round (paired, so load drift cancels).
        "collect_overhead_vs_bare_wall": paired("collect_w1", "bare_rollout_2t", wall),
        "collect_overhead_vs_bare_cpu": paired("collect_w1", "bare_rollout_2t", cpu),
        "simulator_overhead_vs_bare_cpu": paired("sim_drive_2t", "bare_rollout_2t", cpu),
        "collection_layer_overhead_vs_drive_wall": paired("collect_w1", "sim_drive_2t", wall),
        "collection_layer_overhead_vs_drive_cpu": paired("collect_w1", "sim_drive_2t", cpu),
        "speedup_2_workers_vs_1": 1.0 / (paired("collect_w2", "collect_w1", wall) + 1.0),
        "rollout_thread_speedup_2_vs_1": paired("bare_rollout_1t", "bare_rollout_2t", wall) + 1.0,
        **fixed,
        # At scale the start-up is amortised: the layer's share is its per-sample cost over the physics'.
        "collect_layer_overhead_at_scale_cpu": fixed["layer_cpu_s_per_sample"] / (best_cpu["bare_rollout_2t"] / n),
        "status_counts": counts,
        "machine": {"cpus": os.cpu_count(), "load_avg_1min_max": load, "python": platform.python_version(),
                    "mujoco": mujoco.__version__},
    }
    print(f"collection benchmark: {n} trajectories × {steps_per_traj:.0f} steps (mean) at {dt * 1e3:g} ms, 16 m map, "
          f"best of {args.rounds}; {os.cpu_count()} CPUs, load average up to {load:.1f}")
    print(f"{'run':18s} {'wall s':>8s} {'CPU s':>8s} {'traj/s':>8s} {'steps/s':>10s}")
    for k in names:
        print(f"{k:18s} {best[k]:8.2f} {best_cpu[k]:8.2f} {n / best[k]:8.2f} {steps / best[k]:10.0f}")
    ow, oc = result["collect_overhead_vs_bare_wall"], result["collect_overhead_vs_bare_cpu"]
    print(f"collect overhead vs bare rollout (2 threads each): wall {100 * ow:+.1f} %, CPU {100 * oc:+.1f} % "
          "(target ≤ 10 %)")
    print(f"  Simulator.drive vs bare: CPU {100 * result['simulator_overhead_vs_bare_cpu']:+.1f} %; collect vs "
          f"Simulator.drive: wall {100 * result['collection_layer_overhead_vs_drive_wall']:+.1f} %, "
          f"CPU {100 * result['collection_layer_overhead_vs_drive_cpu']:+.1f} %")
    print(f"  start-up (terrain load + Simulator build) {fixed['startup_cpu_s']:.2f} CPU s per run; collection "
          f"layer {1e3 * fixed['layer_cpu_s_per_sample']:.2f} CPU ms per sample = "
          f"{100 * result['collect_layer_overhead_at_scale_cpu']:.2f} % of the physics once start-up is amortised")
    print(f"speed-up 2 workers vs 1: {result['speedup_2_workers_vs_1']:.2f}×;  "
          f"bare rollout 2 threads vs 1: {result['rollout_thread_speedup_2_vs_1']:.2f}×")
    print(f"status: {counts}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
