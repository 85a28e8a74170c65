"""Collection of consecutive primitive pairs (`collect(..., pairs=True)`, `joulepath collect --pairs`).

A pair sample drives a previous primitive into its metered one in one closed-loop drive (`drive_pairs`); the
tests check the draw (previous arc on the map, the seed fixes everything), the determinism across worker counts,
and physical facts of the stored energies on the ramp of `test_collect` (2 ms step, small counts).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from joulepath.dataset import SCHEMA, SETTLED, read_dataset, read_manifest
from joulepath.errors import DatasetError
from joulepath.lattice import Lattice
from joulepath.rover import default_spec
from joulepath.sim.collection import PoseSampler, collect, default_run_in, sample_starts
from joulepath.sim.collection.sampling import sample_pairs
from joulepath.terrain import io as terrain_io
from joulepath.terrain.heightmap import HeightMap

N, SHARD, SEED, DT = 2, 1, 9, 0.002


def ramp_map() -> HeightMap:
    """8 m × 8 m plane rising 0.15 m per metre along +x with gentle 2 cm bumps (as in test_collect)."""
    x = np.arange(129) * 0.0625
    xx, yy = np.meshgrid(x, x)
    return HeightMap(z=0.15 * xx + 0.02 * np.sin(2.0 * xx) * np.cos(1.5 * yy), resolution=0.0625, origin=(0.0, 0.0))


@pytest.fixture(scope="module")
def terrain_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("terrain") / "ramp.npz"
    terrain_io.write(ramp_map(), path)
    return path


@pytest.fixture(scope="module")
def pairs_ref(terrain_file, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("pairs") / "ds"
    collect(terrain_file, out, N, SEED, workers=1, shard_size=SHARD, timestep=DT, pairs=True)
    return out


def shard_bytes(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((out / "shards").glob("*.parquet"))}


def test_pair_draw_is_seeded_and_keeps_the_previous_arc_on_the_map():
    hm = ramp_map()
    spec, lat = default_spec(), Lattice()
    sampler = PoseSampler.for_rover(spec, lat, default_run_in(spec))
    ids = np.arange(40)
    poses, prims, prev = sample_pairs(hm, sampler, 3, ids)
    again = sample_pairs(hm, sampler, 3, ids[::-1])
    assert np.array_equal(again[0], poses[::-1]) and np.array_equal(again[2], prev[::-1])
    assert prev.min() >= 0 and prev.max() < lat.n and len(set(prev.tolist())) > 4
    back = lat.sample(poses, prev, np.array([-lat.length]))[:, 0, :]
    # the previous arc ends exactly at the metered edge's start pose
    assert np.allclose(lat.end_poses(back, prev)[:, :2], poses[:, :2], atol=1e-9)
    assert sampler.admissible(hm, back, prev).all() and sampler.admissible(hm, poses, prims).all()
    # the per-edge draw is unchanged by the pair option (same seed, same samples as before)
    _, k1 = sample_starts(hm, sampler, 3, ids)
    assert np.array_equal(k1, prims)  # the primitive is drawn first in both


def test_pair_dataset_columns_and_physics(pairs_ref):
    t = read_dataset(pairs_ref, include_faults=True)
    assert t.schema.equals(SCHEMA)
    m = read_manifest(pairs_ref)
    assert m["version"] == 2 and m["config"]["pairs"] is True
    prev = t.column("prev_primitive").to_numpy()
    assert (prev != SETTLED).all()
    lat = Lattice()
    assert np.allclose(t.column("prev_curvature").to_numpy(), lat.curvature(prev))
    ok = read_dataset(pairs_ref)
    assert ok.num_rows >= 1
    settled = ok.column("settled_energy").to_numpy()
    net = ok.column("energy_consumed").to_numpy() - ok.column("energy_recovered").to_numpy()
    # same edge, same ground: driven on from another curvature it costs about what it costs from rest
    # (a curvature change adds joules, it does not change the climb of the ramp: ≥ 8 J per edge here)
    assert np.all(np.abs(net - settled) < 0.5 * np.abs(settled) + 25.0)
    assert np.all(np.isfinite(ok.column("steering_energy").to_numpy()))
    assert np.all(np.isfinite(ok.column("prev_energy").to_numpy()))


@pytest.mark.slow  # two spawned processes: ≈ 20 s on the shared machine
def test_pairs_same_bytes_with_two_workers(pairs_ref, terrain_file, tmp_path):
    out = tmp_path / "w2"
    collect(terrain_file, out, N, SEED, workers=2, shard_size=SHARD, timestep=DT, pairs=True)
    assert shard_bytes(out) == shard_bytes(pairs_ref)


def test_resume_keeps_the_pair_setting_and_refuses_a_mismatch(pairs_ref, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(pairs_ref, out)
    (out / "shards" / "shard-00001.parquet").unlink()
    summary = collect(None, out, None, None, resume=True)  # --pairs comes from the manifest
    assert summary.shards_run == 1 and shard_bytes(out) == shard_bytes(pairs_ref)
    # a manifest of a per-edge collection (no "pairs" key) is not resumed as a pair collection
    mixed = tmp_path / "mixed"
    shutil.copytree(pairs_ref, mixed)
    m = json.loads((mixed / "manifest.json").read_text())
    del m["config"]["pairs"]
    (mixed / "manifest.json").write_text(json.dumps(m))
    before = shard_bytes(mixed)
    with pytest.raises(DatasetError, match="pairs"):
        collect(None, mixed, None, None, resume=True, pairs=True)
    assert shard_bytes(mixed) == before


def test_resume_of_a_version_1_dataset_is_refused_untouched(pairs_ref, tmp_path):
    old = tmp_path / "v1"
    shutil.copytree(pairs_ref, old)
    m = json.loads((old / "manifest.json").read_text())
    m["version"] = 1
    (old / "manifest.json").write_text(json.dumps(m))
    before = shard_bytes(old)
    with pytest.raises(DatasetError, match="format version 1"):
        collect(None, old, None, None, resume=True)
    assert shard_bytes(old) == before
