"""Collected datasets on disk: the Parquet shard schema, the manifest, shard checks, and reading them back.

Writing a dataset's samples is the collector's job (`joulepath.sim.collection`); this package knows only files,
so models and evaluation read datasets without importing the simulator.
"""

from joulepath.dataset.manifest import config_diff, file_sha256, read_manifest, write_manifest
from joulepath.dataset.reader import dataset_terrain, read_dataset
from joulepath.dataset.schema import (
    DEFAULT_SHARD_SIZE,
    FORMAT,
    FORMAT_VERSION,
    MANIFEST,
    SCHEMA,
    SHARD_DIR,
    STATUSES,
    shard_path,
)
from joulepath.dataset.shards import (
    is_consistent,
    is_well_formed,
    plan_shards,
    read_shard,
    shard_table,
    status_counts,
    write_shard,
)

__all__ = [
    "DEFAULT_SHARD_SIZE",
    "FORMAT",
    "FORMAT_VERSION",
    "MANIFEST",
    "SCHEMA",
    "SHARD_DIR",
    "STATUSES",
    "config_diff",
    "dataset_terrain",
    "file_sha256",
    "is_consistent",
    "is_well_formed",
    "plan_shards",
    "read_dataset",
    "read_manifest",
    "read_shard",
    "shard_path",
    "shard_table",
    "status_counts",
    "write_manifest",
    "write_shard",
]
