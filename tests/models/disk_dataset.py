"""A real dataset directory on disk for `joulepath train` run as a subprocess (no simulator, no monkeypatching).

`write_plane_dataset` writes ``n`` samples on a 6 m plane rising 10 cm per metre along +x, in the collect format:
start poses spread over the plane's middle, every primitive, energies from the climb of the nominal arc
(E_c = max(m·g·Δz, 0) + 7 J rolling, E_r = 0.3·max(−m·g·Δz, 0), m·g = 245 N) and a manifest with the keys
`read_dataset` and `dataset_terrain` use. Helpers only; importing this file runs nothing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from joulepath.dataset import file_sha256, plan_shards, shard_path, shard_table, write_manifest, write_shard
from joulepath.lattice import Lattice
from joulepath.rover import default_spec
from joulepath.terrain import io as terrain_io
from joulepath.terrain.heightmap import HeightMap

SLOPE = 0.1
MG = 245.0  # [N]


def write_plane_dataset(out: Path, n: int = 160, shard_size: int = 64, seed: int = 3) -> Path:
    """A complete ``n``-sample dataset in ``out`` (see module docstring); returns ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    res = 0.0625
    m = int(round(6.0 / res)) + 1
    x = np.arange(m) * res
    terrain = out / "plane.npz"
    terrain_io.write(HeightMap(z=np.broadcast_to(SLOPE * x, (m, m)).copy(), resolution=res, origin=(0.0, 0.0)),
                     terrain)
    lat = Lattice()
    rng = np.random.default_rng(seed)
    poses = np.column_stack([rng.uniform(2.2, 3.8, n), rng.uniform(2.2, 3.8, n), rng.uniform(-np.pi, np.pi, n)])
    prims = np.arange(n) % lat.n
    end = lat.end_poses(poses, prims)
    dz = SLOPE * (end[:, 0] - poses[:, 0])
    ec, er = np.maximum(MG * dz, 0.0) + 7.0, 0.3 * np.maximum(-MG * dz, 0.0)
    for k, (a, b) in enumerate(plan_shards(n, shard_size)):
        t = shard_table(k, np.arange(a, b), poses[a:b], prims[a:b], ec[a:b], er[a:b], ["ok"] * (b - a), end[a:b],
                        terrain=terrain.name, seed=seed, curvature=lat.curvature(prims[a:b]), speed=0.2)
        write_shard(t, shard_path(out, k))
    config = {"terrain": terrain.name, "terrain_sha256": file_sha256(terrain), "resolution": None,
              "n_trajectories": n, "seed": seed, "shard_size": shard_size, "spec_hash": default_spec().hash}
    write_manifest(out, config, complete=True)
    return out
