"""The on-disk edge-cost cache: served only for the pose it was computed for, shared across planners and
processes, robust to damaged files and unwritable directories, bounded, invalidated by its inputs."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from planning_support import ConstantModel, make_terrain, smooth_random_map

from joulepath.features.edges import EdgeBatch
from joulepath.fileio import DirectoryLock
from joulepath.models.base import EnergyPrediction
from joulepath.planning import NoSafetyCheck, Planner
from joulepath.planning import edge_cache as ec_mod
from joulepath.planning.edge_cache import EdgeCacheWarning, EdgeCostCache

HM = smooth_random_map(seed=5, size=10.0, amp=0.5)
TERRAIN = make_terrain(HM)
START, GOAL = np.array([1.5, 1.5, 0.5]), np.array([8.0, 7.5])


class PoseModel:
    """Net energy that depends on the exact start pose (so a cost served for another pose would show)."""

    name = "pose"

    def predict(self, edges: EdgeBatch) -> EnergyPrediction:
        p = edges.poses
        net = 14.0 + 6.0 * np.sin(3.0 * p[:, 0] + 2.0 * p[:, 1] + p[:, 2]) + 0.5 * edges.primitives
        return EnergyPrediction(net, np.zeros(len(edges)))


def _planner(cache, model=None, terrain=TERRAIN, **kw):
    return Planner(model or PoseModel(), terrain, safety=NoSafetyCheck(), edge_cache=cache, max_nodes=5000, **kw)


@pytest.fixture(scope="module")
def warm_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("cache")
    res = _planner(d).plan(START, GOAL)
    assert res.found and res.stats["disk_hits"] == 0
    return d, res


def test_second_planner_reads_the_cache_and_plans_exactly_as_a_cold_one(warm_dir):
    d, cold = warm_dir
    warm = _planner(d).plan(START, GOAL)
    assert warm.stats["disk_hits"] > 0 and warm.stats["edges_evaluated"] < cold.stats["edges_evaluated"]
    assert warm.primitives.tolist() == cold.primitives.tolist()
    assert warm.search_cost == cold.search_cost and warm.nodes_expanded == cold.nodes_expanded
    np.testing.assert_array_equal(warm.energy_consumed, cold.energy_consumed)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.integers(0, 10_000), st.sampled_from([0.0, 1e-9, 0.01, 0.06, -0.05]), st.sampled_from([0.0, 1e-7, 0.1]),
       st.booleans())
def test_a_cached_cost_is_never_served_for_another_pose(warm_dir, i, dxy, dyaw, along_y):
    d, _ = warm_dir
    cache = _planner(d)
    cache.validate(START, GOAL)
    disk = cache._disk
    keys = list(disk._entries)
    key = keys[i % len(keys)]
    pose = cache.grid.center(np.array([key]))[0]
    np.testing.assert_array_equal(disk._entries[key][0], pose)  # stored with the pose it was computed for
    asked = pose + (np.array([0.0, dxy, dyaw]) if along_y else np.array([dxy, 0.0, dyaw]))
    hit = disk.get(key, asked)
    if dxy == 0.0 and dyaw == 0.0:
        assert hit is not None
        fresh = PoseModel().predict(EdgeBatch(np.repeat(pose[None], 9, 0), np.arange(9), TERRAIN))
        valid = hit[2]
        np.testing.assert_array_equal(hit[0][valid], fresh.energy_consumed[valid])
    else:
        assert hit is None


def test_a_corrupted_cache_file_is_ignored_with_a_warning_and_rewritten(tmp_path):
    cold = _planner(tmp_path).plan(START, GOAL)
    (f,) = (tmp_path / f"edges-v{ec_mod.CACHE_VERSION}").glob("*.npz")
    f.write_bytes(f.read_bytes()[:200] + b"garbage")
    with pytest.warns(EdgeCacheWarning, match="unreadable"):
        res = _planner(tmp_path).plan(START, GOAL)
    assert res.stats["disk_hits"] == 0 and res.search_cost == cold.search_cost
    with warnings.catch_warnings():
        warnings.simplefilter("error", EdgeCacheWarning)  # rewritten whole: read back without a warning
        again = _planner(tmp_path).plan(START, GOAL)
    assert again.stats["disk_hits"] > 0 and again.search_cost == cold.search_cost


def test_a_foreign_version_file_is_ignored_with_a_warning(tmp_path):
    planner = _planner(tmp_path)
    planner.plan(START, GOAL)
    disk = planner._disk
    with np.load(disk.path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["header"] = np.frombuffer(json.dumps({"version": 999, "namespace": disk.namespace}).encode(), np.uint8)
    with open(disk.path, "wb") as fh:
        np.savez(fh, **arrays)
    with pytest.warns(EdgeCacheWarning, match="another version"):
        res = _planner(tmp_path).plan(START, GOAL)
    assert res.found and res.stats["disk_hits"] == 0


def test_an_unwritable_cache_directory_degrades_to_no_cache(tmp_path):
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("a file where the cache directory would go")
    cold = _planner(None).plan(START, GOAL)
    with pytest.warns(EdgeCacheWarning, match="cannot be written"):
        res = _planner(blocker / "cache").plan(START, GOAL)
    assert res.found and res.search_cost == cold.search_cost and res.primitives.tolist() == cold.primitives.tolist()


def test_a_cache_write_refused_by_the_file_system_degrades_to_no_cache(tmp_path, monkeypatch):
    """A read-only cache directory, injected at the write itself (root ignores chmod, so the test makes the
    atomic write raise what the file system would): the plan is the cold plan, with one warning."""
    from contextlib import contextmanager

    from joulepath.planning import edge_cache

    @contextmanager
    def read_only(path, *a, **k):
        raise PermissionError(13, "Permission denied", str(path))
        yield  # pragma: no cover

    monkeypatch.setattr(edge_cache, "atomic_path", read_only)
    cold = _planner(None).plan(START, GOAL)
    with pytest.warns(EdgeCacheWarning, match="cannot be written"):
        res = _planner(tmp_path / "ro").plan(START, GOAL)
    assert res.found and res.search_cost == cold.search_cost and res.primitives.tolist() == cold.primitives.tolist()
    assert not list((tmp_path / "ro").rglob("*.npz"))  # nothing half-written is left behind


def test_two_writers_merge_and_a_held_lock_only_defers_the_write(tmp_path, monkeypatch):
    ns = {"test": 1}
    a, b = EdgeCostCache(ns, tmp_path), EdgeCostCache(ns, tmp_path)  # both opened on an empty directory
    entry = (np.ones(9), np.zeros(9), np.ones(9, dtype=bool))
    for i in range(20):
        a.put((1, 2, i), np.array([0.125, 0.25, 0.0]), entry)
    b.put((4, 5, 6), np.array([0.5, 0.625, 0.1963]), entry)
    assert a.flush() and b.flush()  # b merges what a wrote meanwhile
    both = EdgeCostCache(ns, tmp_path)
    assert len(both) == 21 and both.get((1, 2, 3), np.array([0.125, 0.25, 0.0])) is not None
    monkeypatch.setattr(ec_mod, "LOCK_WAIT_S", 0.1)
    c = EdgeCostCache(ns, tmp_path)
    c.put((7, 8, 9), np.array([1.0, 1.0, 0.0]), entry)
    assert not c.flush()  # 1 new state in a file of 21: deferred (written at exit, or with the next batch)
    with DirectoryLock(c.directory):  # another process is writing
        assert not c.flush(force=True)
    assert c.flush(force=True) and len(EdgeCostCache(ns, tmp_path)) == 22


def test_the_cache_is_bounded(tmp_path, monkeypatch):
    monkeypatch.setattr(ec_mod, "MAX_STATES", 5)
    entry = (np.ones(9), np.zeros(9), np.ones(9, dtype=bool))
    c = EdgeCostCache({"n": 1}, tmp_path)
    for i in range(12):
        c.put((i, 0, 0), np.array([0.125 * i, 0.0, 0.0]), entry)
    c.flush()
    kept = EdgeCostCache({"n": 1}, tmp_path)
    assert len(kept) == 5 and kept.get((11, 0, 0), np.array([1.375, 0.0, 0.0])) is not None  # the newest stay
    monkeypatch.setattr(ec_mod, "MAX_BYTES", c.path.stat().st_size + 10)
    other = EdgeCostCache({"n": 2}, tmp_path)
    other.put((0, 0, 0), np.zeros(3), entry)
    other.flush()  # over the directory bound: the least recently written file goes
    assert not c.path.exists() and other.path.exists()
    assert ec_mod.clear(tmp_path) == 1 and not other.path.exists()


def test_another_model_or_terrain_never_shares_costs(tmp_path):
    ConstantPlanner = _planner(tmp_path, ConstantModel(10.0))
    ConstantPlanner.plan(START, GOAL)
    same = _planner(tmp_path, ConstantModel(10.0)).plan(START, GOAL)
    assert same.stats["disk_hits"] > 0
    retrained = _planner(tmp_path, ConstantModel(12.0)).plan(START, GOAL)  # same class, other "weights"
    assert retrained.stats["disk_hits"] == 0
    other_map = make_terrain(smooth_random_map(seed=6, size=10.0, amp=0.5))
    assert _planner(tmp_path, ConstantModel(10.0), terrain=other_map).plan(START, GOAL).stats["disk_hits"] == 0
    hybrid = _planner(tmp_path, ConstantModel(10.0), mode="hybrid").plan(START, GOAL)  # exact poses: not cached
    assert hybrid.stats["disk_hits"] == 0
    assert len(list((tmp_path / f"edges-v{ec_mod.CACHE_VERSION}").glob("*.npz"))) == 3


def test_cache_dir_honours_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv(ec_mod.CACHE_ENV, str(tmp_path / "c"))
    assert ec_mod.cache_dir() == tmp_path / "c"
    monkeypatch.delenv(ec_mod.CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    try:
        import platformdirs  # noqa: F401
    except ImportError:
        assert ec_mod.cache_dir() == tmp_path / "xdg" / "joulepath"


def test_deferred_entries_are_written_at_exit(tmp_path):
    entry = (np.ones(9), np.zeros(9), np.ones(9, dtype=bool))
    a = EdgeCostCache({"x": 1}, tmp_path)
    for i in range(40):
        a.put((i, 0, 0), np.array([0.125 * i, 0.0, 0.0]), entry)
    assert a.flush()  # the first write of a file happens at once
    a.put((99, 0, 0), np.array([12.375, 0.0, 0.0]), entry)
    assert not a.flush() and len(EdgeCostCache({"x": 1}, tmp_path)) == 40  # deferred
    ec_mod._flush_all()  # what the interpreter runs at exit
    assert len(EdgeCostCache({"x": 1}, tmp_path)) == 41
