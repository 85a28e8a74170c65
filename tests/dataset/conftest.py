"""Datasets written straight through `joulepath.dataset`, without the simulator.

`write_dataset` makes a complete dataset of ``n`` samples on a small tilted plane: start poses on a grid, a
closed-form "drive" (E_c = 10 J per metre of arc, E_r = 1 J, end pose on the nominal arc), every third sample
flagged "stall", and a manifest whose config has the keys `read_dataset` and `dataset_terrain` use.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from joulepath.dataset import file_sha256, plan_shards, shard_path, shard_table, write_manifest, write_shard
from joulepath.lattice import Lattice
from joulepath.terrain import io as terrain_io
from joulepath.terrain.heightmap import HeightMap

LATTICE = Lattice()
SEED = 11
SPEED = 0.2  # [m/s]


def plane(size: float = 4.0, res: float = 0.125) -> HeightMap:
    """A ``size`` m square rising 10 cm per metre along +x."""
    n = int(round(size / res)) + 1
    x = np.arange(n) * res
    return HeightMap(z=np.broadcast_to(0.1 * x, (n, n)).copy(), resolution=res, origin=(0.0, 0.0))


def samples(start: int, stop: int) -> dict[str, np.ndarray]:
    """Per-sample arrays of samples [start, stop): a deterministic function of the sample id."""
    ids = np.arange(start, stop, dtype=np.int64)
    poses = np.column_stack([1.0 + 0.01 * ids, 2.0 - 0.01 * ids, np.linspace(-np.pi, np.pi, 64)[ids % 64]])
    prims = ids % LATTICE.n
    status = np.where(ids % 3 == 0, "stall", "ok").astype(object)
    return {"ids": ids, "poses": poses, "primitives": prims, "status": status,
            "energy_consumed": np.full(ids.size, 10.0 * LATTICE.length), "energy_recovered": np.ones(ids.size),
            "end_poses": LATTICE.end_poses(poses, prims)}


def table_of(shard: int, start: int, stop: int, *, seed: int = SEED, terrain: str = "plane.npz"):
    s = samples(start, stop)
    return shard_table(shard, s["ids"], s["poses"], s["primitives"], s["energy_consumed"], s["energy_recovered"],
                       s["status"], s["end_poses"], terrain=terrain, seed=seed,
                       curvature=LATTICE.curvature(s["primitives"]), speed=SPEED)


def write_dataset(out: Path, n: int = 20, shard_size: int = 8) -> Path:
    """A complete dataset of ``n`` samples in ``out`` (see module docstring); returns ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    terrain = out / "plane.npz"
    terrain_io.write(plane(), terrain)
    for k, (a, b) in enumerate(plan_shards(n, shard_size)):
        write_shard(table_of(k, a, b), shard_path(out, k))
    config = {"terrain": terrain.name, "terrain_sha256": file_sha256(terrain), "resolution": None,
              "n_trajectories": n, "seed": SEED, "shard_size": shard_size}
    write_manifest(out, config, complete=True)
    return out


@pytest.fixture
def dataset(tmp_path) -> Path:
    """A complete 20-sample dataset in 3 shards (8, 8, 4), samples 0, 3, 6, … flagged "stall"."""
    return write_dataset(tmp_path / "ds")


@pytest.fixture
def make_table():
    """``make_table(shard, start, stop, *, seed=SEED, terrain="plane.npz")``: one shard's table of `samples`."""
    return table_of


@pytest.fixture
def make_dataset():
    """``make_dataset(out, n=20, shard_size=8)``: write a complete dataset into ``out``."""
    return write_dataset
