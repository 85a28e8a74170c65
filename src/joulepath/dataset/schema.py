"""What a dataset directory holds: the shard columns, the manifest's format marker and the file layout.

A dataset is a directory::

    DIR/manifest.json                  what was collected and how (keys in docs/dataset.md)
    DIR/<terrain file>                 a byte copy of the terrain the samples were driven on
    DIR/shards/shard-00000.parquet     samples 0 … shard_size-1, then the next shard, …
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pyarrow as pa

FORMAT = "joulepath-dataset"
"""The manifest's ``format`` value."""
FORMAT_VERSION = 2
"""The manifest's ``version`` value this joulepath writes (version 2 added the transition columns, `V2_COLUMNS`)."""
READABLE_VERSIONS = (1, 2)
"""Manifest versions this joulepath reads: version-1 shards get `V2_COLUMNS` with their settled-start defaults."""
SETTLED = -1
"""``prev_primitive`` of a sample metered from a settled start (the paper's per-edge protocol)."""
MANIFEST = "manifest.json"
SHARD_DIR = "shards"
DEFAULT_SHARD_SIZE = 256
STATUSES = ("ok", "tipover", "stall", "off_map", "diverged", "off_path")
"""Values of the ``status`` column: "ok" or the name of the fault the simulator flagged."""

SCHEMA_V1 = pa.schema(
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
"""Columns of a version-1 shard."""

V2_COLUMNS = (
    pa.field("prev_primitive", pa.int8(), nullable=False),
    pa.field("prev_curvature", pa.float64(), nullable=False),
    pa.field("steering_energy", pa.float64(), nullable=True),
    pa.field("prev_energy", pa.float64(), nullable=True),
    pa.field("settled_energy", pa.float64(), nullable=True),
    pa.field("prev_settled_energy", pa.float64(), nullable=True),
)
"""Columns version 2 appends (docs/dataset.md, "Transitions"): the primitive driven just before the metered one
(`SETTLED` for the per-edge protocol) and its curvature [1/m] (the steering preset, = ``curvature``, when settled),
the steering motor's net energy over the metered arc [J], the previous edge's driven net energy [J] (wheels and
steering; null when settled), and the net wheel energy [J] of the metered and the previous edge each driven alone
from a settled start (the baselines a transition term is the difference to; null where not driven or faulted)."""

SCHEMA = pa.schema(list(SCHEMA_V1) + list(V2_COLUMNS))
"""Columns of every shard this joulepath writes (units in docs/dataset.md)."""


def upgrade_v1(table: pa.Table) -> pa.Table:
    """A version-1 shard's ``table`` (schema `SCHEMA_V1`) with `V2_COLUMNS` appended at their settled-start
    defaults: ``prev_primitive`` = `SETTLED`, ``prev_curvature`` = ``curvature``, ``settled_energy`` = E_c − E_r,
    ``steering_energy`` / ``prev_energy`` / ``prev_settled_energy`` null (not metered). Other tables pass unchanged."""
    if not table.schema.equals(SCHEMA_V1):
        return table
    n = table.num_rows
    nan = pa.nulls(n, pa.float64())
    ec = table.column("energy_consumed").to_numpy()
    er = table.column("energy_recovered").to_numpy()
    values = {
        "prev_primitive": pa.array(np.full(n, SETTLED, dtype=np.int8), pa.int8()),
        "prev_curvature": table.column("curvature"),
        "steering_energy": nan,
        "prev_energy": nan,
        "settled_energy": pa.array(ec - er + 0.0, pa.float64()),
        "prev_settled_energy": nan,
    }
    return pa.Table.from_arrays(table.columns + [values[f.name] for f in V2_COLUMNS], schema=SCHEMA)


def shard_path(out: str | os.PathLike, shard: int) -> Path:
    """File of shard ``shard`` (0-based) in dataset directory ``out``."""
    return Path(out) / SHARD_DIR / f"shard-{shard:05d}.parquet"
