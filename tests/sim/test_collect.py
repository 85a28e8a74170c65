"""End-to-end dataset collection with the real simulator on a small map (8 m at 6.25 cm, 2 ms step).

The reference collection (12 samples in 3 shards, one process) is made once per module; the other tests
recollect under different conditions (2 workers, damaged shards, a killed process, Ray) and compare bytes.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from joulepath.dataset import SCHEMA, dataset_terrain, read_dataset, read_manifest
from joulepath.errors import DatasetError
from joulepath.lattice import Lattice
from joulepath.sim.collection import collect
from joulepath.terrain import io as terrain_io
from joulepath.terrain.heightmap import HeightMap

N, SHARD, SEED, DT = 12, 4, 5, 0.002
SLOPE = 0.15  # rise per metre along +x of the test ramp (8.5°)


def ramp_map() -> HeightMap:
    """8 m × 8 m plane rising along +x with gentle 2 cm bumps."""
    res = 0.0625
    n = 129
    x = np.arange(n) * res
    xx, yy = np.meshgrid(x, x)
    z = SLOPE * xx + 0.02 * np.sin(2.0 * xx) * np.cos(1.5 * yy)
    return HeightMap(z=z, resolution=res, origin=(0.0, 0.0))


@pytest.fixture(scope="module")
def terrain_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("terrain") / "ramp.npz"
    terrain_io.write(ramp_map(), path)
    return path


@pytest.fixture(scope="module")
def reference(terrain_file, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "ds"
    collect(terrain_file, out, N, SEED, workers=1, shard_size=SHARD, timestep=DT)
    return out


def shard_bytes(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((out / "shards").glob("*.parquet"))}


def test_dataset_holds_the_samples_and_physics(reference, terrain_file):
    table = read_dataset(reference, include_faults=True)
    assert table.schema.equals(SCHEMA)
    assert table.column("sample_id").to_pylist() == list(range(N))
    assert set(table.column("terrain").to_pylist()) == {"ramp.npz"}
    assert (reference / "ramp.npz").read_bytes() == terrain_file.read_bytes()
    m = read_manifest(reference)
    assert m["complete"] and m["config"]["n_trajectories"] == N and m["config"]["seed"] == SEED
    assert sum(m["status_counts"].values()) == N
    assert m["heightmap"]["shape"] == [129, 129] and m["heightmap"]["resolution"] == 0.0625

    ok = read_dataset(reference)
    status = np.array(table.column("status").to_pylist())
    assert ok.num_rows == int((status == "ok").sum()) >= N - 2
    e_c = ok.column("energy_consumed").to_numpy()
    e_r = ok.column("energy_recovered").to_numpy()
    assert (e_c >= 0).all() and (e_r >= 0).all()
    # Achieved end poses near the nominal arc ends (the simulator's off_path tolerance is 0.25 m).
    poses = np.stack([ok.column(c).to_numpy() for c in ("x", "y", "yaw")], axis=1)
    prims = ok.column("primitive").to_numpy()
    nominal = Lattice().end_poses(poses, prims)
    end = np.stack([ok.column(c).to_numpy() for c in ("end_x", "end_y")], axis=1)
    assert np.linalg.norm(end - nominal[:, :2], axis=1).max() < 0.25
    # Climbing costs energy, descending recovers some: net energy grows with the nominal climb of the arc.
    climb = SLOPE * (nominal[:, 0] - poses[:, 0])
    net = e_c - e_r
    assert np.corrcoef(climb, net)[0, 1] > 0.9
    assert net[climb > 0.1].min() > net[climb < -0.1].max()


def test_same_bytes_with_two_worker_processes(reference, terrain_file, tmp_path):
    out = tmp_path / "w2"
    calls: list[tuple[int, int]] = []
    summary = collect(terrain_file, out, N, SEED, workers=2, shard_size=SHARD, timestep=DT,
                      progress=lambda done, total: calls.append((done, total)))
    assert summary.shards_run == 3 and summary.shards_kept == 0
    done = [d for d, _ in calls]
    assert done[0] == 0 and done[-1] == N and done == sorted(done) and {t for _, t in calls} == {N}
    assert shard_bytes(out) == shard_bytes(reference)


def test_resume_redoes_missing_and_corrupt_shards_only(reference, terrain_file, tmp_path):
    out = tmp_path / "damaged"
    shutil.copytree(reference, out)
    (out / "shards" / "shard-00001.parquet").unlink()
    data = (out / "shards" / "shard-00002.parquet").read_bytes()
    (out / "shards" / "shard-00002.parquet").write_bytes(data[: len(data) // 3])
    (out / "shards" / ".shard-00001.parquet.999.tmp").write_bytes(b"partial")
    with pytest.raises(DatasetError, match="incomplete"):
        read_dataset(out)
    summary = collect(None, out, None, None, resume=True)  # everything else from the manifest
    assert (summary.shards_run, summary.shards_kept) == (2, 1)
    assert shard_bytes(out) == shard_bytes(reference)
    assert not list((out / "shards").glob(".*.tmp"))
    again = collect(terrain_file, out, N, SEED, resume=True, shard_size=SHARD, timestep=DT)
    assert again.shards_run == 0 and again.status_counts == summary.status_counts
    grown = collect(None, out, N + 2, None, resume=True)  # a larger N extends the same collection
    assert (grown.shards_run, grown.shards_kept) == (1, 3)
    t = read_dataset(out, include_faults=True)
    assert t.column("sample_id").to_pylist() == list(range(N + 2))
    assert t.slice(0, N).equals(read_dataset(reference, include_faults=True))
    with pytest.raises(DatasetError, match="n_trajectories"):
        collect(None, out, N, None, resume=True)  # shrinking is refused


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-c", "from joulepath.cli import main; main()", *args]


def test_killed_run_resumes_to_the_uninterrupted_dataset(reference, terrain_file, tmp_path):
    killed = tmp_path / "killed"
    args = ["collect", "--terrain", str(terrain_file), "--trajectories", str(N), "--seed", str(SEED),
            "--shard-size", str(SHARD), "--timestep", str(DT), "--out", str(killed)]
    proc = subprocess.Popen(_cli(*args), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not list((killed / "shards").glob("shard-*.parquet")):
        time.sleep(0.01)
    time.sleep(float(np.random.default_rng(proc.pid).uniform(0.0, 0.3)))  # a random moment after the first shard
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    written = list((killed / "shards").glob("shard-*.parquet"))
    assert 1 <= len(written) < N // SHARD, "the run should be killed part-way"
    assert all(pq.read_table(p).num_rows == SHARD for p in written)  # atomic: no partial shard file
    summary = collect(None, killed, None, None, resume=True)
    assert summary.shards_kept == len(written) and summary.shards_kept + summary.shards_run == N // SHARD
    assert shard_bytes(killed) == shard_bytes(reference)  # the uninterrupted run
    t = read_dataset(killed, include_faults=True)
    assert len(set(t.column("sample_id").to_pylist())) == N == t.num_rows


def test_samples_do_not_depend_on_shard_size(reference, terrain_file, tmp_path):
    out = tmp_path / "one-shard"
    collect(terrain_file, out, 6, SEED, shard_size=256, timestep=DT)
    a = read_dataset(out, include_faults=True).drop_columns(["shard"])
    b = read_dataset(reference, include_faults=True).slice(0, 6).drop_columns(["shard"])
    assert a.equals(b)


def test_non_empty_directory_is_refused_without_resume(reference, terrain_file):
    base = ["collect", "--terrain", str(terrain_file), "--out", str(reference), "--shard-size", str(SHARD),
            "--timestep", str(DT), "--trajectories", str(N)]
    other = subprocess.run(_cli(*base, "--seed", str(SEED + 1)), capture_output=True, text=True, timeout=60)
    assert other.returncode == 2 and "different collection" in other.stderr and "seed" in other.stderr
    with pytest.raises(DatasetError, match="pass --resume"):
        collect(terrain_file, reference, N, SEED, shard_size=SHARD, timestep=DT)
    with pytest.raises(DatasetError, match="different collection.*timestep"):
        collect(terrain_file, reference, N, SEED, shard_size=SHARD, timestep=0.001, resume=True)


def test_cli_reports_progress_and_status_table(terrain_file, tmp_path):
    from typer.testing import CliRunner

    from joulepath.cli import _register, app

    _register()
    out = tmp_path / "cli"
    res = CliRunner().invoke(app, ["collect", "-t", str(terrain_file), "-n", "3", "-s", str(SEED), "-o", str(out),
                                   "--timestep", str(DT)], terminal_width=160)
    assert res.exit_code == 0, res.output
    ok = read_dataset(out).num_rows
    assert "samples/s" in res.output
    assert any(line.split("│")[1:3] and line.split("│")[1].strip() == "ok" and line.split("│")[2].strip() == str(ok)
               for line in res.output.splitlines() if "│" in line)


def test_dataset_terrain_rebuilds_the_collection_terrain(reference):
    t1 = dataset_terrain(reference)
    t2 = dataset_terrain(reference)
    hm = ramp_map()
    assert np.allclose(t1.heightmap.z, hm.z) and t1.heightmap.resolution == hm.resolution
    assert np.array_equal(t1.cloud.points, t2.cloud.points)  # sampled with the manifest's seed
    area = (hm.bounds[2] - hm.bounds[0]) * (hm.bounds[3] - hm.bounds[1])
    assert abs(len(t1.cloud) / area - 256.0) / 256.0 < 0.1
    dense = dataset_terrain(reference, density=64.0)
    assert abs(len(dense.cloud) / area - 64.0) / 64.0 < 0.1


@pytest.mark.ray
def test_ray_backend_gives_the_same_bytes(reference, terrain_file, tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is an optional extra (pip install 'joulepath[distributed]')")
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        out = tmp_path / "ray"
        summary = collect(terrain_file, out, N, SEED, backend="ray", workers=2, shard_size=SHARD, timestep=DT)
        assert summary.shards_run == 3
        assert shard_bytes(out) == shard_bytes(reference)
    finally:
        ray.shutdown()
