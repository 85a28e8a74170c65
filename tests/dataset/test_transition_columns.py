"""Format version 2: the transition columns round-trip, and version-1 datasets read with settled-start defaults."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from joulepath.dataset import (
    FORMAT_VERSION,
    MANIFEST,
    SCHEMA,
    SCHEMA_V1,
    SETTLED,
    V2_COLUMNS,
    read_dataset,
    read_shard,
    shard_path,
    shard_table,
    upgrade_v1,
    write_shard,
)
from joulepath.errors import DatasetError
from joulepath.lattice import Lattice

LATTICE, SEED, SPEED = Lattice(), 11, 0.2


def samples(n: int) -> dict[str, np.ndarray]:
    """Per-sample arrays of n closed-form samples (E_c 13.75 J, E_r 1 J, end pose on the nominal arc)."""
    ids = np.arange(n, dtype=np.int64)
    poses = np.column_stack([1.0 + 0.01 * ids, 2.0 - 0.01 * ids, np.linspace(-3.0, 3.0, n)])
    prims = ids % LATTICE.n
    return {"ids": ids, "poses": poses, "primitives": prims, "status": np.array(["ok"] * n, dtype=object),
            "energy_consumed": np.full(n, 13.75), "energy_recovered": np.ones(n),
            "end_poses": LATTICE.end_poses(poses, prims)}


def test_schema_v2_is_v1_plus_the_transition_columns():
    assert FORMAT_VERSION == 2
    assert list(SCHEMA.names) == list(SCHEMA_V1.names) + [f.name for f in V2_COLUMNS]
    assert SCHEMA.field("prev_primitive").type == "int8" and SCHEMA.field("prev_curvature").type == "double"


def test_transition_columns_round_trip(tmp_path):
    s = samples(6)
    prev = np.array([SETTLED, 0, 8, 4, 2, 6])
    k = LATTICE.curvature(s["primitives"])
    prev_k = np.where(prev < 0, k, LATTICE.curvature(np.maximum(prev, 0)))
    steer = np.array([np.nan, 1.5, 4.8, 0.0, 0.3, 2.2])
    table = shard_table(0, s["ids"], s["poses"], s["primitives"], s["energy_consumed"], s["energy_recovered"],
                        s["status"], s["end_poses"], terrain="plane.npz", seed=SEED, curvature=k, speed=SPEED,
                        prev_primitives=prev, prev_curvature=prev_k, steering_energy=steer,
                        prev_energy=np.array([np.nan, 18.6, 12.3, 8.2, 9.0, 10.0]),
                        settled_energy=np.full(6, 7.8), prev_settled_energy=np.array([np.nan, 7.8, 7.9, 8.2, 8.1, 8.0]))
    path = shard_path(tmp_path, 0)
    write_shard(table, path)
    back = read_shard(path)
    assert back.equals(table) and back.schema.equals(SCHEMA)
    assert back.column("prev_primitive").to_pylist() == prev.tolist()
    assert np.allclose(back.column("prev_curvature").to_numpy(), prev_k)
    # NaN means "not metered" and is stored as null, so tables with it still compare equal
    assert back.column("steering_energy").to_pylist()[0] is None
    assert back.column("steering_energy").to_pylist()[1:] == steer[1:].tolist()


def test_per_edge_defaults_are_the_settled_start(tmp_path):
    s = samples(4)
    k = LATTICE.curvature(s["primitives"])
    t = shard_table(0, s["ids"], s["poses"], s["primitives"], s["energy_consumed"], s["energy_recovered"],
                    s["status"], s["end_poses"], terrain="plane.npz", seed=SEED, curvature=k, speed=SPEED)
    assert (t.column("prev_primitive").to_numpy() == SETTLED).all()
    assert np.array_equal(t.column("prev_curvature").to_numpy(), k)  # the steering preset: no curvature change
    net = s["energy_consumed"] - s["energy_recovered"]
    assert np.array_equal(t.column("settled_energy").to_numpy(), net)
    assert t.column("prev_energy").null_count == 4


def _downgrade_to_v1(out):
    """Rewrite a dataset as joulepath's format version 1 wrote it: v1 shards, version 1 in the manifest."""
    m = json.loads((out / MANIFEST).read_text())
    m["version"] = 1
    shards = {}
    for path in sorted((out / "shards").glob("*.parquet")):
        t = pq.read_table(path).select(SCHEMA_V1.names)
        pq.write_table(t.cast(SCHEMA_V1), path, compression="zstd")
        shards[path.name] = hashlib.sha256(path.read_bytes()).hexdigest()
    m["shards"] = shards
    (out / MANIFEST).write_text(json.dumps(m))


def test_version_1_dataset_reads_with_settled_defaults(dataset):
    out = dataset
    v2 = read_dataset(out, include_faults=True)
    _downgrade_to_v1(out)
    assert read_shard(shard_path(out, 0)).schema.equals(SCHEMA_V1)
    v1 = read_dataset(out, include_faults=True)
    assert v1.schema.equals(SCHEMA)
    # the columns version 1 had are unchanged; the new ones say "settled start, steering not metered"
    for name in SCHEMA_V1.names:
        assert v1.column(name).equals(v2.column(name)), name
    assert (v1.column("prev_primitive").to_numpy() == SETTLED).all()
    assert np.array_equal(v1.column("prev_curvature").to_numpy(), v1.column("curvature").to_numpy())
    assert v1.column("steering_energy").null_count == v1.num_rows
    assert np.array_equal(v1.column("settled_energy").to_numpy(),
                          (v1.column("energy_consumed").to_numpy() - v1.column("energy_recovered").to_numpy()))


def test_v1_shard_under_a_v2_manifest_is_inconsistent(dataset):
    out = dataset
    path = shard_path(out, 1)
    t = pq.read_table(path).select(SCHEMA_V1.names).cast(SCHEMA_V1)
    m = json.loads((out / MANIFEST).read_text())
    m.pop("shards", None)
    (out / MANIFEST).write_text(json.dumps(m))
    pq.write_table(t, path)
    with pytest.raises(DatasetError, match="1 unreadable or inconsistent"):
        read_dataset(out)
    assert upgrade_v1(t).schema.equals(SCHEMA) and upgrade_v1(upgrade_v1(t)).equals(upgrade_v1(t))
