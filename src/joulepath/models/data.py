"""Datasets as arrays for training and evaluation: rows of a collected dataset plus their edge features.

Which rows are used
-------------------
* ``read_dataset`` returns only rows whose simulation finished with ``status == "ok"``; faulted rollouts
  (tip-over, stall, off the map, …) have no meaningful driving energy and are never used.
* Rows that fail the geometric safety check (``EdgeFeatures.traversable`` false) are **dropped** from training
  and evaluation: the planner prunes those edges before it asks a model for their energy (paper III-A), so a
  model is never queried there, and their grids may hold unfilled cells. The number dropped is reported.

Feature cache
-------------
Computing grids is the slow part (≈ thousands of edges/s), so ``load_dataset`` caches the features (every
``EdgeFeatures`` field) in ``<dataset>/features-<key>.npz``; ``key`` hashes the manifest, the rover spec, the lattice,
the features module's source and the number of rows, so any change recomputes them. Delete the file to force it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import inspect
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.errors import DatasetError
from joulepath.features.edges import EdgeBatch
from joulepath.features.grid import EdgeFeatures
from joulepath.fileio import OutputError, atomic_path
from joulepath.lattice import Lattice
from joulepath.rover import RoverSpec, default_spec
from joulepath.terrain.bundle import Terrain

FEATURE_FIELDS = tuple(f.name for f in dataclasses.fields(EdgeFeatures))
"""Features kept in the cache: every field of ``EdgeFeatures``."""
FEATURE_CHUNK = 4096
"""Edges per ``edge_features`` call while building a dataset's features."""


@dataclass
class DatasetArrays:
    """One dataset's usable rows as arrays.

    Attributes
    ----------
    name : str
        Dataset directory name.
    sample_id : (n,) int64
        The rows' ``sample_id`` in the dataset.
    poses : (n, 3) float64
        Start poses (x, y, yaw).
    primitives : (n,) int64
    curvature : (n,) float64 [1/m]
    speed : (n,) float64 [m/s]
    energy_consumed, energy_recovered : (n,) float64 [J]
    end_poses : (n, 3) float64
        Achieved end poses.
    features : EdgeFeatures
        The rows' features (``len(features) == n``).
    terrain : Terrain
    n_rows : int
        Rows read (status "ok") before dropping untraversable ones.
    n_untraversable : int
        Rows dropped by the safety check.
    timestep : float or None
        Physics step [s] the dataset was collected with (from its manifest).
    path : Path or None
        The dataset directory, as it was given to ``load_dataset``.
    """

    name: str
    sample_id: np.ndarray
    poses: np.ndarray
    primitives: np.ndarray
    curvature: np.ndarray
    speed: np.ndarray
    energy_consumed: np.ndarray
    energy_recovered: np.ndarray
    end_poses: np.ndarray
    features: EdgeFeatures
    terrain: Terrain | LazyTerrain
    lattice: Lattice
    spec: RoverSpec
    n_rows: int = 0
    n_untraversable: int = 0
    timestep: float | None = None
    path: Path | None = None

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    def take(self, index: np.ndarray) -> DatasetArrays:
        """Rows ``index`` (int or bool array)."""
        return dataclasses.replace(
            self, sample_id=self.sample_id[index],
            poses=self.poses[index], primitives=self.primitives[index], curvature=self.curvature[index],
            speed=self.speed[index], energy_consumed=self.energy_consumed[index],
            energy_recovered=self.energy_recovered[index], end_poses=self.end_poses[index],
            features=self.features.take(index))

    def edges(self) -> EdgeBatch:
        """All rows as an EdgeBatch with their cached features."""
        return EdgeBatch(self.poses, self.primitives, self.terrain, self.lattice, self.spec,  # type: ignore[arg-type]
                         features=self.features)


class LazyTerrain:
    """Stands in for a `Terrain` and loads it on first use of ``cloud``/``heightmap`` (``loader()`` → Terrain).

    Evaluating a learned model on cached features never touches the terrain, so it is not read at all.
    """

    def __init__(self, loader: Callable[[], Terrain], name: str = "terrain") -> None:
        self._loader = loader
        self._terrain: Terrain | None = None
        self.name = name

    def load(self) -> Terrain:
        if self._terrain is None:
            self._terrain = self._loader()
        return self._terrain

    @property
    def cloud(self) -> Any:
        return self.load().cloud

    @property
    def heightmap(self) -> Any:
        return self.load().heightmap


def _features_key(dirpath: Path, n_rows: int, lattice: Lattice, spec: RoverSpec) -> str:
    from joulepath.features import grid as grid_module

    manifest = (dirpath / "manifest.json").read_bytes()
    blob = json.dumps({
        "manifest": hashlib.sha256(manifest).hexdigest(),
        "n_rows": n_rows,
        "spec": spec.hash,
        "lattice": [lattice.length, lattice.max_curvature, lattice.n],
        "features_source": hashlib.sha256(inspect.getsource(grid_module).encode()).hexdigest(),
        "fields": FEATURE_FIELDS,
    }, sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def compute_features(terrain: Terrain, poses: np.ndarray, primitives: np.ndarray, lattice: Lattice,
                     spec: RoverSpec, chunk: int = FEATURE_CHUNK,
                     progress: Callable[[int, int], None] | None = None) -> EdgeFeatures:
    """Features of n edges, computed ``chunk`` edges at a time; ``progress(done, total)`` after each chunk."""
    from joulepath.features.grid import edge_features

    n = poses.shape[0]
    parts = []
    for i in range(0, n, chunk):
        parts.append(edge_features(terrain.cloud, poses[i:i + chunk], primitives[i:i + chunk], lattice, spec))
        if progress is not None:
            progress(min(i + chunk, n), n)
    return EdgeFeatures.concatenate(parts)


def load_dataset(path: str | Path, *, spec: RoverSpec | None = None, lattice: Lattice | None = None,
                 cache: bool = True, drop_untraversable: bool = True,
                 progress: Callable[[int, int], None] | None = None) -> DatasetArrays:
    """Read a collected dataset and its edge features (cached next to it, see module docstring).

    Raises
    ------
    DatasetError
        Missing/inconsistent dataset (from ``read_dataset``) or no usable rows.
    """
    from joulepath.dataset import dataset_terrain, read_dataset, read_manifest

    path = Path(path)
    spec = spec or default_spec()
    lattice = lattice or Lattice()
    config = read_manifest(path).get("config", {})
    collected_for = config.get("spec_hash")
    if collected_for is not None and collected_for != spec.hash:
        raise DatasetError(f"dataset {path} was collected for rover spec {collected_for}, "
                           f"but the current rover spec is {spec.hash}")
    table = read_dataset(path)
    col = {c: table.column(c).to_numpy() for c in
           ("sample_id", "x", "y", "yaw", "primitive", "curvature", "speed", "energy_consumed", "energy_recovered",
            "end_x", "end_y", "end_yaw")}
    status = np.asarray(table.column("status").to_pylist(), dtype=object)
    ok = status == "ok"
    poses = np.stack([col["x"], col["y"], col["yaw"]], axis=1)[ok]
    prims = col["primitive"].astype(np.int64)[ok]
    n = poses.shape[0]
    if n == 0:
        raise DatasetError(f"dataset {path} has no rows with status ok")
    terrain = LazyTerrain(lambda: dataset_terrain(path), name=path.resolve().name)
    feats: EdgeFeatures | None = None
    cache_file = path / f"features-{_features_key(path, n, lattice, spec)}.npz"
    if cache and cache_file.is_file():
        try:
            with np.load(cache_file) as z:
                feats = EdgeFeatures(**{k: z[k] for k in FEATURE_FIELDS})
            if len(feats) != n:
                feats = None
        except (OSError, KeyError, ValueError):
            feats = None
    if feats is None:
        feats = compute_features(terrain, poses, prims, lattice, spec, progress=progress)
        if cache:
            with contextlib.suppress(OutputError):  # read-only dataset: recompute next time
                with atomic_path(cache_file) as tmp, open(tmp, "wb") as f:  # a killed write leaves no bad cache
                    np.savez(f, **{k: getattr(feats, k) for k in FEATURE_FIELDS})
    data = DatasetArrays(
        name=path.resolve().name, sample_id=col["sample_id"].astype(np.int64)[ok],
        poses=poses, primitives=prims, curvature=col["curvature"][ok],
        speed=col["speed"][ok], energy_consumed=col["energy_consumed"][ok],
        energy_recovered=col["energy_recovered"][ok],
        end_poses=np.stack([col["end_x"], col["end_y"], col["end_yaw"]], axis=1)[ok],
        features=feats, terrain=terrain, lattice=lattice, spec=spec, n_rows=n,
        timestep=None if config.get("timestep") is None else float(config["timestep"]), path=path)
    if drop_untraversable:
        keep = np.asarray(feats.traversable, bool) & np.isfinite(feats.grids).all(axis=(1, 2))
        data = data.take(np.flatnonzero(keep))
        data.n_untraversable = int(n - keep.sum())
    if len(data) == 0:
        raise DatasetError(f"dataset {path}: all {n} rows fail the safety check; nothing to train or evaluate on")
    return data


def chord_inclination(data: DatasetArrays) -> tuple[np.ndarray, np.ndarray]:
    """Inclination θ [deg] and 3-D length d [m] of the chord from each start pivot to its achieved end pivot.

    Heights come from the dataset terrain's height map (the physics ground), as the planner's heuristic
    ``H = (G·θ + β)·d`` sees a node and its goal.
    """
    hm = data.terrain.heightmap
    z0 = _height(hm, data.poses[:, 0], data.poses[:, 1])
    z1 = _height(hm, data.end_poses[:, 0], data.end_poses[:, 1])
    horiz = np.hypot(data.end_poses[:, 0] - data.poses[:, 0], data.end_poses[:, 1] - data.poses[:, 1])
    dz = z1 - z0
    return np.degrees(np.arctan2(dz, horiz)), np.hypot(horiz, dz)


def _height(hm: Any, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.asarray(hm.height(x, y), dtype=np.float64)


def unique_names(names: list[str]) -> list[str]:
    """``names`` with repeats numbered (``a, a, b`` → ``a, a#2, b``), so every dataset gets its own label."""
    seen: dict[str, int] = {}
    out = []
    for n in names:
        seen[n] = seen.get(n, 0) + 1
        out.append(n if seen[n] == 1 else f"{n}#{seen[n]}")
    return out


def load_datasets(paths: list[str | Path] | list[Path], *, spec: RoverSpec | None = None,
                  progress: Callable[[Path, int, int], None] | None = None) -> list[DatasetArrays]:
    """``load_dataset`` of each path, renamed by ``unique_names`` (the same directory twice: ``ds``, ``ds#2``).

    ``progress(path, done, total)`` while a dataset's features are computed (not called when they are cached).
    """
    out = []
    for p in map(Path, paths):
        report = None if progress is None else (lambda done, total, p=p: progress(p, done, total))
        out.append(load_dataset(p, spec=spec, progress=report))
    for d, name in zip(out, unique_names([d.name for d in out]), strict=True):
        d.name = name
    return out
