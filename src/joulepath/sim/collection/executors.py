"""Where shards are simulated: in this process, in local worker processes, or on Ray actors.

Each executor takes the job, the physics map and the shard numbers to run, yields ``(shard, table)`` as shards
finish (in any order) and reports driven samples through ``on_samples(n)``; none writes files. Every worker
builds its own `Simulator` once and reuses it for all the shards it is given.

Local worker processes end with the process that started them, however it ends (a SIGKILL included): on Linux
each asks the kernel for SIGKILL when its parent dies (``prctl(PR_SET_PDEATHSIG)``), and everywhere a watchdog
thread polls the parent pid (`die_with_parent`).
"""

from __future__ import annotations

import ctypes
import functools
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import pyarrow as pa

from joulepath.errors import DatasetError
from joulepath.sim.collection.job import CollectJob, DriveFn, collect_shard
from joulepath.sim.simulator import Simulator
from joulepath.sim.transition import drive_pairs
from joulepath.terrain.heightmap import HeightMap

BACKENDS = ("local", "ray")


def check_backend(backend: str) -> None:
    """DatasetError unless ``backend`` is one of `BACKENDS`."""
    if backend not in BACKENDS:
        raise DatasetError(f"--backend must be 'local' or 'ray', got {backend!r}")


def run_shards(
    job: CollectJob,
    hm: HeightMap,
    shards: Sequence[int],
    on_samples: Callable[[int], None],
    *,
    backend: str = "local",
    workers: int | None = 1,
    ray_address: str | None = None,
) -> Iterator[tuple[int, pa.Table]]:
    """Simulate ``shards`` of ``job`` with ``backend``: ``"local"`` with ``workers`` ≤ 1 (or None) in this
    process (`run_inline`), with more in as many processes (`run_pool`, at most one per shard); ``"ray"`` on
    ``workers`` actors (`run_ray`; None: all the cluster's CPUs)."""
    check_backend(backend)
    if not shards:
        return iter(())
    if backend == "ray":
        return run_ray(job, hm, shards, workers, on_samples, ray_address)
    if (workers or 1) == 1:
        return run_inline(job, hm, shards, on_samples)
    return run_pool(job, hm, shards, min(int(workers), len(shards)), on_samples)


def drive_fn(job: CollectJob, sim: Simulator) -> DriveFn:
    """What drives ``job``'s samples on ``sim``: ``sim.drive``, or `drive_pairs` on it for a pair job."""
    return functools.partial(drive_pairs, sim) if job.pairs else sim.drive


def _simulator(hm: HeightMap, job: CollectJob, nthread: int | None) -> Simulator:
    return Simulator(hm, spec=job.spec, lattice=job.lattice, timestep=job.timestep, nthread=nthread)


def run_inline(
    job: CollectJob, hm: HeightMap, shards: Sequence[int], on_samples: Callable[[int], None]
) -> Iterator[tuple[int, pa.Table]]:
    """Shards one after another in this process, on one Simulator with its default rollout threads."""
    sim = _simulator(hm, job, None)
    try:
        for k in shards:
            yield k, collect_shard(job, hm, drive_fn(job, sim), k, on_samples=on_samples)
    finally:
        sim.close()


_WORKER: dict[str, Any] = {}
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def die_with_parent(parent: int, *, pdeathsig: bool = True, poll_s: float = 0.5) -> bool:
    """Make this process end when process ``parent`` (its parent's pid) does; returns whether the kernel will do it.

    With ``pdeathsig`` on Linux, ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` has the kernel kill this process the moment
    the thread that started it ends (the collector starts its workers from its main thread). In any case a daemon
    thread checks ``os.getppid()`` every ``poll_s`` seconds and exits at once (``os._exit``) when this process has
    been re-parented: the fallback where prctl is unavailable. A parent already gone on entry exits at once.
    """
    armed = False
    if pdeathsig and sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
    if os.getppid() != parent:  # it died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(poll_s)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="joulepath-parent-watchdog", daemon=True).start()
    return armed


def _worker_init(hm: HeightMap, job: CollectJob, nthread: int | None, queue: Any, parent: int) -> None:
    die_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the parent, which stops the workers
    _WORKER.update(hm=hm, job=job, sim=_simulator(hm, job, nthread), queue=queue)


def _worker_shard(shard: int) -> tuple[int, pa.Table]:
    w = _WORKER
    q = w["queue"]
    table = collect_shard(w["job"], w["hm"], drive_fn(w["job"], w["sim"]), shard,
                          on_samples=q.put if q is not None else None)
    return shard, table


def run_pool(
    job: CollectJob, hm: HeightMap, shards: Sequence[int], workers: int, on_samples: Callable[[int], None]
) -> Iterator[tuple[int, pa.Table]]:
    """Shards on ``workers`` spawned processes of one single-threaded Simulator each; progress comes back
    through a queue, drained every 0.25 s. On an error or interrupt the workers are stopped at once; if this
    process is killed, they end with it (`die_with_parent`)."""
    import multiprocessing as mp
    import queue as queue_mod
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = mp.get_context("spawn")
    q = ctx.Queue()

    def drain() -> None:
        while True:
            try:
                on_samples(q.get_nowait())
            except queue_mod.Empty:
                return

    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                               initargs=(hm, job, 1, q, os.getpid()))
    ok = False
    try:
        pending = {pool.submit(_worker_shard, k) for k in shards}
        while pending:
            done, pending = wait(pending, timeout=0.25, return_when=FIRST_COMPLETED)
            drain()
            for fut in done:
                yield fut.result()
        ok = True
    finally:
        if not ok:
            # On an error or interrupt the shards in flight are lost (the written ones are kept): stop the workers
            # now rather than let them finish. Python 3.11 has no public call for it (3.14's terminate_workers).
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                proc.terminate()
        pool.shutdown(wait=ok, cancel_futures=True)
    drain()


def import_ray() -> Any:
    """The ``ray`` module; DatasetError naming the optional extra where it is not installed."""
    try:
        import ray
    except ImportError:
        raise DatasetError(
            "--backend ray needs Ray, an optional extra: pip install 'joulepath[distributed]'"
        ) from None
    return ray


class _RayShardWorker:
    """Body of the Ray actor: one Simulator per actor, reused for every shard it is given."""

    def __init__(self, hm: HeightMap, job: CollectJob) -> None:
        self.hm, self.job = hm, job
        self.sim = _simulator(hm, job, 1)

    def run(self, shard: int) -> tuple[int, pa.Table]:
        return shard, collect_shard(self.job, self.hm, drive_fn(self.job, self.sim), shard)


def run_ray(
    job: CollectJob,
    hm: HeightMap,
    shards: Sequence[int],
    workers: int | None,
    on_samples: Callable[[int], None],
    address: str | None,
) -> Iterator[tuple[int, pa.Table]]:
    """Shards on ``workers`` Ray actors (None: the cluster's CPUs) of cluster ``address`` (None: ``RAY_ADDRESS``,
    else a local instance), two shards in flight per actor; progress is reported per finished shard."""
    ray = import_ray()
    if not ray.is_initialized():
        ray.init(address=address, log_to_driver=False)  # address None: RAY_ADDRESS, else a local instance
    if workers is None:
        workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
    actor_cls = ray.remote(num_cpus=1)(_RayShardWorker)
    hm_ref = ray.put(hm)
    actors = [actor_cls.remote(hm_ref, job) for _ in range(min(workers, len(shards)))]
    todo = list(shards)
    running: dict[Any, Any] = {}
    try:
        for a in actors:  # two shards in flight per actor keeps it busy while results travel back
            for _ in range(2):
                if todo:
                    running[a.run.remote(todo.pop(0))] = a
        while running:
            (ref,), _ = ray.wait(list(running), num_returns=1)
            actor = running.pop(ref)
            shard, table = ray.get(ref)
            if todo:
                running[actor.run.remote(todo.pop(0))] = actor
            on_samples(table.num_rows)
            yield shard, table
    finally:
        for a in actors:
            ray.kill(a)

