"""``manifest.json``: round trip, atomic write, the errors for what is not a joulepath manifest, config diffs."""

from __future__ import annotations

import hashlib
import json

import pytest

from joulepath.dataset import FORMAT, FORMAT_VERSION, MANIFEST, config_diff, file_sha256, read_manifest, write_manifest
from joulepath.errors import DatasetError


def test_manifest_round_trip_keeps_config_and_extra_keys(tmp_path):
    config = {"terrain": "a.ply", "seed": 3, "lattice": {"n": 9, "length": 1.375}, "resolution": None}
    write_manifest(tmp_path, config, complete=False, status_counts={"ok": 4})
    m = read_manifest(tmp_path)
    assert m == {"format": FORMAT, "version": FORMAT_VERSION, "config": config, "complete": False,
                 "status_counts": {"ok": 4}}
    assert list(m) == ["format", "version", "config", "complete", "status_counts"]
    write_manifest(tmp_path, config, complete=True)  # replaced whole, not merged
    assert read_manifest(tmp_path)["complete"] is True and "status_counts" not in read_manifest(tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == [MANIFEST]  # no temporary file left behind


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "manifest.json is missing"),
        ("{not json", "not valid JSON"),
        (json.dumps([1, 2]), "not a joulepath dataset manifest"),
        (json.dumps({"format": "parquet-thing", "version": 1, "config": {}}), "not a joulepath dataset manifest"),
        (json.dumps({"format": FORMAT, "version": 1}), "not a joulepath dataset manifest"),
        (json.dumps({"format": FORMAT, "version": FORMAT_VERSION + 1, "config": {}}),
         f"format version {FORMAT_VERSION + 1}, this joulepath reads {FORMAT_VERSION}"),
    ],
)
def test_what_is_not_a_manifest_is_refused_with_its_reason(tmp_path, content, message):
    if content is not None:
        (tmp_path / MANIFEST).write_text(content)
    with pytest.raises(DatasetError, match=message):
        read_manifest(tmp_path)


def test_missing_directory_is_named(tmp_path):
    with pytest.raises(DatasetError, match=r"dataset directory .*nope does not exist"):
        read_manifest(tmp_path / "nope")


def test_config_diff_names_each_changed_key_once_in_key_order():
    old = {"seed": 1, "timestep": 0.001, "terrain": "a.ply", "n_trajectories": 10}
    new = {"seed": 2, "timestep": 0.001, "terrain": "b.ply", "shard_size": 256, "n_trajectories": 10}
    assert config_diff(old, new) == [
        "seed: 1 in the manifest, 2 now",
        "shard_size: None in the manifest, 256 now",
        "terrain: 'a.ply' in the manifest, 'b.ply' now",
    ]
    assert config_diff(new, dict(new)) == []


def test_file_sha256_is_the_sha256_of_the_bytes(tmp_path):
    data = bytes(range(256)) * 9000  # 2.2 MiB: more than one read block
    (tmp_path / "t.bin").write_bytes(data)
    assert file_sha256(tmp_path / "t.bin") == hashlib.sha256(data).hexdigest()
