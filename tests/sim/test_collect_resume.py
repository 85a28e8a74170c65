"""`collect` never destroys: resume refuses a manifest that disagrees with its shards, malformed manifests are one
line, and a write that fails part-way keeps what was there. Fault injection, in this process.

The physics is replaced by a closed-form drive (`executors._simulator` monkeypatched: 10 J per metre, the nominal
arc's end), so a 12-sample collection takes milliseconds; the samples, shards and manifest are the real ones.
Killed processes and worker pools are in test_collect_kill.py.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
from pathlib import Path
from types import SimpleNamespace

import hypothesis.strategies as st
import numpy as np
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, event, given, settings

from joulepath.cli import run
from joulepath.dataset import MANIFEST, SCHEMA, config_fingerprint, file_sha256, read_dataset, read_manifest
from joulepath.errors import DatasetError
from joulepath.fileio import DirectoryLock, OutputError
from joulepath.lattice import Lattice
from joulepath.sim.collection import collect, executors
from joulepath.terrain import io as terrain_io
from joulepath.terrain.heightmap import HeightMap

N, SHARD, SEED, DT = 12, 4, 3, 0.002
LATTICE = Lattice()


def arc_drive(poses: np.ndarray, primitives: np.ndarray) -> SimpleNamespace:
    """Closed-form stand-in for the physics: 10 J/m consumed, 1 J recovered, ends on the nominal arc."""
    n = len(poses)
    return SimpleNamespace(energy_consumed=np.full(n, 10.0 * LATTICE.length), energy_recovered=np.ones(n),
                           status=np.array(["ok"] * n, dtype=object), end_poses=LATTICE.end_poses(poses, primitives))


def _closed_form(hm, job, nthread) -> SimpleNamespace:
    return SimpleNamespace(drive=arc_drive, close=lambda: None)


@pytest.fixture(autouse=True)
def closed_form_physics(monkeypatch):
    monkeypatch.setattr(executors, "_simulator", _closed_form)


@pytest.fixture(scope="module")
def terrain_file(tmp_path_factory) -> Path:
    res, n = 0.0625, 97  # 6 m square, 10 % slope
    x = np.arange(n) * res
    path = tmp_path_factory.mktemp("terrain") / "slope.npz"
    terrain_io.write(HeightMap(z=np.broadcast_to(0.1 * x, (n, n)).copy(), resolution=res, origin=(0.0, 0.0)), path)
    return path


def collect_into(out: Path, terrain: Path, **kw):
    return collect(terrain, out, kw.pop("n", N), SEED, shard_size=kw.pop("shard_size", SHARD), timestep=DT, **kw)


@pytest.fixture(scope="module")
def complete_once(tmp_path_factory, terrain_file) -> Path:
    out = tmp_path_factory.mktemp("complete") / "ds"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(executors, "_simulator", _closed_form)
        collect_into(out, terrain_file)
    return out


@pytest.fixture
def complete(tmp_path, complete_once) -> Path:
    """A complete 12-sample collection in 3 shards, this test's own copy."""
    out = tmp_path / "ds"
    shutil.copytree(complete_once, out)
    return out


def snapshot(root: Path) -> dict[str, tuple[bytes, int] | None]:
    """Every path under ``root`` → (bytes, mtime in ns) for files, None for directories."""
    snap: dict[str, tuple[bytes, int] | None] = {".": None}
    for p in sorted(root.rglob("*")):
        snap[str(p.relative_to(root))] = (p.read_bytes(), p.stat().st_mtime_ns) if p.is_file() else None
    snap["."] = (b"", root.stat().st_mtime_ns)
    return snap


def shard_bytes(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((out / "shards").glob("*.parquet"))}


def edit_manifest(out: Path, change) -> None:
    data = json.loads((out / MANIFEST).read_text())
    change(data)
    (out / MANIFEST).write_text(json.dumps(data))


def resume_cli(out: Path, capsys) -> tuple[int, str]:
    rc = run(["collect", "--out", str(out), "--resume"])
    err = capsys.readouterr().err
    return rc, err


def test_manifest_records_each_shard_hash_and_shards_carry_the_config_fingerprint(complete):
    m = read_manifest(complete)
    names = [f"shard-{k:05d}.parquet" for k in range(N // SHARD)]
    assert m["shards"] == {n: file_sha256(complete / "shards" / n) for n in names}
    fp = config_fingerprint(m["config"])
    for n in names:
        meta = pq.read_schema(complete / "shards" / n).metadata
        assert meta[b"joulepath.config_sha256"] == fp.encode()
    assert read_dataset(complete).schema.equals(SCHEMA)
    grown = dict(m["config"], n_trajectories=N + 5)
    assert config_fingerprint(grown) == fp  # growing a collection keeps its shards
    assert config_fingerprint(dict(m["config"], timestep=0.001)) != fp


def _set(path: str, value):
    def change(data):
        d = data
        *parents, last = path.split(".")
        for p in parents:
            d = d[p]
        d[last] = value

    return change


HAND_EDITS = {  # manifest edit → words the refusal must contain
    "seed": (_set("config.seed", SEED + 1), "seed 3, the manifest says 4"),
    "timestep": (_set("config.timestep", 0.001), "other settings"),
    "shard_size": (_set("config.shard_size", 3), "holds samples"),
    "fewer_trajectories": (_set("config.n_trajectories", 10), "shard 2 is samples 8…9"),
    "terrain_sha256": (_set("config.terrain_sha256", "0" * 64), "different collection"),
    "protocol": (_set("config.protocol.settle", 9.0), "different collection (protocol"),
    "sampler": (_set("config.sampler.margin", 0.5), "different collection (sampler"),
    "spec_hash": (_set("config.spec_hash", "f" * 16), "different collection (spec_hash"),
    "shard_hash": (lambda d: d["shards"].update({"shard-00001.parquet": "a" * 64}), "bytes changed"),
}


@pytest.mark.parametrize("state", ["complete", "interrupted"])
@pytest.mark.parametrize("edit", sorted(HAND_EDITS))
def test_hand_edited_manifest_is_refused_and_nothing_is_touched(complete, capsys, edit, state):
    change, words = HAND_EDITS[edit]
    if state == "interrupted":  # the first shard is still to do
        (complete / "shards" / "shard-00000.parquet").unlink()
        edit_manifest(complete, lambda d: (d.update(complete=False), d["shards"].pop("shard-00000.parquet")))
    edit_manifest(complete, change)
    before = snapshot(complete)
    rc, err = resume_cli(complete, capsys)
    assert rc == 2 and words in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert snapshot(complete) == before  # no file's bytes or mtime changed, nothing created or removed
    with pytest.raises(DatasetError):
        collect(None, complete, None, None, resume=True)
    assert snapshot(complete) == before


def test_a_shard_edited_after_it_was_written_is_refused(complete, capsys):
    path = complete / "shards" / "shard-00001.parquet"
    t = pq.read_table(path)
    e = t.column("energy_consumed").to_numpy().copy()
    e[0] += 1.0  # still a well-formed shard of this collection, but not the bytes that were written
    pq.write_table(t.set_column(t.schema.get_field_index("energy_consumed"), SCHEMA.field("energy_consumed"), [e]),
                   path, compression="zstd")
    before = snapshot(complete)
    rc, err = resume_cli(complete, capsys)
    assert rc == 2 and "shards/shard-00001.parquet" in err and "bytes changed" in err
    assert snapshot(complete) == before
    with pytest.raises(DatasetError, match="changed after it was written"):
        read_dataset(complete)


def test_an_unrecorded_shard_is_kept_when_valid_refused_when_foreign(tmp_path, terrain_file, complete):
    # A run killed between a shard's rename and the manifest update leaves a valid shard the manifest does not
    # list: it is checked by content and kept.
    ref = shard_bytes(complete)
    edit_manifest(complete, lambda d: (d.update(complete=False), d["shards"].pop("shard-00002.parquet")))
    s = collect(None, complete, None, None, resume=True)
    assert (s.shards_kept, s.shards_run) == (3, 0) and shard_bytes(complete) == ref
    assert read_manifest(complete)["shards"]["shard-00002.parquet"] == file_sha256(complete / "shards" /
                                                                                   "shard-00002.parquet")
    # A readable shard of another collection (seed 4) dropped in place of an unrecorded one is refused.
    other = tmp_path / "other"
    collect(terrain_file, other, N, SEED + 1, shard_size=SHARD, timestep=DT)
    (complete / "shards" / "shard-00002.parquet").write_bytes((other / "shards" / "shard-00002.parquet").read_bytes())
    edit_manifest(complete, lambda d: d["shards"].pop("shard-00002.parquet"))
    before = snapshot(complete)
    with pytest.raises(DatasetError, match=r"shard-00002.parquet but it was collected with seed 4"):
        collect(None, complete, None, None, resume=True)
    assert snapshot(complete) == before


def test_growing_redoes_the_short_last_shard_and_keeps_the_rest(tmp_path, terrain_file):
    out = tmp_path / "grow"
    collect_into(out, terrain_file, n=10)  # shards of 4, 4, 2
    ref = tmp_path / "ref"
    collect_into(ref, terrain_file, n=14)
    s = collect(None, out, 14, None, resume=True)
    assert (s.shards_kept, s.shards_run) == (2, 2)
    assert shard_bytes(out) == shard_bytes(ref)
    assert read_manifest(out)["shards"] == read_manifest(ref)["shards"]


MALFORMED = {  # manifest.json content → words of the one-line error
    "empty": (b"", "not valid JSON"),
    "truncated": (None, "not valid JSON"),
    "binary": (b"\xff\xfe\x00garbage", "not valid JSON"),
    "list": (b"[1, 2]", "not a joulepath dataset manifest"),
    "config_list": ({"config": [1]}, "config must be an object"),
    "seed_string": ({"config.seed": "3"}, "config.seed must be an integer, got '3'"),
    "seed_float": ({"config.seed": 3.0}, "config.seed must be an integer, got 3.0"),
    "seed_bool": ({"config.seed": True}, "config.seed must be an integer, got True"),
    "n_zero": ({"config.n_trajectories": 0}, "config.n_trajectories must be at least 1"),
    "shard_size_negative": ({"config.shard_size": -4}, "config.shard_size must be at least 1"),
    "timestep_string": ({"config.timestep": "fast"}, "config.timestep must be a number"),
    "timestep_nan": ({"config.timestep": float("nan")}, "config.timestep must be a number, got nan"),
    "timestep_zero": ({"config.timestep": 0.0}, "config.timestep must be in (0, 0.01], got 0.0"),
    "resolution_list": ({"config.resolution": [0.1]}, "config.resolution must be a number"),
    "terrain_path": ({"config.terrain": "../slope.npz"}, "config.terrain must be a file name"),
    "terrain_int": ({"config.terrain": 7}, "config.terrain must be a string"),
    "sha_short": ({"config.terrain_sha256": "abc"}, "config.terrain_sha256 must be 64 hex digits"),
    "lattice_string": ({"config.lattice": "nine"}, "config.lattice must be an object"),
    "complete_string": ({"complete": "yes"}, "complete must be true or false"),
    "shards_list": ({"shards": ["a"]}, "shards must map shard file names"),
    "shards_bad_hash": ({"shards": {"shard-00000.parquet": 5}}, "shards must map shard file names"),
    "no_seed": ({"-config.seed": None}, "lacks config key(s) seed"),
    "no_timestep_no_shard_size": ({"-config.timestep": None, "-config.shard_size": None},
                                  "lacks config key(s) shard_size, timestep"),
    "version": ({"version": 3}, "format version 3"),  # 1 (older) and 2 (current) are read
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_manifest_is_one_line_exit_2_nothing_touched(complete, capsys, case):
    content, words = MALFORMED[case]
    path = complete / MANIFEST
    if content is None:
        path.write_bytes(path.read_bytes()[:100])
    elif isinstance(content, bytes):
        path.write_bytes(content)
    else:
        data = json.loads(path.read_text())
        for key, value in content.items():
            *parents, last = key.lstrip("-").split(".")
            d = data
            for p in parents:
                d = d[p]
            if key.startswith("-"):
                del d[last]
            else:
                d[last] = value
        path.write_text(json.dumps(data))  # allow_nan: json writes NaN as a bare token, which json reads back
    before = snapshot(complete)
    rc, err = resume_cli(complete, capsys)
    assert rc == 2 and words in " ".join(err.split()), err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert snapshot(complete) == before


def _fail_writes(monkeypatch, target: str, after: int):
    """Make the ``after``-th and later writes of a temporary file named ``.{target}*`` fail part-way: the bytes go
    to the disk, then fsync reports ENOSPC, as a full disk would."""
    real_fsync = os.fsync
    seen = {"n": 0}

    def fsync(fd: int) -> None:
        name = os.path.basename(os.readlink(f"/proc/self/fd/{fd}"))
        if name.startswith(f".{target}") and name.endswith(".tmp"):
            seen["n"] += 1
            if seen["n"] >= after:
                raise OSError(errno.ENOSPC, "No space left on device")
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    return seen


def test_a_shard_write_failing_part_way_keeps_the_previous_shards_and_manifest(tmp_path, terrain_file, complete,
                                                                           monkeypatch):
    out = tmp_path / "full-disk"
    seen = _fail_writes(monkeypatch, "shard-", after=3)
    with pytest.raises(OutputError, match="shard-00002.parquet: no space left on the device"):
        collect_into(out, terrain_file)
    assert seen["n"] == 3
    monkeypatch.undo()
    monkeypatch.setattr(executors, "_simulator", _closed_form)
    ref = shard_bytes(complete)
    assert shard_bytes(out) == {k: v for k, v in ref.items() if k < "shard-00002"}  # the first two, intact
    assert sorted(p.name for p in (out / "shards").iterdir()) == ["shard-00000.parquet", "shard-00001.parquet"]
    m = read_manifest(out)
    assert m["complete"] is False and sorted(m["shards"]) == ["shard-00000.parquet", "shard-00001.parquet"]
    s = collect(None, out, None, None, resume=True)
    assert (s.shards_kept, s.shards_run) == (2, 1) and shard_bytes(out) == ref


def test_a_manifest_write_failing_part_way_keeps_the_previous_manifest(tmp_path, terrain_file, complete,
                                                                      monkeypatch):
    out = tmp_path / "full-disk"
    _fail_writes(monkeypatch, MANIFEST, after=3)  # the first two manifests: start, after shard 0
    with pytest.raises(OutputError, match="manifest.json: no space left on the device"):
        collect_into(out, terrain_file)
    monkeypatch.undo()
    monkeypatch.setattr(executors, "_simulator", _closed_form)
    m = read_manifest(out)
    assert list(m["shards"]) == ["shard-00000.parquet"]  # the last one written whole
    assert not list(out.glob(".*.tmp")) and not list((out / "shards").glob(".*.tmp"))
    s = collect(None, out, None, None, resume=True)  # shard 1 was written, not yet recorded: kept by content
    assert (s.shards_kept, s.shards_run) == (2, 1) and shard_bytes(out) == shard_bytes(complete)


def test_a_locked_directory_is_refused_before_anything_is_written(complete, terrain_file, tmp_path, capsys):
    fresh = tmp_path / "fresh"
    for out, args in ((complete, ["--resume"]), (fresh, ["-t", str(terrain_file), "-n", "3", "-s", "1"])):
        with DirectoryLock(out):
            before = snapshot(out)
            rc = run(["collect", "--out", str(out), *args])
            err = capsys.readouterr().err
            assert rc == 2 and f"in use by another joulepath run (pid {os.getpid()})" in err
            assert snapshot(out) == before
    s = collect(None, complete, None, None, resume=True)  # released: the lock is the run's, not the directory's
    assert s.shards_run == 0


def test_a_killed_first_write_leaves_a_resumable_directory(tmp_path, terrain_file, complete):
    # What a run killed before its first manifest leaves: the lock file and a temporary manifest.
    out = tmp_path / "early"
    out.mkdir()
    (out / DirectoryLock.NAME).write_text("12345\n")
    (out / f".{MANIFEST}.abc123.json.tmp").write_text('{"format": "joul')
    s = collect_into(out, terrain_file, resume=True)
    assert s.shards_run == 3 and shard_bytes(out) == shard_bytes(complete)
    assert not list(out.glob(".*.tmp"))


_VALUES = st.one_of(st.just("<delete>"), st.none(), st.booleans(), st.integers(-3, 40), st.floats(),
                    st.text(max_size=6), st.lists(st.integers(0, 3), max_size=2), st.just({}))
_PATHS = ["format", "version", "complete", "shards", "status_counts", "heightmap", "versions",
          "shards/shard-00000.parquet", "shards/shard-00002.parquet", "config/lattice/n", "config/protocol/settle",
          "config/sampler/margin", *(f"config/{k}" for k in ("terrain", "terrain_sha256", "resolution",
                                                              "n_trajectories", "seed", "shard_size", "timestep",
                                                              "spec_name", "spec_hash"))]


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(edits=st.lists(st.tuples(st.sampled_from(_PATHS), _VALUES), min_size=1, max_size=3))
def test_fuzzed_manifest_edits_never_destroy_a_shard(complete_once, tmp_path_factory, capsys, edits):
    """Random hand edits of a complete collection's manifest, then ``collect --resume``: exit 0 or 2, never a
    traceback; on 2 one line and nothing touched; either way every shard that was there keeps its bytes."""
    out = tmp_path_factory.mktemp("fuzz") / "ds"
    shutil.copytree(complete_once, out)
    data = json.loads((out / MANIFEST).read_text())
    for path, value in edits:
        *parents, last = path.split("/")
        d = data
        for p in parents:
            d = d.get(p) if isinstance(d, dict) else None
        if not isinstance(d, dict):
            continue
        if value == "<delete>":
            d.pop(last, None)
        else:
            d[last] = value
    (out / MANIFEST).write_text(json.dumps(data))
    before = snapshot(out)
    shards = shard_bytes(out)
    rc, err = resume_cli(out, capsys)
    event(f"exit {rc}")
    assert rc in (0, 2) and "Traceback" not in err, err
    if rc == 2:
        assert len(err.strip().splitlines()) == 1 and snapshot(out) == before
    after = shard_bytes(out)
    assert {k: after.get(k) for k in shards} == shards
