"""What a dataset directory holds: the shard columns, the manifest's format marker and the file layout.

A dataset is a directory::

    DIR/manifest.json                  what was collected and how (keys in docs/dataset.md)
    DIR/<terrain file>                 a byte copy of the terrain the samples were driven on
    DIR/shards/shard-00000.parquet     samples 0 … shard_size-1, then the next shard, …
"""

from __future__ import annotations

import os
from pathlib import Path

import pyarrow as pa

FORMAT = "joulepath-dataset"
"""The manifest's ``format`` value."""
FORMAT_VERSION = 1
"""The manifest's ``version`` value this joulepath reads and writes."""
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


def shard_path(out: str | os.PathLike, shard: int) -> Path:
    """File of shard ``shard`` (0-based) in dataset directory ``out``."""
    return Path(out) / SHARD_DIR / f"shard-{shard:05d}.parquet"
