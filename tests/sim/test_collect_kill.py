"""`collect` killed with SIGKILL at random moments: no worker outlives it, no shard is half-written, a second run
is locked out while it runs, and resuming ends byte-identical to an uninterrupted run.

Real simulator, tiny terrain (6 m ramp at 6.25 cm), 12 samples in shards of 3, a 2 ms step, 2 worker processes.
Processes are found through /proc (Linux), not psutil. The fast test kills once; the slow one kills repeatedly.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from joulepath.cli import run
from joulepath.dataset import file_sha256, read_dataset, read_manifest
from joulepath.sim.collection import collect
from joulepath.terrain import io as terrain_io
from joulepath.terrain.heightmap import HeightMap

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")

N, SHARD, SEED, DT = 12, 3, 5, 0.002


@pytest.fixture(scope="module")
def terrain_file(tmp_path_factory) -> Path:
    res, n = 0.0625, 97
    x = np.arange(n) * res
    xx, yy = np.meshgrid(x, x)
    z = 0.15 * xx + 0.02 * np.sin(2.0 * xx) * np.cos(1.5 * yy)
    path = tmp_path_factory.mktemp("terrain") / "ramp.npz"
    terrain_io.write(HeightMap(z=z, resolution=res, origin=(0.0, 0.0)), path)
    return path


@pytest.fixture(scope="module")
def reference(terrain_file, tmp_path_factory) -> Path:
    """The uninterrupted run (one process: the bytes do not depend on the worker count)."""
    out = tmp_path_factory.mktemp("ref") / "ds"
    collect(terrain_file, out, N, SEED, workers=1, shard_size=SHARD, timestep=DT)
    return out


def shard_bytes(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((out / "shards").glob("*.parquet"))}


def children(pid: int) -> list[int]:
    """Pids of the live processes whose parent is ``pid`` (from /proc/*/stat)."""
    found = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            fields = stat[stat.rindex(")") + 2:].split()
            if int(fields[1]) == pid and fields[0] != "Z":
                found.append(int(d.name))
    return found


def alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2] != "Z"


def wait_until(cond, timeout: float, step: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(step)
    return cond()


def collect_cmd(terrain: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-c", "from joulepath.cli import main; main()", "collect", "--terrain", str(terrain),
            "--trajectories", str(N), "--seed", str(SEED), "--shard-size", str(SHARD), "--timestep", str(DT),
            "--workers", "2", "--out", str(out), *extra]


def kill_and_check(proc: subprocess.Popen, out: Path) -> float:
    """SIGKILL ``proc``; assert its children end within 5 s and what it left is whole. Returns how long the
    children took to end [s]."""
    kids = children(proc.pid)
    proc.send_signal(signal.SIGKILL)
    t0 = time.monotonic()
    proc.wait()
    assert wait_until(lambda: not any(alive(k) for k in kids), 5.0), f"workers outlived their parent: {kids}"
    gone = time.monotonic() - t0
    for p in (out / "shards").glob("shard-*.parquet") if (out / "shards").is_dir() else ():
        assert pq.read_table(p).num_rows == SHARD  # atomic: complete or absent
    if (out / "manifest.json").exists():
        read_manifest(out)  # whole JSON
    return gone


def workers_of(pid: int) -> list[int]:
    """The multiprocessing workers among ``pid``'s children (their command line runs ``spawn_main``)."""
    found = []
    for k in children(pid):
        try:
            if b"spawn_main" in Path(f"/proc/{k}/cmdline").read_bytes():
                found.append(k)
        except OSError:
            continue
    return found


def test_workers_end_with_their_killed_parent_mid_shard_and_a_second_run_is_locked_out(terrain_file, tmp_path,
                                                                                     capsys):
    """Shards of 12 samples keep each worker busy ~3 s per shard: killed mid-shard, they must still end at once
    (without `die_with_parent` they run on until the shard is done, then fail to send it)."""
    out = tmp_path / "killed"
    cmd = collect_cmd(terrain_file, out)
    cmd[cmd.index("--trajectories") + 1], cmd[cmd.index("--shard-size") + 1] = "24", "12"
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert wait_until(lambda: (out / "manifest.json").exists(), 60.0)
        # A second collect into the same directory while the first holds it: one line, exit 2.
        rc = run(["collect", "--out", str(out), "--resume"])
        err = capsys.readouterr().err
        assert rc == 2 and f"in use by another joulepath run (pid {proc.pid})" in err
        assert len(err.strip().splitlines()) == 1
        assert wait_until(lambda: list((out / "shards").glob("shard-*.parquet")), 120.0)
        time.sleep(float(np.random.default_rng(os.getpid()).uniform(0.0, 0.3)))  # a random moment, mid-shard
        kids = workers_of(proc.pid)
        assert proc.poll() is None and len(kids) == 2, "the run should still be going, on two workers"
        proc.send_signal(signal.SIGKILL)
        t0 = time.monotonic()
        proc.wait()
        assert wait_until(lambda: not any(alive(k) for k in kids), 1.0), "workers outlived their parent"
        assert time.monotonic() - t0 < 1.0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert [pq.read_table(p).num_rows for p in (out / "shards").glob("shard-*.parquet")] == [12]


def test_watchdog_ends_a_process_whose_parent_died_without_pdeathsig(tmp_path):
    """The fallback where prctl is unavailable: the parent-pid watchdog alone ends an orphan within its poll."""
    grandchild = ("import os, sys, time; from joulepath.sim.collection.executors import die_with_parent; "
                  "die_with_parent(os.getppid(), pdeathsig=False, poll_s=0.05); print('armed', flush=True); "
                  "time.sleep(60)")
    middle = ("import subprocess, sys, time; p = subprocess.Popen([sys.executable, '-c', sys.argv[1]], "
              "stdout=subprocess.PIPE); assert p.stdout.readline() == b'armed\\n'; print(p.pid, flush=True); "
              "time.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", middle, grandchild], stdout=subprocess.PIPE)
    try:
        pid = int(proc.stdout.readline())
        assert alive(pid)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        assert wait_until(lambda: not alive(pid), 1.0), "the orphan outlived its parent"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.slow
def test_kill_resume_fuzz_ends_byte_identical(reference, terrain_file, tmp_path):
    """Several runs killed at uniformly random moments, each resumed, until one finishes: same shard bytes."""
    rng = np.random.default_rng(20261215)
    first = tmp_path / "uninterrupted"
    t0 = time.monotonic()
    subprocess.run(collect_cmd(terrain_file, first), check=True, capture_output=True, timeout=300)
    full_s = time.monotonic() - t0
    assert shard_bytes(first) == shard_bytes(reference)
    kills, gone_s, trials = 0, [], 3
    for trial in range(trials):
        out = tmp_path / f"fuzz{trial}"
        for attempt in range(6):
            proc = subprocess.Popen(collect_cmd(terrain_file, out, *(["--resume"] if attempt else [])),
                                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            delay = float(rng.uniform(0.0, full_s))
            try:
                proc.wait(timeout=delay)
            except subprocess.TimeoutExpired:
                gone_s.append(kill_and_check(proc, out))
                kills += 1
                continue
            assert proc.returncode == 0, proc.stderr.read().decode()
            break
        else:
            assert collect(None, out, None, None, resume=True).shards_run >= 0
        assert shard_bytes(out) == shard_bytes(reference), f"trial {trial}"
        t = read_dataset(out, include_faults=True)
        assert t.column("sample_id").to_pylist() == list(range(N))
        m = read_manifest(out)
        assert m["complete"] and m["shards"] == {n: file_sha256(out / "shards" / n) for n in shard_bytes(out)}
    assert kills >= 1
    print(f"kill-resume fuzz: {kills} kills survived in {trials} trials, {trials * (N // SHARD)} shard files "
          f"compared; uninterrupted run {full_s:.1f} s; workers gone {max(gone_s):.2f} s after the kill at most")
