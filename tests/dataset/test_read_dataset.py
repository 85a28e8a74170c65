"""Reading a dataset back: every sample once in id order, faults filtered, damage reported, terrain rebuilt."""

from __future__ import annotations

import numpy as np
import pytest

from joulepath.dataset import SCHEMA, dataset_terrain, read_dataset, read_manifest, shard_path, write_shard
from joulepath.errors import DatasetError


def test_faults_are_kept_and_filtered_on_read(dataset):
    everything = read_dataset(dataset, include_faults=True)
    ok = read_dataset(dataset)
    assert everything.schema.equals(SCHEMA)
    assert everything.column("sample_id").to_pylist() == list(range(20))
    status = np.array(everything.column("status").to_pylist())
    assert (status == "stall").sum() == 7  # samples 0, 3, …, 18
    assert ok.column("sample_id").to_pylist() == [i for i in range(20) if i % 3]
    assert set(ok.column("status").to_pylist()) == {"ok"}


def test_missing_and_damaged_shards_are_counted_and_resume_is_suggested(dataset):
    shard_path(dataset, 0).unlink()
    data = shard_path(dataset, 2).read_bytes()
    shard_path(dataset, 2).write_bytes(data[: len(data) // 3])
    with pytest.raises(DatasetError, match=r"incomplete: of 3 shards, 1 missing and 1 unreadable.*--resume"):
        read_dataset(dataset)


def test_a_shard_of_the_wrong_size_is_inconsistent(dataset, make_table):
    write_shard(make_table(1, 8, 15), shard_path(dataset, 1))  # 7 rows where the manifest says 8
    with pytest.raises(DatasetError, match="0 missing and 1 unreadable or inconsistent"):
        read_dataset(dataset)


def test_sample_ids_must_add_up(dataset, make_table):
    write_shard(make_table(1, 0, 8), shard_path(dataset, 1))  # shard 0's samples again, in shard 1's place
    with pytest.raises(DatasetError, match=r"sample ids are not 0\.\.19 exactly once"):
        read_dataset(dataset)


def test_read_dataset_errors(tmp_path, dataset):
    with pytest.raises(DatasetError, match="does not exist"):
        read_dataset(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="manifest"):
        read_dataset(tmp_path / "empty")
    (dataset / "manifest.json").write_text("{not json")
    with pytest.raises(DatasetError, match="JSON"):
        read_dataset(dataset)


def test_dataset_terrain_rebuilds_the_collection_terrain(dataset):
    from joulepath.terrain import load_terrain

    t1 = dataset_terrain(dataset)
    t2 = dataset_terrain(dataset)
    hm = load_terrain(dataset / "plane.npz").heightmap
    assert np.array_equal(t1.heightmap.z, hm.z) and t1.heightmap.resolution == hm.resolution == 0.125
    assert np.allclose(t1.heightmap.z[:, -1], 0.4)  # the plane rises 10 cm/m over its 4 m
    assert np.array_equal(t1.cloud.points, t2.cloud.points)  # sampled with the manifest's seed
    area = (hm.bounds[2] - hm.bounds[0]) * (hm.bounds[3] - hm.bounds[1])
    assert abs(len(t1.cloud) / area - 256.0) / 256.0 < 0.1
    dense = dataset_terrain(dataset, density=64.0)
    assert abs(len(dense.cloud) / area - 64.0) / 64.0 < 0.1
    # On the plane, the cloud's heights are the plane's: z = 0.1 x.
    assert np.allclose(t1.cloud.points[:, 2], 0.1 * t1.cloud.points[:, 0], atol=1e-9)


def test_dataset_terrain_refuses_a_missing_or_changed_terrain_copy(dataset, make_dataset, tmp_path):
    f = dataset / read_manifest(dataset)["config"]["terrain"]
    f.write_bytes(f.read_bytes() + b"\0")
    with pytest.raises(DatasetError, match="sha256 mismatch"):
        dataset_terrain(dataset)
    other = make_dataset(tmp_path / "other")
    (other / "plane.npz").unlink()
    with pytest.raises(DatasetError, match="lacks its terrain file plane.npz"):
        dataset_terrain(other)


def test_a_shard_changed_after_its_hash_was_recorded_is_refused(dataset, make_table):
    from joulepath.dataset import file_sha256, write_manifest

    m = read_manifest(dataset)
    names = [shard_path(dataset, k).name for k in range(3)]
    write_manifest(dataset, m["config"], complete=True,
                   shards={n: file_sha256(shard_path(dataset, k)) for k, n in enumerate(names)})
    assert read_dataset(dataset, include_faults=True).num_rows == 20
    t = make_table(1, 8, 16)
    e = t.column("energy_consumed").to_numpy().copy()
    e[3] = 99.0  # same shape, same ids, other numbers
    write_shard(t.set_column(t.schema.get_field_index("energy_consumed"), SCHEMA.field("energy_consumed"), [e]),
                shard_path(dataset, 1))
    with pytest.raises(DatasetError, match=r"shard-00001.parquet changed after it was written"):
        read_dataset(dataset)
