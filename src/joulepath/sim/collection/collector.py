"""`collect`: one terrain, N seeded samples, driven in the simulator and written as a resumable Parquet dataset.

Orchestration only: options and the manifest are checked here, start poses come from `sampling`, shards are
driven by an executor (`executors`), and the files are written with `joulepath.dataset`.

Nothing lost: shards and manifest are written atomically (`joulepath.fileio`: temporary file, fsync, rename), so
a file under ``shards/`` is either complete or absent, and the manifest records each shard's SHA-256 as it
completes. The dataset directory is locked (`joulepath.fileio.DirectoryLock`) for the whole collection.
Nothing silently wrong: ``resume=True`` first checks, reading only, that every shard present is the manifest's
(`resume_plan`); it keeps those, redoes absent and unreadable ones, and refuses — one line, nothing touched — to
overwrite a shard that disagrees with the manifest.
"""

from __future__ import annotations

import fcntl
import glob
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pyarrow as pa

from joulepath.dataset import (
    DEFAULT_SHARD_SIZE,
    FORMAT_VERSION,
    MANIFEST,
    SHARD_DIR,
    config_diff,
    config_fingerprint,
    file_sha256,
    plan_shards,
    read_manifest,
    read_shard_bytes,
    require_config,
    status_counts,
    with_fingerprint,
    write_manifest,
    write_shard,
)
from joulepath.errors import DatasetError, TerrainFileError
from joulepath.fileio import DirectoryLock, OutputError, atomic_path
from joulepath.lattice import Lattice
from joulepath.rover import RoverSpec, default_spec
from joulepath.sim.collection.executors import check_backend, run_shards
from joulepath.sim.collection.job import SHORT, CollectJob, check_shard, job_config
from joulepath.sim.collection.sampling import PoseSampler, default_run_in
from joulepath.terrain import load_terrain
from joulepath.terrain.heightmap import HeightMap

ProgressFn = Callable[[int, int], None]
"""``progress(samples_done, samples_total)``; called from the collecting process only."""


@dataclass
class CollectSummary:
    """What `collect` did.

    Attributes
    ----------
    out : Path
    n_trajectories, n_shards : int
    shards_run, shards_kept : int
        Shards simulated by this call / found complete and kept (resume).
    status_counts : dict[str, int]
        Samples per status over the whole dataset.
    elapsed_s : float
        Wall time of this call [s].
    """

    out: Path
    n_trajectories: int
    n_shards: int
    shards_run: int
    shards_kept: int
    status_counts: dict[str, int] = field(default_factory=dict)
    elapsed_s: float = 0.0
    samples_run: int = 0

    @property
    def samples_per_s(self) -> float:
        return self.samples_run / self.elapsed_s if self.elapsed_s > 0 else float("nan")


def collect(
    terrain: str | os.PathLike | None,
    out: str | os.PathLike,
    n_trajectories: int | None,
    seed: int | None,
    *,
    workers: int | None = 1,
    backend: str = "local",
    resume: bool = False,
    shard_size: int | None = None,
    timestep: float | None = None,
    resolution: float | None = None,
    spec: RoverSpec | None = None,
    lattice: Lattice | None = None,
    margin: float = 0.25,
    progress: ProgressFn | None = None,
    ray_address: str | None = None,
    pairs: bool = False,
) -> CollectSummary:
    """Collect a dataset of simulated primitives on one terrain into directory ``out``.

    Parameters
    ----------
    terrain : path or None
        Any file `joulepath.terrain.load_terrain` reads; clouds are rasterised at ``resolution``. With
        ``resume`` it may be None (the copy in ``out`` is used).
    out : path
        Dataset directory (created). Must be empty or absent unless ``resume``.
    n_trajectories, seed : int or None
        Samples to collect and the seed they are drawn from; None with ``resume`` takes the manifest's.
    workers : int or None
        Simulator processes (local) or actors (ray; None = all cluster CPUs). 1 runs in this process with a
        multi-threaded simulator; more run one single-threaded simulator per process.
    backend : "local" or "ray"
    resume : bool
        Keep the valid shards already in ``out`` and simulate the rest; the settings must match the manifest,
        except that a larger ``n_trajectories`` grows the collection (its first samples are the old ones).
    shard_size : int or None
        Samples per shard file (None: 256, or the manifest's with ``resume``).
    timestep : float or None
        Physics step [s] (None: the rover spec's).
    resolution : float or None
        Rasterisation cell [m] for point-cloud terrains (None: `load_terrain`'s default).
    spec, lattice : optional
        Rover and primitives (defaults: `default_spec()`, `Lattice()`).
    margin : float
        Clearance [m] between the checked footprint and the map edge.
    progress : callable, optional
        ``progress(samples_done, samples_total)`` after each driven chunk.
    ray_address : str or None
        Cluster to join with ``backend="ray"`` (None: ``RAY_ADDRESS`` or a local instance).
    pairs : bool
        Collect consecutive primitive pairs (`joulepath.sim.transition.drive_pairs`): each sample drives a random
        previous primitive into its metered one in one closed-loop drive (docs/dataset.md, "Transitions").
        With ``resume`` it must match the manifest.

    Returns
    -------
    CollectSummary

    Raises
    ------
    DatasetError
        Bad options, a non-empty ``out`` without ``resume``, or a manifest that does not match.
    TerrainFileError
        From reading the terrain file.
    """
    t0 = time.perf_counter()
    out = Path(out)
    check_backend(backend)
    if workers is not None and workers < 1:
        raise DatasetError(f"--workers must be at least 1, got {workers}")
    if timestep is not None and not (0 < timestep <= 0.01):
        raise DatasetError(f"--timestep must be in (0, 0.01] s, got {timestep}")
    if out.exists() and not out.is_dir():
        raise DatasetError(f"--out {out} exists and is not a directory")
    _probe_lock(out)

    old = read_manifest(out) if (out / MANIFEST).exists() else None
    if resume and old is not None and old.get("version") != FORMAT_VERSION:
        raise DatasetError(f"{out} was collected by dataset format version {old.get('version')}; this joulepath "
                           f"writes version {FORMAT_VERSION}: resume it with the joulepath that started it, or "
                           "collect into a new directory")
    if resume and old is not None:
        oc = require_config(old, RESUME_KEYS, out)
        terrain = terrain if terrain is not None else out / oc["terrain"]
        n_trajectories = n_trajectories if n_trajectories is not None else oc["n_trajectories"]
        seed = seed if seed is not None else oc["seed"]
        timestep = timestep if timestep is not None else oc["timestep"]
        resolution = resolution if resolution is not None else oc["resolution"]
        shard_size = shard_size if shard_size is not None else oc["shard_size"]
        pairs = pairs or bool(oc.get("pairs", False))
    shard_size = DEFAULT_SHARD_SIZE if shard_size is None else shard_size
    if terrain is None or n_trajectories is None or seed is None:
        raise DatasetError("--terrain, --trajectories and --seed are required unless --resume finds a manifest")
    plan_shards(int(n_trajectories), int(shard_size))  # validates the counts
    terrain = Path(terrain)

    try:
        hm = load_terrain(terrain, resolution=resolution).heightmap
    except ValueError as exc:  # e.g. a resolution that leaves fewer than 2×2 cells
        raise TerrainFileError(f"{terrain}: {exc}") from None
    spec = spec or default_spec()
    lattice = lattice or Lattice()
    timestep = float(spec.control.timestep if timestep is None else timestep)  # the manifest records the value
    job = CollectJob(
        terrain=terrain.name,
        n_trajectories=int(n_trajectories),
        seed=int(seed),
        shard_size=int(shard_size),
        timestep=timestep,
        spec=spec,
        lattice=lattice,
        sampler=PoseSampler.for_rover(spec, lattice, default_run_in(spec), margin),
        pairs=bool(pairs),
    )
    config = job_config(job, file_sha256(terrain), resolution)
    fingerprint = config_fingerprint(config)
    _check_out(out, old, config, resume)
    # Everything above only reads; so does the resume plan, which refuses to overwrite a shard it cannot vouch for.
    kept = resume_plan(job, hm, out, old, fingerprint) if (resume and old is not None) else {}

    with DirectoryLock(out):
        if (read_manifest(out) if (out / MANIFEST).exists() else None) != old:
            raise DatasetError(f"{out / MANIFEST} changed while this run checked it (another run?); run it again")
        for stale in _temporaries(out, job.terrain):  # left by a killed run
            stale.unlink()
        # The manifest comes first: a run killed after it is resumable, one killed before left nothing but the lock.
        info = manifest_info(hm)
        recorded = {job.shard_path(out, k).name: h for k, h in sorted(kept.items())}
        write_manifest(out, config, complete=False, shards=recorded, **info)
        (out / SHARD_DIR).mkdir(exist_ok=True)
        copy = out / job.terrain
        if not (copy.exists() and copy.resolve() == terrain.resolve()):
            if not copy.exists() or file_sha256(copy) != config["terrain_sha256"]:
                with atomic_path(copy) as tmp:
                    shutil.copyfile(terrain, tmp)

        shards = list(range(job.n_shards))
        todo = [k for k in shards if k not in kept]
        done = sum(job.shard_range(k)[1] - job.shard_range(k)[0] for k in kept)
        total = job.n_trajectories
        if progress is not None:
            progress(done, total)

        state = {"done": done}

        def on_samples(n: int) -> None:
            state["done"] += n
            if progress is not None:
                progress(state["done"], total)

        for k, table in run_shards(job, hm, todo, on_samples, backend=backend, workers=workers,
                                   ray_address=ray_address):
            path = job.shard_path(out, k)
            write_shard(with_fingerprint(table, fingerprint), path)
            recorded[path.name] = file_sha256(path)
            write_manifest(out, config, complete=False, shards=dict(sorted(recorded.items())), **info)

        counts = status_counts(job.shard_path(out, k) for k in shards)
        write_manifest(out, config, complete=True, n_shards=job.n_shards, status_counts=counts,
                       shards=dict(sorted(recorded.items())), **info)
    run = sum(job.shard_range(k)[1] - job.shard_range(k)[0] for k in todo)
    return CollectSummary(out=out, n_trajectories=total, n_shards=job.n_shards, shards_run=len(todo),
                          shards_kept=len(kept), status_counts=counts,
                          elapsed_s=time.perf_counter() - t0, samples_run=run)


RESUME_KEYS = ("terrain", "terrain_sha256", "resolution", "n_trajectories", "seed", "shard_size", "timestep")
"""Manifest config keys `collect` reads on ``resume`` (the rest of the config is compared, not read)."""


def _probe_lock(out: Path) -> None:
    """OutputError if another run holds ``out``'s `DirectoryLock`; creates and changes nothing (the lock is taken,
    for the whole collection, only once the read-only checks have passed)."""
    lock = out / DirectoryLock.NAME
    if not lock.is_file():
        return
    try:
        fd = os.open(lock, os.O_RDONLY)
    except OSError:
        return  # DirectoryLock will say what is wrong
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        raise OutputError(f"{out}: in use by another joulepath run (pid {holder})") from None
    finally:
        os.close(fd)  # closing drops the probe's own lock


def resume_plan(
    job: CollectJob, hm: HeightMap, out: Path, manifest: dict[str, Any], fingerprint: str
) -> dict[int, str]:
    """The shards of ``out`` a resumed collection keeps (shard → sha256); reads only.

    A shard file is kept when its content is shard k of ``job`` (`check_shard`: seed, terrain, settings
    fingerprint, sample ids, start poses) and, where ``manifest`` recorded its SHA-256, when its bytes still have
    that hash. It is redone when absent, when it is not readable Parquet (a damaged file), or when it is the
    shorter last shard of a smaller collection being grown. Anything else — a readable shard whose bytes changed
    since they were recorded, or one that disagrees with the manifest's config (a hand edit of seed, timestep, …)
    — would be overwritten by valid data only at the cost of data the user may want, so it is refused.

    Raises
    ------
    DatasetError
        One line naming the first such shard and why; nothing has been written.
    """
    recorded = manifest.get("shards", {})
    kept: dict[int, str] = {}
    for k in range(job.n_shards):
        path = job.shard_path(out, k)
        got = read_shard_bytes(path) if path.is_file() else None
        if got is None or got[1] is None:
            continue  # absent or damaged: redone
        digest, table = got
        if path.name in recorded and digest != recorded[path.name]:
            why = "its bytes changed after it was written (sha256 differs from the one recorded in manifest.json)"
        else:
            why = check_shard(job, hm, table, k, fingerprint)
            if why is None:
                kept[k] = digest
                continue
            if why == SHORT:
                continue
        raise DatasetError(
            f"--resume would overwrite {SHARD_DIR}/{path.name} but {why}; nothing was changed: restore "
            f"{MANIFEST}, or move the shard away to have it collected again"
        )
    return kept


def _temporaries(out: Path, terrain: str | None) -> list[Path]:
    """Temporary files a killed run can leave in ``out`` (`joulepath.fileio.atomic_path`'s ``.NAME.*.tmp``): of
    the manifest, of the terrain copy ``terrain`` (where given) and of the shards."""
    names = [MANIFEST] + ([terrain] if terrain else [])
    found = [p for n in names for p in out.glob(f".{glob.escape(n)}.*.tmp")]
    return found + (sorted((out / SHARD_DIR).glob(".shard-*.tmp")) if terrain else [])


def _check_out(out: Path, old: dict[str, Any] | None, config: dict[str, Any], resume: bool) -> None:
    """DatasetError unless ``out`` may receive the collection ``config``: absent, empty, or (with ``resume``)
    holding a manifest of the same collection, possibly of fewer samples."""
    if not out.exists():
        return
    leftovers = {DirectoryLock.NAME, *(p.name for p in _temporaries(out, None))}
    if not any(p.name not in leftovers for p in out.iterdir()):
        return  # empty but for the lock and the temporary manifest of a run killed before its first write
    if old is None:
        raise DatasetError(f"--out {out} is not empty and holds no joulepath manifest; choose another directory")
    prev = dict(old["config"])
    if resume and config["n_trajectories"] > prev.get("n_trajectories", 0):
        prev["n_trajectories"] = config["n_trajectories"]  # growing a collection: same samples, more of them
    diff = config_diff(prev, config)
    if diff:
        raise DatasetError(f"--out {out} holds a different collection ({'; '.join(diff)}); choose another --out")
    if not resume:
        raise DatasetError(f"--out {out} already holds this collection; pass --resume to complete it")


def manifest_info(hm: HeightMap) -> dict[str, Any]:
    """Informational manifest keys (not compared on resume): the physics map and the library versions."""
    from joulepath import __version__  # function-level: the package's __init__ may import this module

    return {
        "heightmap": {"shape": list(hm.shape), "resolution": hm.resolution, "bounds": list(hm.bounds),
                      "no_data_cells": int(np.isnan(hm.z).sum())},
        "versions": {"joulepath": __version__, "mujoco": mujoco.__version__, "pyarrow": pa.__version__,
                     "numpy": np.__version__},
    }
