"""``manifest.json``: round trip, atomic write, the errors for what is not a joulepath manifest, config diffs."""

from __future__ import annotations

import hashlib
import json
import re

import hypothesis.strategies as st
import pytest
from hypothesis import HealthCheck, given, settings

from joulepath.dataset import (
    CONFIG_TYPES,
    FORMAT,
    FORMAT_VERSION,
    MANIFEST,
    config_diff,
    file_sha256,
    read_manifest,
    write_manifest,
)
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


def _good_config(tmp_path) -> dict:
    return {"terrain": "a.npz", "terrain_sha256": "0" * 64, "resolution": None, "n_trajectories": 10, "seed": 3,
            "shard_size": 4, "timestep": 0.002, "spec_name": "marcel", "spec_hash": "ab12", "lattice": {"n": 9},
            "protocol": {"settle": 1.0}, "sampler": {"margin": 0.25}}


@pytest.mark.parametrize(("key", "value", "message"), [
    ("seed", "3", "config.seed must be an integer, got '3'"),
    ("seed", 3.0, "config.seed must be an integer, got 3.0"),
    ("seed", False, "config.seed must be an integer, got False"),
    ("seed", -1, "config.seed must be in [0, 2^63), got -1"),
    ("n_trajectories", 0, "config.n_trajectories must be at least 1, got 0"),
    ("shard_size", None, "config.shard_size must be an integer, got None"),
    ("timestep", float("inf"), "config.timestep must be a number, got inf"),
    ("timestep", -0.001, "config.timestep must be in (0, 0.01], got -0.001"),
    ("timestep", 0.5, "config.timestep must be in (0, 0.01], got 0.5"),
    ("resolution", 7, "config.resolution must be in [0.005, 5], got 7"),
    ("resolution", "0.1", "config.resolution must be a number"),
    ("terrain", "sub/a.npz", "config.terrain must be a file name inside the dataset directory"),
    ("terrain", "..", "config.terrain must be a file name"),
    ("terrain_sha256", "A" * 64, "config.terrain_sha256 must be 64 hex digits"),
    ("protocol", [1.0], "config.protocol must be an object"),
])
def test_config_values_of_the_wrong_type_or_range_are_named(tmp_path, key, value, message):
    data = {"format": FORMAT, "version": FORMAT_VERSION, "config": _good_config(tmp_path) | {key: value}}
    (tmp_path / MANIFEST).write_text(json.dumps(data))  # a hand edit (json writes inf as a bare Infinity)
    with pytest.raises(DatasetError, match=re.escape(message)):
        read_manifest(tmp_path)


def test_required_keys_are_named_and_none_is_not_missing(tmp_path):
    from joulepath.dataset import require_config

    cfg = _good_config(tmp_path)
    del cfg["seed"], cfg["timestep"]
    write_manifest(tmp_path, cfg)
    m = read_manifest(tmp_path)
    assert require_config(m, ["resolution", "terrain"], tmp_path)["resolution"] is None
    with pytest.raises(DatasetError, match=r"manifest.json lacks config key\(s\) seed, timestep"):
        require_config(m, ["seed", "resolution", "timestep"], tmp_path)


def test_write_failing_part_way_keeps_the_previous_manifest(tmp_path, monkeypatch):
    from joulepath import fileio

    write_manifest(tmp_path, {"seed": 1})
    before = (tmp_path / MANIFEST).read_bytes()

    def replace(src, dst):
        raise OSError(28, "No space left on device")  # the data reached the temporary file, the rename fails

    monkeypatch.setattr(fileio.os, "replace", replace)
    with pytest.raises(fileio.OutputError, match="no space left"):
        write_manifest(tmp_path, {"seed": 2})
    assert (tmp_path / MANIFEST).read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == [MANIFEST]


_json = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=6,
)
_KEYS = ["format", "version", "config", "complete", "shards", "status_counts",
         *(f"config.{k}" for k in CONFIG_TYPES)]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(edits=st.lists(st.tuples(st.sampled_from(_KEYS), st.one_of(st.just("<delete>"), _json)), min_size=1,
                      max_size=4))
def test_fuzzed_manifests_are_read_or_refused_with_a_dataset_error(tmp_path, edits):
    """Random values (NaN, ±inf, huge, nested, unicode, wrong types) at random keys, or keys deleted: read_manifest
    returns a manifest whose known keys have their documented types, or raises DatasetError; nothing else."""
    data = {"format": FORMAT, "version": FORMAT_VERSION, "config": _good_config(tmp_path), "complete": True,
            "shards": {"shard-00000.parquet": "1" * 64}}
    for key, value in edits:
        d, last = data, key
        if key.startswith("config."):
            if not isinstance(data.get("config"), dict):
                continue
            d, last = data["config"], key.removeprefix("config.")
        if value == "<delete>":
            d.pop(last, None)
        else:
            d[last] = value
    (tmp_path / MANIFEST).write_text(json.dumps(data))
    try:
        m = read_manifest(tmp_path)
    except DatasetError as exc:
        assert "\n" not in str(exc)
        return
    cfg = m["config"]
    for key, (kind, nullable) in CONFIG_TYPES.items():
        v = cfg.get(key)
        if v is None:
            assert key not in cfg or nullable
            continue
        assert not isinstance(v, bool)
        assert isinstance(v, {"an integer": int, "a number": (int, float), "a string": str, "an object": dict}[kind])
    assert all(isinstance(cfg[k], int) and cfg[k] >= 1 for k in ("n_trajectories", "shard_size") if k in cfg)
