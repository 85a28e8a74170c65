"""One shard file: its table, its atomic write, and the checks a shard must pass to be read or kept.

Shard files carry no timestamps, so the same samples give the same bytes. A shard is written to a temporary
file, fsynced and renamed into place (`joulepath.fileio.atomic_path`), so a file under ``shards/`` is either complete
or absent. A shard's Parquet metadata holds the fingerprint of the settings it was collected with
(`FINGERPRINT_KEY`, `joulepath.dataset.config_fingerprint`).
"""

from __future__ import annotations

import hashlib
import os
from collections import Counter
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from joulepath.dataset.schema import SCHEMA, SETTLED, STATUSES
from joulepath.errors import DatasetError
from joulepath.fileio import atomic_path

FINGERPRINT_KEY = b"joulepath.config_sha256"
"""Key of the shard file's schema metadata that holds `config_fingerprint` of the collection's config."""


def plan_shards(n_trajectories: int, shard_size: int) -> list[tuple[int, int]]:
    """[start, stop) sample-id ranges of the shards of a collection of ``n_trajectories`` samples."""
    if n_trajectories < 1:
        raise DatasetError(f"--trajectories must be at least 1, got {n_trajectories}")
    if shard_size < 1:
        raise DatasetError(f"--shard-size must be at least 1, got {shard_size}")
    return [(s, min(s + shard_size, n_trajectories)) for s in range(0, n_trajectories, shard_size)]


def shard_table(
    shard: int,
    ids: np.ndarray,
    poses: np.ndarray,
    primitives: np.ndarray,
    energy_consumed: np.ndarray,
    energy_recovered: np.ndarray,
    status: Sequence[str],
    end_poses: np.ndarray,
    *,
    terrain: str,
    seed: int,
    curvature: np.ndarray,
    speed: float,
    prev_primitives: np.ndarray | None = None,
    prev_curvature: np.ndarray | None = None,
    steering_energy: np.ndarray | None = None,
    prev_energy: np.ndarray | None = None,
    settled_energy: np.ndarray | None = None,
    prev_settled_energy: np.ndarray | None = None,
) -> pa.Table:
    """One shard's table (schema `SCHEMA`) from per-sample arrays of length n.

    Parameters
    ----------
    shard : int
    ids : (n,) int
        Sample ids.
    poses, end_poses : (n, 3) float
        Start and achieved end poses (x [m], y [m], yaw [rad]).
    primitives : (n,) int
    energy_consumed, energy_recovered : (n,) float
        E_c ≥ 0 and E_r ≥ 0 [J] (meaningful for "ok" rows).
    status : (n,) str
        "ok" or a fault name (`STATUSES`).
    terrain : str
        File name of the terrain copy (the ``terrain`` column).
    seed : int
    curvature : (n,) float
        Curvature of each sample's primitive [1/m].
    speed : float
        Commanded speed [m/s].
    prev_primitives, prev_curvature : (n,) int, (n,) float, optional
        Primitive driven just before the metered one (`SETTLED` = −1: a settled start, the default) and the
        curvature [1/m] the rover comes from (default: ``curvature``, the settled start's steering preset).
    steering_energy : (n,) float, optional
        Net energy [J] of the steering motor over the metered arc (default null: not metered; NaN becomes null).
    prev_energy : (n,) float, optional
        Driven net energy [J] of the previous edge, wheels and steering (default null: none driven).
    settled_energy, prev_settled_energy : (n,) float, optional
        Net wheel energy [J] of the metered / the previous edge each driven alone from a settled start (defaults:
        E_c − E_r, the row's own energy, and null).
    """
    n = len(ids)

    def col(v: np.ndarray | None) -> pa.Array:  # NaN and None become null: not metered
        if v is None:
            return pa.nulls(n, pa.float64())
        v = np.asarray(v, dtype=np.float64) + 0.0
        return pa.array(v, pa.float64(), mask=~np.isfinite(v))

    ec = np.asarray(energy_consumed, dtype=np.float64)
    er = np.asarray(energy_recovered, dtype=np.float64)
    prev = np.full(n, SETTLED) if prev_primitives is None else np.asarray(prev_primitives)
    extra = {
        "prev_primitive": pa.array(prev.astype(np.int8), pa.int8()),
        "prev_curvature": pa.array(curvature if prev_curvature is None else prev_curvature, pa.float64()),
        "steering_energy": col(steering_energy),
        "prev_energy": col(prev_energy),
        "settled_energy": col(ec - er if settled_energy is None else settled_energy),
        "prev_settled_energy": col(prev_settled_energy),
    }
    cols = {
        "sample_id": pa.array(ids, pa.int64()),
        "terrain": pa.array([terrain] * n, pa.string()),
        "x": pa.array(poses[:, 0], pa.float64()),
        "y": pa.array(poses[:, 1], pa.float64()),
        "yaw": pa.array(poses[:, 2], pa.float64()),
        "primitive": pa.array(np.asarray(primitives).astype(np.int8), pa.int8()),
        "curvature": pa.array(curvature, pa.float64()),
        "speed": pa.array(np.full(n, speed), pa.float64()),
        "energy_consumed": pa.array(np.asarray(energy_consumed, dtype=np.float64) + 0.0, pa.float64()),  # no -0.0
        "energy_recovered": pa.array(np.asarray(energy_recovered, dtype=np.float64) + 0.0, pa.float64()),
        "status": pa.array(list(status), pa.string()),
        "end_x": pa.array(end_poses[:, 0], pa.float64()),
        "end_y": pa.array(end_poses[:, 1], pa.float64()),
        "end_yaw": pa.array(end_poses[:, 2], pa.float64()),
        "seed": pa.array(np.full(n, seed, dtype=np.int64), pa.int64()),
        "shard": pa.array(np.full(n, shard, dtype=np.int32), pa.int32()),
        **extra,
    }
    return pa.Table.from_arrays(list(cols.values()), schema=SCHEMA)


def write_shard(table: pa.Table, path: str | os.PathLike) -> None:
    """Write ``table`` to ``path`` atomically (temporary file in the same folder, fsync, rename).

    A write that fails part-way leaves ``path`` as it was (absent or the previous file) and no temporary file;
    OSError (full disk, permissions) becomes `joulepath.fileio.OutputError`, one line naming ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")


def with_fingerprint(table: pa.Table, fingerprint: str) -> pa.Table:
    """``table`` with `FINGERPRINT_KEY` = ``fingerprint`` in its schema metadata (written into the shard file)."""
    return table.replace_schema_metadata({FINGERPRINT_KEY: fingerprint.encode()})


def fingerprint_of(table: pa.Table) -> str | None:
    """The config fingerprint stored in a shard's table (`with_fingerprint`), or None (older shards)."""
    value = (table.schema.metadata or {}).get(FINGERPRINT_KEY)
    return None if value is None else value.decode(errors="replace")


def read_shard(path: str | os.PathLike) -> pa.Table | None:
    """The table in shard file ``path``, or None where it is absent or not readable Parquet."""
    try:
        return pq.read_table(path)
    except (OSError, pa.ArrowException):
        return None


def read_shard_bytes(path: str | os.PathLike) -> tuple[str, pa.Table | None] | None:
    """``(sha256, table)`` of shard file ``path`` from one read of its bytes (table None where the bytes are not
    readable Parquet), or None where the file is absent or cannot be opened."""
    try:
        data = Path(path).read_bytes()
    except OSError:
        return None
    digest = hashlib.sha256(data).hexdigest()
    try:
        return digest, pq.read_table(pa.BufferReader(data))
    except (OSError, pa.ArrowException):
        return digest, None


def is_well_formed(table: pa.Table, n_rows: int) -> bool:
    """Whether ``table`` has schema `SCHEMA` and ``n_rows`` rows: what `read_dataset` asks of every shard."""
    return table.schema.equals(SCHEMA) and table.num_rows == n_rows


def is_consistent(table: pa.Table, start: int, stop: int, *, seed: int, terrain: str) -> bool:
    """Whether ``table`` is exactly the shard of samples [start, stop) drawn with ``seed`` on ``terrain``.

    Well formed (`is_well_formed`), sample ids ``start … stop-1`` in order, one seed and one terrain name
    throughout, and E_c, E_r ≥ 0 on every "ok" row. The start poses are not checked here: only the sampler
    that drew them can redraw them (`joulepath.sim.collection.check_shard` does).
    """
    if not is_well_formed(table, stop - start):
        return False
    if not np.array_equal(table.column("sample_id").to_numpy(), np.arange(start, stop)):
        return False
    if not (table.column("seed").to_numpy() == seed).all():
        return False
    if set(table.column("terrain").unique().to_pylist()) != {terrain}:
        return False
    e = np.stack([table.column(c).to_numpy() for c in ("energy_consumed", "energy_recovered")])
    return bool(np.all(e[:, np.asarray(table.column("status").to_pylist()) == "ok"] >= 0))


def status_counts(paths: Iterable[str | os.PathLike]) -> dict[str, int]:
    """Samples per ``status`` over shard files ``paths``: every name of `STATUSES` (0 if absent) first, in that
    order, then any other value found, sorted."""
    counts: Counter[str] = Counter()
    for p in paths:
        counts.update(pq.read_table(p, columns=["status"]).column("status").to_pylist())
    return {s: counts.get(s, 0) for s in STATUSES} | {s: c for s, c in sorted(counts.items()) if s not in STATUSES}
