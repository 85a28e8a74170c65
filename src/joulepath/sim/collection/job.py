"""The collection job: the settings that fix a dataset's samples, their manifest config, and one shard's drive.

The physics of one trajectory does not depend on which batch or thread ran it, and shard files carry no
timestamps, so a shard's bytes are a function of the job alone, whatever the worker count or backend.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pyarrow as pa

from joulepath.dataset import SCHEMA, fingerprint_of, read_shard, shard_path, shard_table
from joulepath.lattice import Lattice
from joulepath.rover import RoverSpec
from joulepath.sim import simulator
from joulepath.sim.collection.sampling import PoseSampler, sample_pairs, sample_starts
from joulepath.terrain.heightmap import HeightMap


class DriveResultLike(Protocol):
    energy_consumed: np.ndarray
    energy_recovered: np.ndarray
    status: np.ndarray
    end_poses: np.ndarray


DriveFn = Callable[..., DriveResultLike]
"""``drive(poses (n, 3), primitives (n,)) -> DriveResult``, e.g. ``Simulator.drive``; for a pair job
``drive(poses, prev_primitives (n,), primitives) -> PairDriveResult`` (`joulepath.sim.transition.drive_pairs`)."""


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
    pairs : bool
        Consecutive primitive pairs (`joulepath.sim.transition.drive_pairs`, `sample_pairs`) instead of single
        edges from a settled start.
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
    pairs: bool = False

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
        """File of shard ``shard`` in dataset directory ``out``."""
        return shard_path(out, shard)

    def table(
        self,
        shard: int,
        ids: np.ndarray,
        poses: np.ndarray,
        primitives: np.ndarray,
        energy_consumed: np.ndarray,
        energy_recovered: np.ndarray,
        status: Sequence[str],
        end_poses: np.ndarray,
        prev_primitives: np.ndarray | None = None,
        **transition: np.ndarray | None,
    ) -> pa.Table:
        """Shard ``shard``'s table (`joulepath.dataset.shard_table`) from per-sample arrays of length n.

        ``prev_primitives`` (`SETTLED` = −1 for a settled start) and ``transition`` (``steering_energy``,
        ``prev_energy``, ``settled_energy``, ``prev_settled_energy``) fill the transition columns."""
        k = self.lattice.curvature(primitives)
        prev_k = None
        if prev_primitives is not None:
            prev_primitives = np.asarray(prev_primitives, dtype=np.int64)
            prev_k = np.where(prev_primitives < 0, k, self.lattice.curvature(np.maximum(prev_primitives, 0)))
        return shard_table(shard, ids, poses, primitives, energy_consumed, energy_recovered, status, end_poses,
                           terrain=self.terrain, seed=self.seed, curvature=k, speed=self.spec.control.speed,
                           prev_primitives=prev_primitives, prev_curvature=prev_k, **transition)

    def draw(self, hm: HeightMap, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(poses (n, 3), primitives (n,), previous primitives (n,) or None) of samples ``ids``."""
        if self.pairs:
            return sample_pairs(hm, self.sampler, self.seed, ids)
        poses, prims = sample_starts(hm, self.sampler, self.seed, ids)
        return poses, prims, None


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
        "protocol": protocol_config(),
        "sampler": {
            "run_in": job.sampler.run_in,
            "rear": job.sampler.rear,
            "front": job.sampler.front,
            "half_width": job.sampler.half_width,
            "margin": job.sampler.margin,
        },
    } | ({"pairs": True} if job.pairs else {})  # only pair jobs carry the key: older configs keep their fingerprint


def protocol_config() -> dict[str, float]:
    """The simulator's drive protocol (settle, acceleration, hold, … [s]): part of what fixes the samples."""
    return {k: float(v) for k, v in asdict(simulator.Protocol()).items()}


def collect_shard(
    job: CollectJob,
    hm: HeightMap,
    drive: DriveFn,
    shard: int,
    *,
    on_samples: Callable[[int], None] | None = None,
) -> pa.Table:
    """Draw and drive the samples of one shard; the result is a table with schema `joulepath.dataset.SCHEMA`.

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
    poses, prims, prev = job.draw(hm, ids)
    n = ids.size
    e_c = np.empty(n)
    e_r = np.empty(n)
    status = np.empty(n, dtype=object)
    end = np.empty((n, 3))
    extra = {k: np.full(n, np.nan) for k in _TRANSITION_FIELDS}
    for a in range(0, n, job.chunk):
        b = min(a + job.chunk, n)
        res = drive(poses[a:b], prims[a:b]) if prev is None else drive(poses[a:b], prev[a:b], prims[a:b])
        e_c[a:b] = np.asarray(res.energy_consumed, dtype=np.float64)
        e_r[a:b] = np.asarray(res.energy_recovered, dtype=np.float64)
        status[a:b] = [str(s) for s in res.status]
        end[a:b] = np.asarray(res.end_poses, dtype=np.float64).reshape(-1, 3)
        for k in _TRANSITION_FIELDS:
            v = getattr(res, k, None)
            if v is not None:
                extra[k][a:b] = np.asarray(v, dtype=np.float64)
        if on_samples is not None:
            on_samples(b - a)
    if prev is None:
        extra.pop("settled_energy")  # the row's own E_c − E_r
    return job.table(shard, ids, poses, prims, e_c, e_r, status, end, prev, **extra)


_TRANSITION_FIELDS = ("steering_energy", "prev_energy", "settled_energy", "prev_settled_energy")
"""Drive-result attributes that fill the transition columns where the drive reports them."""


SHORT = "short"
"""`check_shard`'s verdict for the shorter last shard of a smaller collection of the same settings (to redo)."""


def check_shard(
    job: CollectJob, hm: HeightMap, table: pa.Table, shard: int, fingerprint: str | None = None
) -> str | None:
    """Whether ``table`` is shard ``shard`` of ``job`` exactly: None if it is, `SHORT` if it is the last shard of
    a smaller collection of the same settings (its samples are a prefix of this shard's), else why it is not.

    Checked: the schema, one seed and one terrain name throughout (``job``'s), ``fingerprint`` (the collection's
    `joulepath.dataset.config_fingerprint`, where given and where the file holds one), sample ids ``start …
    stop-1`` in order, E_c, E_r ≥ 0 on every "ok" row, and start poses and primitives equal to the ones ``job``'s
    sampler draws again on ``hm``.
    """
    if not table.schema.equals(SCHEMA):
        return "it does not have the dataset's columns"
    seeds = set(table.column("seed").unique().to_pylist())
    if seeds != {job.seed}:
        return f"it was collected with seed {', '.join(map(str, sorted(seeds)))}, the manifest says {job.seed}"
    names = set(table.column("terrain").unique().to_pylist())
    if names != {job.terrain}:
        return f"it was collected on terrain {', '.join(sorted(names))!r}, the manifest says {job.terrain!r}"
    start, stop = job.shard_range(shard)
    ids = table.column("sample_id").to_numpy()
    prefix = 0 < ids.size < stop - start and np.array_equal(ids, np.arange(start, start + ids.size))
    if not (prefix or np.array_equal(ids, np.arange(start, stop))):
        span = f"samples {ids[0]}…{ids[-1]}" if ids.size else "no samples"
        return f"it holds {span}, shard {shard} is samples {start}…{stop - 1}"
    stored = fingerprint_of(table)
    if fingerprint is not None and stored is not None and stored != fingerprint:
        return "it was collected with other settings than the manifest's config (timestep, rover, protocol, …)"
    if prefix:
        return SHORT
    e = np.stack([table.column(c).to_numpy() for c in ("energy_consumed", "energy_recovered")])
    if not np.all(e[:, np.asarray(table.column("status").to_pylist()) == "ok"] >= 0):
        return "it has negative energies on 'ok' rows"
    poses, prims, prev = job.draw(hm, np.arange(start, stop))
    prev = np.full(prims.shape, -1) if prev is None else prev
    got = np.stack([table.column(c).to_numpy() for c in ("x", "y", "yaw")], axis=1)
    if not (np.array_equal(got, poses) and np.array_equal(table.column("primitive").to_numpy(), prims)
            and np.array_equal(table.column("prev_primitive").to_numpy(), prev)):
        return f"its start poses are not the ones seed {job.seed} draws on this terrain with these settings"
    return None


def shard_is_valid(job: CollectJob, hm: HeightMap, path: Path, shard: int) -> bool:
    """Whether ``path`` holds shard ``shard`` of ``job`` exactly: readable, right schema, ids, seed and poses.

    The checks are `check_shard`'s (the file's config fingerprint is not compared here).
    """
    table = read_shard(path)
    return table is not None and check_shard(job, hm, table, shard) is None
