"""Reading a collected dataset: its samples (`read_dataset`) and the terrain they were driven on."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from joulepath.dataset.manifest import file_sha256, read_manifest, require_config
from joulepath.dataset.schema import SCHEMA_V1, shard_path, upgrade_v1
from joulepath.dataset.shards import is_well_formed, plan_shards, read_shard_bytes
from joulepath.errors import DatasetError
from joulepath.terrain import Terrain, load_terrain


def read_dataset(path: str | os.PathLike, *, include_faults: bool = False) -> pa.Table:
    """All samples of dataset ``path`` in sample-id order (``status == "ok"`` rows only unless ``include_faults``).

    Returns
    -------
    pyarrow.Table
        Schema `SCHEMA`, one row per sample. A version-1 dataset's shards (`SCHEMA_V1`) are read with the
        transition columns at their settled-start defaults (`upgrade_v1`).

    Raises
    ------
    DatasetError
        Missing or malformed manifest, missing or unreadable shards, a shard whose SHA-256 differs from the one
        the manifest recorded when it was written, or shards that do not add up to the manifest's samples.
    """
    path = Path(path)
    manifest = read_manifest(path)
    cfg = require_config(manifest, ("n_trajectories", "shard_size"), path)
    recorded = manifest.get("shards", {})
    n, size = int(cfg["n_trajectories"]), int(cfg["shard_size"])
    v1 = manifest.get("version") == 1
    ranges = plan_shards(n, size)
    tables = []
    missing: list[int] = []
    damaged: list[int] = []
    for k, (start, stop) in enumerate(ranges):
        f = shard_path(path, k)
        got = read_shard_bytes(f) if f.is_file() else None
        if got is None:
            missing.append(k)
            continue
        digest, t = got
        if t is None:
            damaged.append(k)
            continue
        if f.name in recorded and digest != recorded[f.name]:
            raise DatasetError(f"shard {f} changed after it was written (its sha256 differs from the manifest's)")
        if v1 and t.schema.equals(SCHEMA_V1):
            t = upgrade_v1(t)
        if not is_well_formed(t, stop - start):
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


def dataset_terrain(path: str | os.PathLike, density: float = 256.0) -> Terrain:
    """The `Terrain` a dataset was collected on, rebuilt from its terrain copy.

    The physics map is rasterised exactly as during collection; when the file is a height map, the cloud is
    sampled at ``density`` pts/m² with the manifest's seed, so features computed from it are reproducible.

    Raises
    ------
    DatasetError
        No manifest, no terrain copy, or a copy whose SHA-256 differs from the manifest's.
    """
    path = Path(path)
    cfg = require_config(read_manifest(path), ("terrain", "terrain_sha256", "resolution", "seed"), path)
    f = path / cfg["terrain"]
    if not f.is_file():
        raise DatasetError(f"dataset {path} lacks its terrain file {cfg['terrain']}")
    if file_sha256(f) != cfg["terrain_sha256"]:
        raise DatasetError(f"terrain file {f} differs from the one the dataset was collected on (sha256 mismatch)")
    return load_terrain(f, resolution=cfg["resolution"], density=density, seed=int(cfg["seed"]))
