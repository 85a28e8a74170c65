"""Dataset collection: draw start poses and primitives over a terrain, drive them, write Parquet shards.

``sampling`` draws each sample's start pose and primitive from ``(seed, sample id)`` alone; ``job`` holds the
settings that fix the samples and drives one shard; ``executors`` run shards in this process, in local worker
processes or on Ray; ``collector.collect`` ties them together and writes the files with `joulepath.dataset`.
Same seed, same shard bytes, whatever the worker count or backend.
"""

from joulepath.sim.collection.collector import CollectSummary, ProgressFn, collect, manifest_info, resume_plan
from joulepath.sim.collection.executors import BACKENDS, die_with_parent, run_shards
from joulepath.sim.collection.job import (
    SHORT,
    CollectJob,
    DriveFn,
    check_shard,
    collect_shard,
    job_config,
    shard_is_valid,
)
from joulepath.sim.collection.sampling import PoseSampler, default_run_in, sample_starts

__all__ = [
    "BACKENDS",
    "SHORT",
    "CollectJob",
    "CollectSummary",
    "DriveFn",
    "PoseSampler",
    "ProgressFn",
    "check_shard",
    "collect",
    "collect_shard",
    "default_run_in",
    "die_with_parent",
    "job_config",
    "manifest_info",
    "resume_plan",
    "run_shards",
    "sample_starts",
    "shard_is_valid",
]
