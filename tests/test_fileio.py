"""Atomic writes keep the old file on any failure; locks exclude a second run and die with their holder."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

from joulepath import fileio
from joulepath.fileio import DirectoryLock, OutputError, atomic_path, check_writable, write_json, write_text


def test_write_replaces_and_leaves_no_temporary(tmp_path):
    p = tmp_path / "r.json"
    write_json(p, {"a": 1})
    write_json(p, {"a": 2})
    assert json.loads(p.read_text()) == {"a": 2}
    assert sorted(x.name for x in tmp_path.iterdir()) == ["r.json"]
    assert oct(p.stat().st_mode & 0o777) == oct(0o666 & ~fileio._UMASK)


def test_failure_part_way_keeps_the_old_file(tmp_path):
    p = tmp_path / "model.ckpt"
    p.write_bytes(b"good model")
    with pytest.raises(RuntimeError), atomic_path(p) as tmp:
        tmp.write_bytes(b"half a mod")
        raise RuntimeError("killed mid-write")
    assert p.read_bytes() == b"good model"
    assert [x.name for x in tmp_path.iterdir()] == ["model.ckpt"]


def test_full_disk_is_an_output_error_and_keeps_the_old_file(tmp_path, monkeypatch):
    p = tmp_path / "t.md"
    p.write_text("old")

    def no_space(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", no_space)
    with pytest.raises(OutputError, match="no space left"):
        write_text(p, "new")
    assert p.read_text() == "old"
    assert [x.name for x in tmp_path.iterdir()] == ["t.md"]


def test_nan_is_refused_before_anything_is_written(tmp_path):
    p = tmp_path / "x.json"
    with pytest.raises(ValueError):
        write_json(p, {"e": float("nan")})
    assert not p.exists()


@pytest.mark.parametrize("case", ["directory", "missing_parent", "parent_is_file"])
def test_unwritable_outputs_are_named(tmp_path, case):
    target = {"directory": tmp_path, "missing_parent": tmp_path / "no" / "x.json",
              "parent_is_file": tmp_path / "f" / "x.json"}[case]
    (tmp_path / "f").write_text("")
    with pytest.raises(OutputError, match=str(target)):
        check_writable(target)


def test_lock_excludes_a_second_holder_and_dies_with_its_process(tmp_path):
    code = ("import sys,time; from joulepath.fileio import DirectoryLock\n"
            "with DirectoryLock(sys.argv[1]):\n    print('held', flush=True); time.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(OutputError, match=f"pid {proc.pid}"), DirectoryLock(tmp_path):
            pass
    finally:
        proc.kill()
        proc.wait()
    deadline = time.monotonic() + 5
    while True:  # the kernel drops a killed holder's flock: no stale lock
        try:
            with DirectoryLock(tmp_path):
                break
        except OutputError:
            assert time.monotonic() < deadline
            time.sleep(0.05)
