"""Collected datasets on disk: the Parquet shard schema, the manifest, shard checks, and reading them back.

Writing a dataset's samples is the collector's job (`joulepath.sim.collection`); this package knows only files,
so models and evaluation read datasets without importing the simulator.
"""

from joulepath.dataset.manifest import (
    CONFIG_TYPES,
    config_diff,
    config_fingerprint,
    file_sha256,
    read_manifest,
    require_config,
    write_manifest,
)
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
    FINGERPRINT_KEY,
    fingerprint_of,
    is_consistent,
    is_well_formed,
    plan_shards,
    read_shard,
    read_shard_bytes,
    shard_table,
    status_counts,
    with_fingerprint,
    write_shard,
)

__all__ = [
    "CONFIG_TYPES",
    "DEFAULT_SHARD_SIZE",
    "FINGERPRINT_KEY",
    "FORMAT",
    "FORMAT_VERSION",
    "MANIFEST",
    "SCHEMA",
    "SHARD_DIR",
    "STATUSES",
    "config_diff",
    "config_fingerprint",
    "dataset_terrain",
    "file_sha256",
    "fingerprint_of",
    "is_consistent",
    "is_well_formed",
    "plan_shards",
    "read_dataset",
    "read_manifest",
    "read_shard",
    "read_shard_bytes",
    "require_config",
    "shard_path",
    "shard_table",
    "status_counts",
    "with_fingerprint",
    "write_manifest",
    "write_shard",
]
