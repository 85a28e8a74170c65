"""Pure logic of dataset collection: pose sampling, driving one shard, re-validating a shard on resume.

The physics is not involved here; `collect_shard` takes the drive function as an argument, and these tests pass a
closed-form one (energy = 10 J per metre of arc, end pose = nominal arc end) so the bookkeeping can be checked
exactly. End-to-end tests with the real simulator are in test_collect.py; the file format's own tests (schema,
manifest, shard checks, `read_dataset`) are in tests/dataset/.
"""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pyarrow.parquet as pq
import pytest

from joulepath.dataset import SCHEMA, write_shard
from joulepath.errors import DatasetError
from joulepath.lattice import Lattice
from joulepath.rover import default_spec
from joulepath.sim.collection import CollectJob, PoseSampler, collect_shard, sample_starts, shard_is_valid
from joulepath.terrain.heightmap import HeightMap

SPEC = default_spec()
LATTICE = Lattice()


def flat_map(size: float = 8.0, res: float = 0.0625) -> HeightMap:
    n = int(round(size / res)) + 1
    return HeightMap(z=np.zeros((n, n)), resolution=res, origin=(-1.0, 2.0))


def sampler(run_in: float = 0.3) -> PoseSampler:
    return PoseSampler.for_rover(SPEC, LATTICE, run_in=run_in, margin=0.25)


def job(n: int = 40, shard_size: int = 16, seed: int = 7) -> CollectJob:
    return CollectJob(terrain="flat.npz", n_trajectories=n, seed=seed, shard_size=shard_size, timestep=None,
                      spec=SPEC, lattice=LATTICE, sampler=sampler(), chunk=5)


def arc_drive(poses: np.ndarray, primitives: np.ndarray) -> SimpleNamespace:
    """Closed-form stand-in for the physics: 10 J/m consumed, nothing recovered, ends on the nominal arc."""
    n = len(poses)
    return SimpleNamespace(
        energy_consumed=np.full(n, 10.0 * LATTICE.length),
        energy_recovered=np.zeros(n),
        status=np.array(["ok"] * n, dtype=object),
        end_poses=LATTICE.end_poses(poses, primitives),
    )


def test_sample_depends_only_on_seed_and_id():
    hm = flat_map()
    ids = np.arange(30)
    poses, prims = sample_starts(hm, sampler(), 3, ids)
    for subset in ([7], [29, 0, 13], list(range(10, 30))):
        p, k = sample_starts(hm, sampler(), 3, np.array(subset))
        assert np.array_equal(p, poses[subset]) and np.array_equal(k, prims[subset])
    other, _ = sample_starts(hm, sampler(), 4, ids)
    assert not np.any(np.all(other == poses, axis=1))


def test_sampled_footprints_stay_on_map_with_margin():
    hm = flat_map()
    s = sampler(run_in=0.5)
    poses, prims = sample_starts(hm, s, 0, np.arange(300))
    pts = s.footprint(poses, prims).reshape(-1, 2)
    xmin, ymin, xmax, ymax = hm.bounds
    assert pts[:, 0].min() >= xmin + 0.25 and pts[:, 0].max() <= xmax - 0.25
    assert pts[:, 1].min() >= ymin + 0.25 and pts[:, 1].max() <= ymax - 0.25
    # The footprint covers the run-in start's rear (run-in + wheelbase/2 + wheel radius behind the start pose)
    # and a full track on each side, so its extent along a straight primitive is that sum plus the arc.
    straight = np.array([[0.0, 0.0, 0.0]])
    fp = s.footprint(straight, np.array([4])).reshape(-1, 2)
    reach = SPEC.geometry.wheelbase / 2 + SPEC.geometry.wheel_radius
    assert fp[:, 0].min() == pytest.approx(-0.5 - reach)
    assert fp[:, 0].max() == pytest.approx(LATTICE.length + reach)
    assert fp[:, 1].max() == pytest.approx(SPEC.geometry.track)


def test_primitives_and_headings_are_uniform():
    hm = flat_map()
    poses, prims = sample_starts(hm, sampler(), 11, np.arange(1800))
    counts = np.bincount(prims, minlength=9)
    chi2 = ((counts - 200.0) ** 2 / 200.0).sum()
    assert chi2 < 26.1  # 99.9 % quantile of chi-square with 8 degrees of freedom
    quad = np.bincount(((poses[:, 2] + np.pi) // (np.pi / 2)).astype(int), minlength=4)
    assert ((quad - 450.0) ** 2 / 450.0).sum() < 16.3  # 99.9 % quantile, 3 degrees of freedom
    assert poses[:, 2].min() >= -np.pi and poses[:, 2].max() < np.pi


def test_no_data_cells_and_tiny_maps_are_avoided_or_reported():
    hm = flat_map()
    z = hm.z.copy()
    z[:, : z.shape[1] // 2] = np.nan  # left half has no data
    holey = HeightMap(z=z, resolution=hm.resolution, origin=hm.origin)
    s = sampler()
    poses, prims = sample_starts(holey, s, 1, np.arange(50))
    pts = s.footprint(poses, prims).reshape(-1, 2)
    x_edge = holey.origin[0] + (z.shape[1] // 2) * holey.resolution
    assert pts[:, 0].min() >= x_edge
    tiny = flat_map(size=2.0)
    with pytest.raises(DatasetError, match="too small"):
        sample_starts(tiny, s, 0, np.arange(3), max_tries=64)


def test_shard_table_schema_and_values():
    j = job()
    hm = flat_map()
    seen: list[int] = []
    table = collect_shard(j, hm, arc_drive, 2, on_samples=seen.append)
    assert table.schema.equals(SCHEMA)
    assert table.column("sample_id").to_pylist() == list(range(32, 40))
    assert seen == [5, 3]  # chunks of 5 within the 8-sample last shard
    prim = table.column("primitive").to_numpy()
    assert np.allclose(table.column("curvature").to_numpy(), LATTICE.curvatures[prim])
    assert np.allclose(table.column("speed").to_numpy(), SPEC.control.speed)
    poses = np.stack([table.column(c).to_numpy() for c in ("x", "y", "yaw")], axis=1)
    end = np.stack([table.column(c).to_numpy() for c in ("end_x", "end_y", "end_yaw")], axis=1)
    assert np.allclose(end, LATTICE.end_poses(poses, prim))
    assert set(table.column("shard").to_pylist()) == {2} and set(table.column("seed").to_pylist()) == {7}


def test_write_is_atomic_and_validation_catches_damage(tmp_path):
    j = job()
    hm = flat_map()
    path = j.shard_path(tmp_path, 1)
    assert path == tmp_path / "shards" / "shard-00001.parquet"
    table = collect_shard(j, hm, arc_drive, 1)
    write_shard(table, path)
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # no temporary file left behind
    assert pq.read_table(path).equals(table)
    assert shard_is_valid(j, hm, path, 1)
    assert not shard_is_valid(j, hm, path, 0)  # right file, wrong place
    assert not shard_is_valid(job(seed=8), hm, path, 1)  # another seed's shard
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # truncated, as by a crash without the atomic rename
    assert not shard_is_valid(j, hm, path, 1)
    path.write_bytes(data)
    assert shard_is_valid(j, hm, path, 1)


def test_validation_redraws_the_start_poses(tmp_path):
    """A shard whose ids, seed and terrain are right but whose poses the sampler would not draw is redone."""
    j = job()
    hm = flat_map()
    table = collect_shard(j, hm, arc_drive, 1)
    moved = table.set_column(table.schema.get_field_index("x"), SCHEMA.field("x"),
                             [table.column("x").to_numpy() + 1e-9])
    write_shard(moved, tmp_path / "moved.parquet")
    assert not shard_is_valid(j, hm, tmp_path / "moved.parquet", 1)
    prims = table.column("primitive").to_numpy()
    other = table.set_column(table.schema.get_field_index("primitive"), SCHEMA.field("primitive"),
                             [((prims + 1) % LATTICE.n).astype(np.int8)])
    write_shard(other, tmp_path / "other.parquet")
    assert not shard_is_valid(j, hm, tmp_path / "other.parquet", 1)
    write_shard(table, tmp_path / "good.parquet")
    assert shard_is_valid(j, hm, tmp_path / "good.parquet", 1)
    wider = replace(j, sampler=replace(j.sampler, margin=1.0))  # a smaller admissible set: other positions
    assert not shard_is_valid(wider, hm, tmp_path / "good.parquet", 1)


def test_shard_bytes_do_not_depend_on_chunking(tmp_path):
    hm = flat_map()
    a, b = job(), replace(job(), chunk=16)
    write_shard(collect_shard(a, hm, arc_drive, 0), tmp_path / "a.parquet")
    write_shard(collect_shard(b, hm, arc_drive, 0), tmp_path / "b.parquet")
    assert (tmp_path / "a.parquet").read_bytes() == (tmp_path / "b.parquet").read_bytes()


def test_outline_containment_equals_full_footprint_containment():
    hm = flat_map()
    s = sampler()
    rng = np.random.default_rng(0)
    poses = np.column_stack([rng.uniform(-1, 7, 3000), rng.uniform(2, 10, 3000), rng.uniform(-np.pi, np.pi, 3000)])
    prims = rng.integers(0, 9, 3000)
    full = s.footprint(poses, prims).reshape(3000, -1, 2)
    xmin, ymin, xmax, ymax = hm.bounds
    inside = ((full[..., 0] >= xmin + 0.25) & (full[..., 0] <= xmax - 0.25)
              & (full[..., 1] >= ymin + 0.25) & (full[..., 1] <= ymax - 0.25)).all(axis=1)
    assert 300 < inside.sum() < 2700  # both outcomes well represented
    assert np.array_equal(s.admissible(hm, poses, prims), inside)


def test_ray_backend_without_ray_is_a_clear_error(monkeypatch):
    import sys

    from joulepath.sim.collection.executors import import_ray

    monkeypatch.setitem(sys.modules, "ray", None)  # makes `import ray` fail as if it were not installed
    with pytest.raises(DatasetError, match=r"joulepath\[distributed\]"):
        import_ray()


class _Ref:
    """An object reference: hashable by identity, holding the task's result."""

    def __init__(self, value: object) -> None:
        self.value = value


class _FakeRay:
    """Enough of Ray's API for `run_ray`, in this process: actors are objects, a task runs when submitted, and
    `wait` hands back the most recent task first, so shards finish out of submission order."""

    def __init__(self) -> None:
        self.killed: list[object] = []
        self.submitted: list[int] = []

    def is_initialized(self) -> bool:
        return True

    def cluster_resources(self) -> dict[str, float]:
        return {"CPU": 2.0}

    def put(self, obj: object) -> object:
        return obj

    def remote(self, num_cpus: int = 1):
        fake = self

        def actor_class(cls):
            class Actor:
                def __init__(self, obj) -> None:
                    def run(shard: int) -> object:
                        fake.submitted.append(shard)
                        return _Ref(obj.run(shard))

                    self.run = SimpleNamespace(remote=run)

            return SimpleNamespace(remote=lambda *args: Actor(cls(*args)))

        return actor_class

    def wait(self, refs: list, num_returns: int = 1) -> tuple[tuple, list]:
        return (refs[-1],), refs[:-1]

    def get(self, ref: _Ref) -> object:
        return ref.value

    def kill(self, actor: object) -> None:
        self.killed.append(actor)


def test_ray_executor_runs_every_shard_once_with_the_inline_results(monkeypatch):
    import sys

    from joulepath.sim.collection import executors

    fake = _FakeRay()
    monkeypatch.setitem(sys.modules, "ray", fake)
    monkeypatch.setattr(executors, "_simulator", lambda hm, job, nthread: SimpleNamespace(drive=arc_drive,
                                                                                         close=lambda: None))
    j, hm = job(n=70, shard_size=16), flat_map()  # shards of 16, 16, 16, 16 and 6 samples
    driven: list[int] = []
    results = list(executors.run_shards(j, hm, range(5), driven.append, backend="ray", workers=None))
    order = [k for k, _ in results]
    assert sorted(order) == [0, 1, 2, 3, 4] and order != [0, 1, 2, 3, 4]  # each once, as they finish
    assert sorted(fake.submitted) == [0, 1, 2, 3, 4]
    assert len(fake.killed) == 2  # one actor per cluster CPU, all stopped at the end
    assert sorted(driven) == [6, 16, 16, 16, 16]  # progress per finished shard
    for k, table in results:
        assert table.equals(collect_shard(j, hm, arc_drive, k))
    inline = list(executors.run_shards(j, hm, [3, 1], driven.append, backend="local", workers=1))
    assert [k for k, _ in inline] == [3, 1] and inline[0][1].equals(dict(results)[3])
    assert list(executors.run_shards(j, hm, [], driven.append, backend="local", workers=4)) == []
    with pytest.raises(DatasetError, match="--backend must be 'local' or 'ray', got 'slurm'"):
        executors.run_shards(j, hm, [0], driven.append, backend="slurm")
