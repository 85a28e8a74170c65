"""One shard: the table's schema and values, the atomic write, and the checks a shard must pass."""

from __future__ import annotations

import numpy as np
import pyarrow.compute as pc
import pytest

from joulepath.dataset import (
    SCHEMA,
    STATUSES,
    is_consistent,
    is_well_formed,
    plan_shards,
    read_shard,
    shard_path,
    shard_table,
    status_counts,
    write_shard,
)
from joulepath.errors import DatasetError
from joulepath.lattice import Lattice


def test_plan_shards_partitions_sample_ids_exactly():
    for n, size in [(1, 256), (256, 256), (257, 256), (1000, 7)]:
        ranges = plan_shards(n, size)
        ids = np.concatenate([np.arange(a, b) for a, b in ranges])
        assert np.array_equal(ids, np.arange(n))
        assert all(b - a == size for a, b in ranges[:-1]) and 1 <= ranges[-1][1] - ranges[-1][0] <= size
    with pytest.raises(DatasetError, match="--trajectories"):
        plan_shards(0, 10)
    with pytest.raises(DatasetError, match="--shard-size"):
        plan_shards(10, 0)


def test_shard_path_is_numbered_under_shards(tmp_path):
    assert shard_path(tmp_path, 7) == tmp_path / "shards" / "shard-00007.parquet"
    assert sorted(shard_path(tmp_path, k).name for k in (10, 9, 100)) == [
        "shard-00009.parquet", "shard-00010.parquet", "shard-00100.parquet"]  # name order is sample order


def test_shard_table_has_the_schema_and_the_given_values():
    lat = Lattice()
    ids = np.arange(40, 45)
    poses = np.column_stack([ids * 0.5, -ids * 0.25, np.linspace(-3.0, 3.0, 5)])
    prims = np.array([0, 4, 8, 2, 4])
    e_c = np.array([12.5, -0.0, 3.0, 0.0, 7.25])  # a meter may give -0.0; the file stores +0.0
    table = shard_table(3, ids, poses, prims, e_c, np.zeros(5), ["ok", "ok", "stall", "ok", "ok"],
                        poses + 1.0, terrain="map.ply", seed=9, curvature=lat.curvature(prims), speed=0.2)
    assert table.schema.equals(SCHEMA)
    assert table.column("sample_id").to_pylist() == list(range(40, 45))
    assert np.array_equal(table.column("x").to_numpy(), poses[:, 0])
    assert np.array_equal(table.column("end_yaw").to_numpy(), poses[:, 2] + 1.0)
    assert np.allclose(table.column("curvature").to_numpy(), lat.curvatures[prims])
    assert np.allclose(table.column("curvature").to_numpy()[[0, 2]], [-1.14, 1.14])
    e = table.column("energy_consumed").to_numpy()
    assert np.array_equal(e, e_c) and not np.signbit(e).any()
    assert set(table.column("speed").to_pylist()) == {0.2} and set(table.column("terrain").to_pylist()) == {"map.ply"}
    assert set(table.column("seed").to_pylist()) == {9} and set(table.column("shard").to_pylist()) == {3}


def test_write_is_atomic_and_same_table_same_bytes(tmp_path, make_table):
    table = make_table(1, 8, 16)
    path = shard_path(tmp_path, 1)
    write_shard(table, path)
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # no temporary file left behind
    assert read_shard(path).equals(table)
    first = path.read_bytes()
    write_shard(make_table(1, 8, 16), tmp_path / "again.parquet")
    assert (tmp_path / "again.parquet").read_bytes() == first  # no timestamps in the file


def test_unreadable_shards_read_as_none(tmp_path, make_table):
    path = tmp_path / "s.parquet"
    assert read_shard(path) is None  # absent
    write_shard(make_table(0, 0, 8), path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # truncated, as by a crash without the atomic rename
    assert read_shard(path) is None
    path.write_bytes(b"not parquet")
    assert read_shard(path) is None


def test_consistency_catches_each_kind_of_damage(make_table):
    good = make_table(1, 8, 16)
    assert is_well_formed(good, 8) and is_consistent(good, 8, 16, seed=11, terrain="plane.npz")
    assert not is_well_formed(good, 7) and not is_well_formed(good.drop_columns(["shard"]), 8)
    assert not is_consistent(good.slice(0, 7), 8, 16, seed=11, terrain="plane.npz")  # a row short
    assert not is_consistent(good, 0, 8, seed=11, terrain="plane.npz")  # right file, wrong place
    assert not is_consistent(make_table(1, 8, 16, seed=12), 8, 16, seed=11, terrain="plane.npz")
    assert not is_consistent(make_table(1, 8, 16, terrain="other.npz"), 8, 16, seed=11, terrain="plane.npz")
    e_c = good.column("energy_consumed").to_numpy().copy()
    ok = np.asarray(good.column("status").to_pylist()) == "ok"
    i_ok, i_fault = np.flatnonzero(ok)[0], np.flatnonzero(~ok)[0]
    for i, expected in ((i_fault, True), (i_ok, False)):  # negative energy only matters on an "ok" row
        bad = e_c.copy()
        bad[i] = -1.0
        t = good.set_column(good.schema.get_field_index("energy_consumed"), SCHEMA.field("energy_consumed"),
                            [bad])
        assert is_consistent(t, 8, 16, seed=11, terrain="plane.npz") is expected


def test_status_counts_list_every_status_then_unknown_ones(tmp_path, make_table):
    paths = [tmp_path / "a.parquet", tmp_path / "b.parquet"]
    write_shard(make_table(0, 0, 8), paths[0])  # ids 0, 3, 6 stall
    odd = make_table(1, 8, 12)
    odd = odd.set_column(odd.schema.get_field_index("status"), SCHEMA.field("status"),
                         [pc.if_else(pc.equal(odd.column("sample_id"), 10), "zapped", odd.column("status"))])
    write_shard(odd, paths[1])  # ids 8, 11 ok; 9 stall; 10 "zapped"
    counts = status_counts(paths)
    assert list(counts) == [*STATUSES, "zapped"]
    assert counts["ok"] == 7 and counts["stall"] == 4 and counts["zapped"] == 1 and sum(counts.values()) == 12
    assert all(counts[s] == 0 for s in STATUSES if s not in ("ok", "stall"))


def test_a_write_failing_part_way_leaves_the_previous_shard(tmp_path, make_table, monkeypatch):
    import joulepath.dataset.shards as shards
    from joulepath.fileio import OutputError

    path = shard_path(tmp_path, 0)
    write_shard(make_table(0, 0, 8), path)
    before = path.read_bytes()
    real = shards.pq.write_table

    def half_then_full_disk(table, where, **kw):
        real(table, where, **kw)
        data = open(where, "rb").read()
        open(where, "wb").write(data[: len(data) // 2])
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(shards.pq, "write_table", half_then_full_disk)
    with pytest.raises(OutputError, match="shard-00000.parquet: no space left on the device"):
        write_shard(make_table(0, 0, 8, seed=12), path)
    assert path.read_bytes() == before
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # the half-written temporary is gone


def test_fingerprint_travels_in_the_file_and_hash_is_of_the_bytes(tmp_path, make_table):
    import hashlib

    from joulepath.dataset import fingerprint_of, read_shard_bytes, with_fingerprint

    path = tmp_path / "s.parquet"
    t = make_table(0, 0, 8)
    assert fingerprint_of(t) is None
    write_shard(with_fingerprint(t, "ab" * 32), path)
    digest, back = read_shard_bytes(path)
    assert digest == hashlib.sha256(path.read_bytes()).hexdigest()
    assert fingerprint_of(back) == "ab" * 32 and back.equals(t) and is_well_formed(back, 8)
    path.write_bytes(b"not parquet")
    assert read_shard_bytes(path) == (hashlib.sha256(b"not parquet").hexdigest(), None)
    assert read_shard_bytes(tmp_path / "absent.parquet") is None
