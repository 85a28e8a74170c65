"""Dataset collection: draw start poses and primitives over a terrain, drive them, write Parquet shards.

A dataset is a directory::

    DIR/manifest.json                  what was collected and how (see `Manifest` keys in docs/dataset.md)
    DIR/<terrain file>                 a byte copy of the terrain the samples were driven on
    DIR/shards/shard-00000.parquet     samples 0 … shard_size-1, then the next shard, …

Determinism: sample ``i``'s primitive, heading and position depend only on ``(seed, i)`` (its own
``numpy.random.default_rng([seed, i])``), the physics of one trajectory does not depend on which batch or thread
ran it, and shard files carry no timestamps, so the shards are byte-identical whatever the worker count or
backend. Resumability: a shard is written to a temporary file and renamed into place, so a file under
``shards/`` is either complete or absent; ``resume=True`` keeps every shard that re-validates (schema, row
count, sample ids, poses re-drawn from the seed) and redoes the others.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from joulepath.errors import DatasetError
from joulepath.lattice import Lattice
from joulepath.rover import RoverSpec, default_spec
from joulepath.terrain.heightmap import HeightMap

FORMAT = "joulepath-dataset"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
SHARD_DIR = "shards"
DEFAULT_SHARD_SIZE = 256
STATUSES = ("ok", "tipover", "stall", "off_map", "diverged", "off_path")
"""Values of the ``status`` column: "ok" or the name of the fault the simulator flagged."""

SCHEMA = pa.schema(
    [
        pa.field("sample_id", pa.int64(), nullable=False),
        pa.field("terrain", pa.string(), nullable=False),
        pa.field("x", pa.float64(), nullable=False),
        pa.field("y", pa.float64(), nullable=False),
        pa.field("yaw", pa.float64(), nullable=False),
        pa.field("primitive", pa.int8(), nullable=False),
        pa.field("curvature", pa.float64(), nullable=False),
        pa.field("speed", pa.float64(), nullable=False),
        pa.field("energy_consumed", pa.float64(), nullable=False),
        pa.field("energy_recovered", pa.float64(), nullable=False),
        pa.field("status", pa.string(), nullable=False),
        pa.field("end_x", pa.float64(), nullable=False),
        pa.field("end_y", pa.float64(), nullable=False),
        pa.field("end_yaw", pa.float64(), nullable=False),
        pa.field("seed", pa.int64(), nullable=False),
        pa.field("shard", pa.int32(), nullable=False),
    ]
)
"""Columns of every shard (units in docs/dataset.md)."""

ProgressFn = Callable[[int, int], None]
"""``progress(samples_done, samples_total)``; called from the collecting process only."""


class DriveResultLike(Protocol):
    energy_consumed: np.ndarray
    energy_recovered: np.ndarray
    status: np.ndarray
    end_poses: np.ndarray


DriveFn = Callable[[np.ndarray, np.ndarray], DriveResultLike]
"""``drive(poses (n, 3), primitives (n,)) -> DriveResult``, e.g. ``Simulator.drive``."""


# --------------------------------------------------------------------------------------------------------------
# Where a primitive may start


@dataclass(frozen=True)
class PoseSampler:
    """Admissible start poses: the run-in, the arc and the full swath stay on finite map cells with a margin.

    The footprint checked for a start pose is the primitive's arc extended backwards by ``run_in`` (the rover
    is placed that far behind the start and accelerates along the same arc), from ``rear`` behind the
    reference point at the run-in start to ``front`` ahead of it at the arc's end, widened by ``half_width``
    on both sides. Every footprint point must lie at least ``margin`` inside the map's cell-centre bounds and
    on a cell whose four bilinear neighbours are finite.

    Attributes
    ----------
    lattice : Lattice
    run_in : float
        Arc length driven before the primitive starts [m].
    rear, front : float
        Reach of the rover behind / ahead of its reference point [m] (wheelbase/2 plus the wheel radius).
    half_width : float
        Lateral half-width of the checked swath [m] (≥ the wheel-trace grid's 0.375 m).
    margin : float
        Extra clearance to the map edge [m].
    step : float
        Spacing of the checked footprint points [m].
    """

    lattice: Lattice
    run_in: float
    rear: float
    front: float
    half_width: float
    margin: float = 0.25
    step: float = 0.0625

    @classmethod
    def for_rover(cls, spec: RoverSpec, lattice: Lattice, run_in: float, margin: float = 0.25) -> PoseSampler:
        """Footprint of ``spec``'s rover: ± (wheelbase/2 + wheel radius) along, ± track across."""
        g = spec.geometry
        reach = 0.5 * g.wheelbase + g.wheel_radius
        return cls(lattice=lattice, run_in=float(run_in), rear=reach, front=reach, half_width=g.track,
                   margin=float(margin))

    def footprint(self, poses: np.ndarray, primitives: np.ndarray, *, outline: bool = False) -> np.ndarray:
        """(n, k, m, 2) float: footprint points [m] of n start poses (n, 3) with primitives (n,) int.

        k points along the (extended) arc, m across it; with ``outline`` only the two lateral edges (m = 2)
        and the two ends (at k points each) are returned: enough to test containment in a rectangle.
        """
        s0 = -self.run_in - self.rear
        s1 = self.lattice.length + self.front
        s = np.linspace(s0, s1, int(np.ceil((s1 - s0) / self.step)) + 1)
        lat = np.linspace(-self.half_width, self.half_width, int(np.ceil(2 * self.half_width / self.step)) + 1)
        if outline:
            s = np.concatenate([s, np.full(lat.size, s0), np.full(lat.size, s1)])
        along = self.lattice.sample(poses, primitives, s)  # (n, k, 3)
        normal = np.stack([-np.sin(along[..., 2]), np.cos(along[..., 2])], axis=-1)  # (n, k, 2)
        if outline:
            k = s.size - 2 * lat.size
            edges = along[:, :k, None, :2] + np.array([-1.0, 1.0])[None, None, :, None] * self.half_width * normal[
                :, :k, None, :]
            ends = along[:, k:, :2] + np.concatenate([lat, lat])[None, :, None] * normal[:, k:, :]
            return np.concatenate([edges.reshape(len(along), -1, 2), ends], axis=1)[:, :, None, :]
        return along[..., None, :2] + lat[None, None, :, None] * normal[..., None, :]

    def admissible(self, hm: HeightMap, poses: np.ndarray, primitives: np.ndarray) -> np.ndarray:
        """(n,) bool: whether each start pose's footprint lies on the map (see class docstring)."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        primitives = np.asarray(primitives).reshape(-1)
        # The footprint is a band between two concentric arcs: it lies in the (convex) shrunk bounds iff its
        # outline does.
        pts = self.footprint(poses, primitives, outline=True).reshape(len(poses), -1, 2)
        xmin, ymin, xmax, ymax = hm.bounds
        m = self.margin
        x, y = pts[..., 0], pts[..., 1]
        ok = ((x >= xmin + m) & (x <= xmax - m) & (y >= ymin + m) & (y <= ymax - m)).all(axis=1)
        finite = np.isfinite(hm.z)
        if ok.any() and not finite.all():
            p = self.footprint(poses[ok], primitives[ok]).reshape(int(ok.sum()), -1, 2)
            ny, nx = hm.z.shape
            fj = (p[..., 0] - hm.origin[0]) / hm.resolution
            fi = (p[..., 1] - hm.origin[1]) / hm.resolution
            j0 = np.clip(np.floor(fj).astype(np.int64), 0, nx - 2)
            i0 = np.clip(np.floor(fi).astype(np.int64), 0, ny - 2)
            cells = finite[i0, j0] & finite[i0 + 1, j0] & finite[i0, j0 + 1] & finite[i0 + 1, j0 + 1]
            ok[ok] = cells.all(axis=1)
        return ok


def sample_starts(
    hm: HeightMap, sampler: PoseSampler, seed: int, sample_ids: np.ndarray, *, batch: int = 16, max_tries: int = 4096
) -> tuple[np.ndarray, np.ndarray]:
    """Start poses and primitives of the samples ``sample_ids``, each a function of ``(seed, id)`` alone.

    Sample ``i`` draws, from ``numpy.random.default_rng([seed, i])``: its primitive (uniform over the
    lattice's ids), its heading (uniform in [-π, π)), then positions uniform over the map's bounds in batches
    of ``batch`` until one is admissible for that primitive and heading (rejection sampling, so positions are
    uniform over the admissible set and primitive and heading are exactly uniform).

    Parameters
    ----------
    hm : HeightMap
    sampler : PoseSampler
    seed : int
    sample_ids : (n,) int
    batch, max_tries : int
        Candidates drawn per round, and the most tried per sample before giving up.

    Returns
    -------
    poses : (n, 3) float64
        (x [m], y [m], yaw [rad]).
    primitives : (n,) int64

    Raises
    ------
    DatasetError
        If some sample finds no admissible position in ``max_tries`` (map too small or mostly no-data).
    """
    ids = np.asarray(sample_ids, dtype=np.int64).reshape(-1)
    n = ids.shape[0]
    rngs = [np.random.default_rng([int(seed), int(i)]) for i in ids]
    primitives = np.array([r.integers(0, sampler.lattice.n) for r in rngs], dtype=np.int64)
    yaw = np.array([-np.pi + 2.0 * np.pi * r.random() for r in rngs], dtype=np.float64)
    poses = np.full((n, 3), np.nan)
    poses[:, 2] = yaw
    xmin, ymin, xmax, ymax = hm.bounds
    lo = np.array([xmin, ymin])
    span = np.array([xmax - xmin, ymax - ymin])
    pending = np.arange(n)
    tries = 0
    while pending.size:
        if tries >= max_tries:
            raise DatasetError(
                f"no admissible start pose in {max_tries} tries for {pending.size} sample(s): the terrain is too small "
                f"or has too little data for the rover's swath ({sampler.half_width * 2:.2f} m wide, run-in "
                f"{sampler.run_in:.2f} m, margin {sampler.margin:.2f} m)"
            )
        xy = lo + span * np.stack([rngs[p].random((batch, 2)) for p in pending])  # (m, batch, 2)
        cand = np.concatenate([xy, np.broadcast_to(yaw[pending, None, None], (pending.size, batch, 1))], axis=-1)
        ok = sampler.admissible(hm, cand.reshape(-1, 3), np.repeat(primitives[pending], batch)).reshape(-1, batch)
        found = ok.any(axis=1)
        first = ok.argmax(axis=1)
        hit = pending[found]
        poses[hit] = cand[found, first[found]]
        pending = pending[~found]
        tries += batch
    return poses, primitives


# --------------------------------------------------------------------------------------------------------------
# The collection job and its shards


@dataclass(frozen=True)
class CollectJob:
    """Everything that determines a dataset's samples (picklable: it travels to worker processes).

    Attributes
    ----------
    terrain : str
        File name of the terrain copy inside the dataset directory (the ``terrain`` column).
    n_trajectories, seed, shard_size : int
    timestep : float or None
        Physics step [s] passed to the simulator (`collect` always records the value used).
    spec : RoverSpec
    lattice : Lattice
    sampler : PoseSampler
    chunk : int
        Samples per ``drive`` call inside a shard (progress granularity; does not change results).
    """

    terrain: str
    n_trajectories: int
    seed: int
    shard_size: int
    timestep: float | None
    spec: RoverSpec
    lattice: Lattice
    sampler: PoseSampler
    chunk: int = 16

    @property
    def n_shards(self) -> int:
        return -(-self.n_trajectories // self.shard_size)

    def shard_range(self, shard: int) -> tuple[int, int]:
        """[start, stop) sample ids of shard ``shard``."""
        if not 0 <= shard < self.n_shards:
            raise IndexError(f"shard {shard} out of range 0..{self.n_shards - 1}")
        start = shard * self.shard_size
        return start, min(start + self.shard_size, self.n_trajectories)

    def shard_path(self, out: Path, shard: int) -> Path:
        return Path(out) / SHARD_DIR / f"shard-{shard:05d}.parquet"


def plan_shards(n_trajectories: int, shard_size: int) -> list[tuple[int, int]]:
    """[start, stop) sample-id ranges of the shards of a collection of ``n_trajectories`` samples."""
    if n_trajectories < 1:
        raise DatasetError(f"--trajectories must be at least 1, got {n_trajectories}")
    if shard_size < 1:
        raise DatasetError(f"--shard-size must be at least 1, got {shard_size}")
    return [(s, min(s + shard_size, n_trajectories)) for s in range(0, n_trajectories, shard_size)]


def collect_shard(
    job: CollectJob,
    hm: HeightMap,
    drive: DriveFn,
    shard: int,
    *,
    on_samples: Callable[[int], None] | None = None,
) -> pa.Table:
    """Draw and drive the samples of one shard; the result is a table with schema `SCHEMA`.

    Parameters
    ----------
    job : CollectJob
    hm : HeightMap
        The physics map the poses are drawn on (the simulator's).
    drive : callable
        ``drive(poses (n, 3), primitives (n,)) -> DriveResult`` (``Simulator.drive``).
    shard : int
    on_samples : callable, optional
        Called with the number of samples just driven after each chunk.
    """
    start, stop = job.shard_range(shard)
    ids = np.arange(start, stop, dtype=np.int64)
    poses, prims = sample_starts(hm, job.sampler, job.seed, ids)
    n = ids.size
    e_c = np.empty(n)
    e_r = np.empty(n)
    status = np.empty(n, dtype=object)
    end = np.empty((n, 3))
    for a in range(0, n, job.chunk):
        b = min(a + job.chunk, n)
        res = drive(poses[a:b], prims[a:b])
        e_c[a:b] = np.asarray(res.energy_consumed, dtype=np.float64)
        e_r[a:b] = np.asarray(res.energy_recovered, dtype=np.float64)
        status[a:b] = [str(s) for s in res.status]
        end[a:b] = np.asarray(res.end_poses, dtype=np.float64).reshape(-1, 3)
        if on_samples is not None:
            on_samples(b - a)
    return shard_table(job, shard, ids, poses, prims, e_c, e_r, status, end)


def shard_table(
    job: CollectJob,
    shard: int,
    ids: np.ndarray,
    poses: np.ndarray,
    primitives: np.ndarray,
    energy_consumed: np.ndarray,
    energy_recovered: np.ndarray,
    status: Sequence[str],
    end_poses: np.ndarray,
) -> pa.Table:
    """Assemble one shard's table (schema `SCHEMA`) from per-sample arrays of length n."""
    n = len(ids)
    cols = {
        "sample_id": pa.array(ids, pa.int64()),
        "terrain": pa.array([job.terrain] * n, pa.string()),
        "x": pa.array(poses[:, 0], pa.float64()),
        "y": pa.array(poses[:, 1], pa.float64()),
        "yaw": pa.array(poses[:, 2], pa.float64()),
        "primitive": pa.array(np.asarray(primitives).astype(np.int8), pa.int8()),
        "curvature": pa.array(job.lattice.curvature(primitives), pa.float64()),
        "speed": pa.array(np.full(n, job.spec.control.speed), pa.float64()),
        "energy_consumed": pa.array(np.asarray(energy_consumed, dtype=np.float64) + 0.0, pa.float64()),  # no -0.0
        "energy_recovered": pa.array(np.asarray(energy_recovered, dtype=np.float64) + 0.0, pa.float64()),
        "status": pa.array(list(status), pa.string()),
        "end_x": pa.array(end_poses[:, 0], pa.float64()),
        "end_y": pa.array(end_poses[:, 1], pa.float64()),
        "end_yaw": pa.array(end_poses[:, 2], pa.float64()),
        "seed": pa.array(np.full(n, job.seed, dtype=np.int64), pa.int64()),
        "shard": pa.array(np.full(n, shard, dtype=np.int32), pa.int32()),
    }
    return pa.Table.from_arrays(list(cols.values()), schema=SCHEMA)


def write_shard(table: pa.Table, path: Path) -> None:
    """Write ``table`` to ``path`` atomically (temporary file in the same folder, fsync, rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(table, tmp, compression="zstd")
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)


def shard_is_valid(job: CollectJob, hm: HeightMap, path: Path, shard: int) -> bool:
    """Whether ``path`` holds shard ``shard`` of ``job`` exactly: readable, right schema, ids, seed and poses."""
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException):
        return False
    if not table.schema.equals(SCHEMA):
        return False
    start, stop = job.shard_range(shard)
    if table.num_rows != stop - start:
        return False
    ids = table.column("sample_id").to_numpy()
    if not np.array_equal(ids, np.arange(start, stop)):
        return False
    if not (table.column("seed").to_numpy() == job.seed).all():
        return False
    if set(table.column("terrain").unique().to_pylist()) != {job.terrain}:
        return False
    poses, prims = sample_starts(hm, job.sampler, job.seed, ids)
    got = np.stack([table.column(c).to_numpy() for c in ("x", "y", "yaw")], axis=1)
    if not (np.array_equal(got, poses) and np.array_equal(table.column("primitive").to_numpy(), prims)):
        return False
    e = np.stack([table.column(c).to_numpy() for c in ("energy_consumed", "energy_recovered")])
    return bool(np.all(e[:, np.asarray(table.column("status").to_pylist()) == "ok"] >= 0))


# --------------------------------------------------------------------------------------------------------------
# Manifest


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def job_config(job: CollectJob, terrain_sha256: str, resolution: float | None) -> dict[str, Any]:
    """The manifest's ``config``: every setting that changes the samples; resuming requires it to match."""
    return {
        "terrain": job.terrain,
        "terrain_sha256": terrain_sha256,
        "resolution": resolution,
        "n_trajectories": job.n_trajectories,
        "seed": job.seed,
        "shard_size": job.shard_size,
        "timestep": job.timestep,
        "spec_name": job.spec.name,
        "spec_hash": job.spec.hash,
        "lattice": {"length": job.lattice.length, "max_curvature": job.lattice.max_curvature, "n": job.lattice.n},
        "protocol": _protocol(),
        "sampler": {
            "run_in": job.sampler.run_in,
            "rear": job.sampler.rear,
            "front": job.sampler.front,
            "half_width": job.sampler.half_width,
            "margin": job.sampler.margin,
        },
    }


def _protocol() -> dict[str, float]:
    """The simulator's drive protocol (settle, acceleration, hold, … [s]): part of what fixes the samples."""
    from dataclasses import asdict

    from joulepath.sim.simulator import Protocol

    return {k: float(v) for k, v in asdict(Protocol()).items()}


def read_manifest(out: str | os.PathLike) -> dict[str, Any]:
    """The parsed ``manifest.json`` of dataset ``out``; DatasetError if missing or not a joulepath dataset."""
    path = Path(out) / MANIFEST
    if not Path(out).is_dir():
        raise DatasetError(f"dataset directory {out} does not exist")
    if not path.is_file():
        raise DatasetError(f"{out} is not a joulepath dataset: {MANIFEST} is missing")
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{path} is not valid JSON ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT or "config" not in data:
        raise DatasetError(f"{path} is not a joulepath dataset manifest")
    if data.get("version") != FORMAT_VERSION:
        raise DatasetError(f"{path} has format version {data.get('version')}, this joulepath reads {FORMAT_VERSION}")
    return data


def write_manifest(out: Path, config: dict[str, Any], **extra: Any) -> None:
    """Write ``manifest.json`` atomically: format, version, config, then ``extra`` keys."""
    data = {"format": FORMAT, "version": FORMAT_VERSION, "config": config, **extra}
    tmp = Path(out) / f".{MANIFEST}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n")
    os.replace(tmp, Path(out) / MANIFEST)


def _manifest_info(hm: HeightMap) -> dict[str, Any]:
    """Informational manifest keys (not compared on resume): the physics map and the library versions."""
    import mujoco

    from joulepath import __version__

    return {
        "heightmap": {"shape": list(hm.shape), "resolution": hm.resolution, "bounds": list(hm.bounds),
                      "no_data_cells": int(np.isnan(hm.z).sum())},
        "versions": {"joulepath": __version__, "mujoco": mujoco.__version__, "pyarrow": pa.__version__,
                     "numpy": np.__version__},
    }


def _config_diff(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    keys = sorted(set(old) | set(new))
    return [f"{k}: {old.get(k)!r} in the manifest, {new.get(k)!r} now" for k in keys if old.get(k) != new.get(k)]


# --------------------------------------------------------------------------------------------------------------
# Backends: each yields (shard, table) as shards finish and reports driven samples through `on_samples`.


def _simulator(hm: HeightMap, job: CollectJob, nthread: int | None) -> Any:
    from joulepath.sim import Simulator

    return Simulator(hm, spec=job.spec, lattice=job.lattice, timestep=job.timestep, nthread=nthread)


def _run_inline(
    job: CollectJob, hm: HeightMap, shards: Sequence[int], on_samples: Callable[[int], None]
) -> Iterator[tuple[int, pa.Table]]:
    sim = _simulator(hm, job, None)
    try:
        for k in shards:
            yield k, collect_shard(job, hm, sim.drive, k, on_samples=on_samples)
    finally:
        sim.close()


_WORKER: dict[str, Any] = {}


def _worker_init(hm: HeightMap, job: CollectJob, nthread: int | None, queue: Any) -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the parent, which stops the workers
    _WORKER.update(hm=hm, job=job, sim=_simulator(hm, job, nthread), queue=queue)


def _worker_shard(shard: int) -> tuple[int, pa.Table]:
    w = _WORKER
    q = w["queue"]
    table = collect_shard(w["job"], w["hm"], w["sim"].drive, shard, on_samples=q.put if q is not None else None)
    return shard, table


def _run_pool(
    job: CollectJob, hm: HeightMap, shards: Sequence[int], workers: int, on_samples: Callable[[int], None]
) -> Iterator[tuple[int, pa.Table]]:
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

    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init, initargs=(hm, job, 1, q))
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


def _import_ray() -> Any:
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
        return shard, collect_shard(self.job, self.hm, self.sim.drive, shard)


def _run_ray(
    job: CollectJob,
    hm: HeightMap,
    shards: Sequence[int],
    workers: int | None,
    on_samples: Callable[[int], None],
    address: str | None,
) -> Iterator[tuple[int, pa.Table]]:
    ray = _import_ray()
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


# --------------------------------------------------------------------------------------------------------------
# Public entry points


@dataclass
class CollectSummary:
    """What `collect` did.

    Attributes
    ----------
    out : Path
    n_trajectories, n_shards : int
    shards_run, shards_kept : int
        Shards simulated by this call / found complete and kept (resume).
    status_counts : dict[str, int]
        Samples per status over the whole dataset.
    elapsed_s : float
        Wall time of this call [s].
    """

    out: Path
    n_trajectories: int
    n_shards: int
    shards_run: int
    shards_kept: int
    status_counts: dict[str, int] = field(default_factory=dict)
    elapsed_s: float = 0.0
    samples_run: int = 0

    @property
    def samples_per_s(self) -> float:
        return self.samples_run / self.elapsed_s if self.elapsed_s > 0 else float("nan")


def default_run_in(spec: RoverSpec) -> float:
    """Arc length [m] the simulator drives before each primitive starts (its default `Protocol`'s run-in)."""
    from joulepath.sim.simulator import Protocol

    return float(Protocol().run_in_distance(spec.control.speed))


def collect(
    terrain: str | os.PathLike | None,
    out: str | os.PathLike,
    n_trajectories: int | None,
    seed: int | None,
    *,
    workers: int | None = 1,
    backend: str = "local",
    resume: bool = False,
    shard_size: int | None = None,
    timestep: float | None = None,
    resolution: float | None = None,
    spec: RoverSpec | None = None,
    lattice: Lattice | None = None,
    margin: float = 0.25,
    progress: ProgressFn | None = None,
    ray_address: str | None = None,
) -> CollectSummary:
    """Collect a dataset of simulated primitives on one terrain into directory ``out``.

    Parameters
    ----------
    terrain : path or None
        Any file `joulepath.terrain.load_terrain` reads; clouds are rasterised at ``resolution``. With
        ``resume`` it may be None (the copy in ``out`` is used).
    out : path
        Dataset directory (created). Must be empty or absent unless ``resume``.
    n_trajectories, seed : int or None
        Samples to collect and the seed they are drawn from; None with ``resume`` takes the manifest's.
    workers : int or None
        Simulator processes (local) or actors (ray; None = all cluster CPUs). 1 runs in this process with a
        multi-threaded simulator; more run one single-threaded simulator per process.
    backend : "local" or "ray"
    resume : bool
        Keep the valid shards already in ``out`` and simulate the rest; the settings must match the manifest,
        except that a larger ``n_trajectories`` grows the collection (its first samples are the old ones).
    shard_size : int or None
        Samples per shard file (None: 256, or the manifest's with ``resume``).
    timestep : float or None
        Physics step [s] (None: the rover spec's).
    resolution : float or None
        Rasterisation cell [m] for point-cloud terrains (None: `load_terrain`'s default).
    spec, lattice : optional
        Rover and primitives (defaults: `default_spec()`, `Lattice()`).
    margin : float
        Clearance [m] between the checked footprint and the map edge.
    progress : callable, optional
        ``progress(samples_done, samples_total)`` after each driven chunk.
    ray_address : str or None
        Cluster to join with ``backend="ray"`` (None: ``RAY_ADDRESS`` or a local instance).

    Returns
    -------
    CollectSummary

    Raises
    ------
    DatasetError
        Bad options, a non-empty ``out`` without ``resume``, or a manifest that does not match.
    TerrainFileError
        From reading the terrain file.
    """
    t0 = time.perf_counter()
    out = Path(out)
    if backend not in ("local", "ray"):
        raise DatasetError(f"--backend must be 'local' or 'ray', got {backend!r}")
    if workers is not None and workers < 1:
        raise DatasetError(f"--workers must be at least 1, got {workers}")
    if timestep is not None and not (0 < timestep <= 0.01):
        raise DatasetError(f"--timestep must be in (0, 0.01] s, got {timestep}")

    old = None
    if (out / MANIFEST).exists():
        old = read_manifest(out)
    if resume and old is not None:
        oc = old["config"]
        terrain = terrain if terrain is not None else out / oc["terrain"]
        n_trajectories = n_trajectories if n_trajectories is not None else oc["n_trajectories"]
        seed = seed if seed is not None else oc["seed"]
        timestep = timestep if timestep is not None else oc["timestep"]
        resolution = resolution if resolution is not None else oc["resolution"]
        shard_size = shard_size if shard_size is not None else oc["shard_size"]
    shard_size = DEFAULT_SHARD_SIZE if shard_size is None else shard_size
    if terrain is None or n_trajectories is None or seed is None:
        raise DatasetError("--terrain, --trajectories and --seed are required unless --resume finds a manifest")
    plan_shards(int(n_trajectories), int(shard_size))  # validates the counts
    terrain = Path(terrain)

    from joulepath.terrain import load_terrain

    hm = load_terrain(terrain, resolution=resolution).heightmap
    spec = spec or default_spec()
    lattice = lattice or Lattice()
    timestep = float(spec.control.timestep if timestep is None else timestep)  # the manifest records the value
    job = CollectJob(
        terrain=terrain.name,
        n_trajectories=int(n_trajectories),
        seed=int(seed),
        shard_size=int(shard_size),
        timestep=timestep,
        spec=spec,
        lattice=lattice,
        sampler=PoseSampler.for_rover(spec, lattice, default_run_in(spec), margin),
    )
    config = job_config(job, file_sha256(terrain), resolution)

    if out.exists() and not out.is_dir():
        raise DatasetError(f"--out {out} exists and is not a directory")
    if out.exists() and any(out.iterdir()):
        if old is None:
            raise DatasetError(f"--out {out} is not empty and holds no joulepath manifest; choose another directory")
        prev = dict(old["config"])
        if resume and config["n_trajectories"] > prev.get("n_trajectories", 0):
            prev["n_trajectories"] = config["n_trajectories"]  # growing a collection: same samples, more of them
        diff = _config_diff(prev, config)
        if diff:
            raise DatasetError(f"--out {out} holds a different collection ({'; '.join(diff)}); choose another --out")
        if not resume:
            raise DatasetError(f"--out {out} already holds this collection; pass --resume to complete it")

    out.mkdir(parents=True, exist_ok=True)
    (out / SHARD_DIR).mkdir(exist_ok=True)
    copy = out / job.terrain
    if not (copy.exists() and copy.resolve() == terrain.resolve()):
        if not copy.exists() or file_sha256(copy) != config["terrain_sha256"]:
            shutil.copyfile(terrain, copy)
    for stale in (out / SHARD_DIR).glob(".*.tmp"):
        stale.unlink()
    info = _manifest_info(hm)
    write_manifest(out, config, complete=False, **info)

    shards = list(range(job.n_shards))
    kept = [k for k in shards if resume and job.shard_path(out, k).exists() and shard_is_valid(
        job, hm, job.shard_path(out, k), k)]
    todo = [k for k in shards if k not in set(kept)]
    done = sum(job.shard_range(k)[1] - job.shard_range(k)[0] for k in kept)
    total = job.n_trajectories
    if progress is not None:
        progress(done, total)

    state = {"done": done}

    def on_samples(n: int) -> None:
        state["done"] += n
        if progress is not None:
            progress(state["done"], total)

    if not todo:
        results: Iterable[tuple[int, pa.Table]] = ()
    elif backend == "ray":
        results = _run_ray(job, hm, todo, workers, on_samples, ray_address)
    elif (workers or 1) == 1:
        results = _run_inline(job, hm, todo, on_samples)
    else:
        results = _run_pool(job, hm, todo, min(int(workers), len(todo)), on_samples)
    for k, table in results:
        write_shard(table, job.shard_path(out, k))

    counts: Counter[str] = Counter()
    for k in shards:
        counts.update(pq.read_table(job.shard_path(out, k), columns=["status"]).column("status").to_pylist())
    status_counts = {s: counts.get(s, 0) for s in STATUSES} | {s: c for s, c in sorted(counts.items())
                                                               if s not in STATUSES}
    write_manifest(out, config, complete=True, n_shards=job.n_shards, status_counts=status_counts, **info)
    run = sum(job.shard_range(k)[1] - job.shard_range(k)[0] for k in todo)
    return CollectSummary(out=out, n_trajectories=total, n_shards=job.n_shards, shards_run=len(todo),
                          shards_kept=len(kept), status_counts=status_counts,
                          elapsed_s=time.perf_counter() - t0, samples_run=run)


def read_dataset(path: str | os.PathLike, *, include_faults: bool = False) -> pa.Table:
    """All samples of dataset ``path`` in sample-id order (``status == "ok"`` rows only unless ``include_faults``).

    Raises
    ------
    DatasetError
        Missing manifest, missing or unreadable shards, or shards that do not add up to the manifest's samples.
    """
    path = Path(path)
    cfg = read_manifest(path)["config"]
    n, size = int(cfg["n_trajectories"]), int(cfg["shard_size"])
    ranges = plan_shards(n, size)
    tables = []
    missing: list[int] = []
    damaged: list[int] = []
    for k, (start, stop) in enumerate(ranges):
        f = path / SHARD_DIR / f"shard-{k:05d}.parquet"
        if not f.is_file():
            missing.append(k)
            continue
        try:
            t = pq.read_table(f)
        except (OSError, pa.ArrowException):
            damaged.append(k)
            continue
        if not t.schema.equals(SCHEMA) or t.num_rows != stop - start:
            damaged.append(k)
            continue
        tables.append(t)
    if missing or damaged:
        raise DatasetError(
            f"dataset {path} is incomplete: of {len(ranges)} shards, {len(missing)} missing and {len(damaged)} "
            f"unreadable or inconsistent; run joulepath collect --resume --out {path}"
        )
    table = pa.concat_tables(tables)
    ids = table.column("sample_id").to_numpy()
    if not np.array_equal(ids, np.arange(n)):
        raise DatasetError(f"dataset {path}: sample ids are not 0..{n - 1} exactly once")
    if not include_faults:
        table = table.filter(pc.equal(table.column("status"), "ok"))
    return table


def dataset_terrain(path: str | os.PathLike, density: float = 256.0) -> Any:
    """The `Terrain` a dataset was collected on, rebuilt from its terrain copy.

    The physics map is rasterised exactly as during collection; when the file is a height map, the cloud is
    sampled at ``density`` pts/m² with the manifest's seed, so features computed from it are reproducible.
    """
    from joulepath.terrain import load_terrain

    path = Path(path)
    cfg = read_manifest(path)["config"]
    f = path / cfg["terrain"]
    if not f.is_file():
        raise DatasetError(f"dataset {path} lacks its terrain file {cfg['terrain']}")
    if file_sha256(f) != cfg["terrain_sha256"]:
        raise DatasetError(f"terrain file {f} differs from the one the dataset was collected on (sha256 mismatch)")
    return load_terrain(f, resolution=cfg["resolution"], density=density, seed=int(cfg["seed"]))
