"""A cross-query, cross-process, on-disk cache of lattice edge costs (Table II, the demo and replanning query one
map many times).

What is stored: for each lattice state the planner evaluated, its pose (the cell × heading-bin centre) and the
(E_c (9,), E_r (9,), valid (9,)) of all its primitives — exactly what `Planner.edge_energies` computes before
clamping. One file per *namespace*, ``DIR/edges-v{CACHE_VERSION}/<namespace>.npz``; the namespace is the SHA-256
of everything a cost depends on besides the pose:

* the terrain: its height map (z, resolution, origin) and its cloud's points, by content;
* the model: its class and its predictions on a fixed probe batch on this terrain (so retrained weights,
  another checkpoint or another calibration give another namespace without the model having to say so);
* the rover spec (every field), the lattice (arc length, curvatures), the state grid, the features path, the
  safety check (class and fields), ``batched``;
* the code: a hash of the source of `joulepath.features`, `joulepath.models`, `joulepath.rover`,
  `joulepath.lattice`, `joulepath.sim` and the planner's collision and terrain-query modules, and this module's
  `CACHE_VERSION`: a new joulepath (another safety threshold, another swath) never reads an old file.

A cost is served only for the exact state key *and* the exact pose it was computed for (``np.array_equal`` on the
stored pose): never for another pose. Files are written atomically (`joulepath.fileio.atomic_path`) under the
directory's `DirectoryLock`, merging what another process wrote meanwhile, so two processes can share the cache;
a corrupt, truncated or foreign-version file is ignored with a warning and rewritten; a directory that cannot be
written degrades to no cache (a warning, never an error). Size is bounded: at most `MAX_STATES` states per file
(the newest kept) and `MAX_BYTES` for the whole directory (the least recently written files removed first).

Where: ``$JOULEPATH_CACHE_DIR`` if set, else platformdirs' ``user_cache_dir("joulepath")`` if platformdirs is
installed, else ``$XDG_CACHE_HOME/joulepath`` or ``~/.cache/joulepath`` — never next to the terrain.
"""

from __future__ import annotations

import atexit
import dataclasses
import hashlib
import io
import json
import os
import time
import warnings
import weakref
from collections.abc import Hashable
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.fileio import DirectoryLock, OutputError, atomic_path

CACHE_VERSION = 1
"""Format version of the cache files; files of another version are ignored (and replaced on the next write)."""

CACHE_ENV = "JOULEPATH_CACHE_DIR"
"""Environment variable that overrides the cache directory."""

MAX_STATES = 150_000
"""Most states kept per namespace file (≈ 200 B each: ≈ 30 MB)."""

MAX_BYTES = 256 * 1024 * 1024
"""Most bytes of cache files in the whole directory; beyond it the least recently written files are removed."""

FLUSH_MIN_STATES = 2_000
"""A `flush` writes at once when this many states (or a quarter of the file) are new; else it defers them."""

FLUSH_INTERVAL_S = 10.0
"""…or when this many seconds passed since this process last wrote the file (and always at interpreter exit)."""

LOCK_WAIT_S = 2.0
"""How long a write waits for another process's lock before it gives up (the cache is an optimisation)."""

_CODE_MODULES = ("features", "models", "rover", "lattice", "sim", "planning/collision.py",
                 "planning/terrain_query.py", "planning/edge_cache.py")

Entry = tuple[np.ndarray, np.ndarray, np.ndarray]


class EdgeCacheWarning(RuntimeWarning):
    """The on-disk edge-cost cache was ignored or could not be written (the plan is unaffected)."""


def cache_dir() -> Path:
    """The user's cache directory for joulepath (see the module docstring); nothing is created."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    try:
        from platformdirs import user_cache_dir
    except ImportError:
        base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        return Path(base).expanduser() / "joulepath"
    return Path(user_cache_dir("joulepath"))


def edges_dir(directory: str | Path | None = None) -> Path:
    """``directory`` (default `cache_dir`) / ``edges-v{CACHE_VERSION}``."""
    return Path(directory if directory is not None else cache_dir()) / f"edges-v{CACHE_VERSION}"


def clear(directory: str | Path | None = None) -> int:
    """Remove every edge-cost cache file (all versions) under ``directory`` (default `cache_dir`); returns how many.

    Raises `joulepath.fileio.OutputError` when the directory is in use by a writer or cannot be written.
    """
    root = Path(directory if directory is not None else cache_dir())
    removed = 0
    for sub in sorted(root.glob("edges-v*")):
        if not sub.is_dir():
            continue
        with DirectoryLock(sub):
            for f in sub.glob("*.npz"):
                try:
                    f.unlink()
                except OSError as exc:
                    raise OutputError(f"{f}: cannot remove ({exc.strerror or exc})") from exc
                removed += 1
    return removed


def _sha(*parts: Any) -> str:
    h = hashlib.sha256()
    for p in parts:
        if isinstance(p, np.ndarray):
            a = np.ascontiguousarray(p)
            h.update(f"{a.dtype.str}{a.shape}".encode())
            h.update(a.tobytes())
        else:
            h.update(repr(p).encode())
        h.update(b"\0")
    return h.hexdigest()


def terrain_hash(terrain: Any) -> str:
    """SHA-256 of the terrain's content: height map (z, resolution, origin) and cloud points."""
    hm = terrain.heightmap
    cloud = getattr(terrain, "cloud", None)
    pts = np.asarray(cloud.points, dtype=np.float64) if cloud is not None else np.zeros((0, 3))
    return _sha(np.asarray(hm.z, dtype=np.float64), float(hm.resolution), tuple(map(float, hm.origin)), pts)


def spec_hash(spec: Any) -> str:
    """SHA-256 of every field of a (frozen dataclass) `RoverSpec`."""
    return _sha(dataclasses.asdict(spec) if dataclasses.is_dataclass(spec) else repr(spec))


def code_hash() -> str:
    """SHA-256 of the source of the modules an edge cost depends on (see the module docstring)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256(str(CACHE_VERSION).encode())
    for name in _CODE_MODULES:
        p = root / name
        files = sorted(p.rglob("*.py")) if p.is_dir() else [p]
        for f in files:
            h.update(str(f.relative_to(root)).encode())
            try:
                h.update(f.read_bytes())
            except OSError:
                h.update(b"?")
    return h.hexdigest()


def model_hash(model: Any, terrain: Any, lattice: Any, spec: Any, feature_path: str) -> str:
    """SHA-256 of the model's class and its predictions (E_c, E_r) for three primitives (both extremes and the
    straight one) from the map's centre: one small batch, so that even the simulator's probe is cheap.

    Raises whatever ``model.predict`` raises (the caller then runs without the disk cache).
    """
    from joulepath.features.edges import EdgeBatch

    hm = terrain.heightmap
    xmin, ymin, xmax, ymax = hm.bounds
    prims = np.array([0, lattice.n // 2, lattice.n - 1])
    poses = np.tile([0.5 * (xmin + xmax), 0.5 * (ymin + ymax), 0.3], (prims.size, 1))
    pred = model.predict(EdgeBatch(poses, prims, terrain, lattice, spec, feature_path=feature_path))
    cls = f"{type(model).__module__}.{type(model).__qualname__}"
    return _sha(cls, np.asarray(pred.energy_consumed, dtype=np.float64), np.asarray(pred.energy_recovered,
                                                                                    dtype=np.float64))


def _describe(obj: Any) -> str:
    cls = f"{type(obj).__module__}.{type(obj).__qualname__}"
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return f"{cls}{dataclasses.asdict(obj)!r}"
    return f"{cls}@{id(obj)}"  # not a dataclass: its state is unknown, so it never shares a namespace


def planner_namespace(planner: Any) -> dict[str, Any]:
    """What a `Planner`'s edge costs depend on besides the pose (JSON-ready); raises if the model's probe fails."""
    lat = planner.lattice
    return {
        "version": CACHE_VERSION,
        "code": code_hash(),
        "terrain": terrain_hash(planner.terrain),
        "model": model_hash(planner.model, planner.terrain, lat, planner.spec, planner.feature_path),
        "spec": spec_hash(planner.spec),
        "lattice": _sha(float(lat.length), np.asarray(lat.curvature(np.arange(lat.n)), dtype=np.float64)),
        "grid": [float(planner.grid.cell), int(planner.grid.heading_bins)],
        "feature_path": planner.feature_path,
        "safety": _describe(planner.safety),
        "batched": bool(planner.batched),
    }


class EdgeCostCache:
    """The on-disk edge costs of one namespace: `get` / `put` in memory, `flush` to disk.

    Parameters
    ----------
    namespace : dict
        JSON-ready description of everything the costs depend on besides the pose (`planner_namespace`).
    directory : path or None
        Cache root (default `cache_dir`); the file is ``edges_dir(directory) / <sha256 of namespace>.npz``.
    """

    def __init__(self, namespace: dict[str, Any], directory: str | Path | None = None) -> None:
        self.namespace = namespace
        self.key = hashlib.sha256(json.dumps(namespace, sort_keys=True).encode()).hexdigest()[:32]
        self.directory = edges_dir(directory)
        self.path = self.directory / f"{self.key}.npz"
        self.writable = True
        self.hits = 0
        self._entries: dict[Hashable, tuple[np.ndarray, Entry]] = {}
        self._new: dict[Hashable, tuple[np.ndarray, Entry]] = {}
        self._seen: tuple[int, int, int] | None = None
        self._last_write = time.monotonic()
        self._entries.update(self._read())
        _LIVE.add(self)

    def __len__(self) -> int:
        return len(self._entries)

    def get(self, key: Hashable, pose: np.ndarray) -> Entry | None:
        """The cached (E_c (9,), E_r (9,), valid (9,)) of state ``key`` if it was computed for exactly ``pose``."""
        hit = self._entries.get(key)
        if hit is None or not np.array_equal(hit[0], np.asarray(pose, dtype=np.float64).reshape(3)):
            return None
        self.hits += 1
        return hit[1]

    def put(self, key: Hashable, pose: np.ndarray, entry: Entry) -> None:
        """Remember the costs of state ``key`` (a tuple of ints) at ``pose`` (3,) for the next `flush`."""
        if not (isinstance(key, tuple) and key and all(isinstance(k, int | np.integer) for k in key)):
            return  # e.g. the start state: an exact pose of its own, never shared
        item = (np.array(pose, dtype=np.float64).reshape(3), entry)
        self._entries[key] = item
        self._new[key] = item

    # --- disk ------------------------------------------------------------------------------------------------

    def _warn(self, what: str) -> None:
        warnings.warn(f"edge-cost cache {self.path}: {what}", EdgeCacheWarning, stacklevel=3)

    def _read(self) -> dict[Hashable, tuple[np.ndarray, Entry]]:
        """The file's entries; {} when it is missing, and (with a warning) when it is corrupt or foreign."""
        try:
            with np.load(self.path, allow_pickle=False) as f:
                header = json.loads(bytes(f["header"]).decode())
                if header.get("version") != CACHE_VERSION or header.get("namespace") != self.namespace:
                    self._warn("written by another version or for other inputs; ignored")
                    return {}
                keys, poses = np.asarray(f["keys"]), np.asarray(f["poses"], dtype=np.float64)
                ec, er, valid = np.asarray(f["ec"]), np.asarray(f["er"]), np.asarray(f["valid"])
        except (FileNotFoundError, NotADirectoryError):
            return {}
        except Exception as exc:  # a damaged file must never stop a plan
            self._warn(f"unreadable ({type(exc).__name__}: {exc}); ignored")
            return {}
        n = len(keys)
        ok = (keys.ndim == 2 and keys.dtype.kind == "i" and poses.shape == (n, 3) and ec.ndim == 2
              and ec.shape[0] == n and er.shape == ec.shape and valid.shape == ec.shape and valid.dtype == bool
              and ec.dtype.kind == "f" and er.dtype.kind == "f")
        if not ok:
            self._warn("arrays of inconsistent shapes; ignored")
            return {}
        self._seen = self._stat()
        return {tuple(k): (poses[i], (ec[i], er[i], valid[i])) for i, k in enumerate(keys.tolist())}

    def _stat(self) -> tuple[int, int, int] | None:
        """(inode, size, mtime_ns) of the file, to tell whether another process replaced it since we read it."""
        try:
            st = self.path.stat()
        except OSError:
            return None
        return (st.st_ino, st.st_size, st.st_mtime_ns)

    def flush(self, force: bool = False) -> bool:
        """Merge the new entries into the file (under the directory lock, atomically); False when not written.

        Rewriting the whole file after every short query would cost more than it saves, so unless ``force`` it
        writes only when the file is missing or unreadable, `FLUSH_MIN_STATES` (or a quarter of the entries) are
        new, or `FLUSH_INTERVAL_S` passed since the last write; what is left is written at interpreter exit.
        """
        if not self._new or not self.writable:
            return False
        due = (self._seen is None or len(self._new) >= min(FLUSH_MIN_STATES, max(1, len(self._entries) // 4))
               or time.monotonic() - self._last_write >= FLUSH_INTERVAL_S)
        if not (force or due):
            return False
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            lock = self._lock()
            if lock is None:
                return False  # another process is writing: keep the entries for the next flush
            try:
                if self._seen is not None and self._stat() == self._seen:
                    merged = dict(self._entries)  # the file is still the one we read or wrote: nothing to merge
                else:
                    merged = self._read_quiet()  # what other processes wrote meanwhile stays
                    merged.update(self._new)
                if len(merged) > MAX_STATES:
                    merged = dict(list(merged.items())[-MAX_STATES:])
                self._write(merged)
                self._seen = self._stat()
                self._last_write = time.monotonic()
                self._trim()
            finally:
                lock.__exit__()
        except (OSError, OutputError) as exc:
            self.writable = False
            self._warn(f"cannot be written ({exc}); running without the disk cache")
            return False
        self._new.clear()
        return True

    def _lock(self) -> DirectoryLock | None:
        """The directory's lock, held (release with ``__exit__``), or None after `LOCK_WAIT_S` of waiting."""
        deadline = time.monotonic() + LOCK_WAIT_S
        while True:
            lock = DirectoryLock(self.directory)
            try:
                return lock.__enter__()
            except OutputError:
                if time.monotonic() > deadline:
                    return None
                time.sleep(0.05)

    def _read_quiet(self) -> dict[Hashable, tuple[np.ndarray, Entry]]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", EdgeCacheWarning)
            return self._read()

    def _write(self, entries: dict[Hashable, tuple[np.ndarray, Entry]]) -> None:
        width = {len(k) for k in entries}
        if len(width) > 1:  # keys of one shape per file: keep the most common
            w = max(width, key=lambda w: sum(len(k) == w for k in entries))
            entries = {k: v for k, v in entries.items() if len(k) == w}
        items = list(entries.items())
        buf = io.BytesIO()
        header = json.dumps({"version": CACHE_VERSION, "namespace": self.namespace}).encode()
        np.savez(
            buf,
            header=np.frombuffer(header, dtype=np.uint8),
            keys=np.array([k for k, _ in items], dtype=np.int64).reshape(len(items), -1),
            poses=np.stack([p for _, (p, _) in items]).astype(np.float64).reshape(-1, 3),
            ec=np.stack([e[0] for _, (_, e) in items]).astype(np.float64),
            er=np.stack([e[1] for _, (_, e) in items]).astype(np.float64),
            valid=np.stack([e[2] for _, (_, e) in items]).astype(bool),
        )
        with atomic_path(self.path) as tmp:
            tmp.write_bytes(buf.getvalue())

    def _trim(self) -> None:
        files = sorted(self.directory.glob("*.npz"), key=lambda f: f.stat().st_mtime)
        total = sum(f.stat().st_size for f in files)
        for f in files:
            if total <= MAX_BYTES:
                break
            if f == self.path:
                continue
            total -= f.stat().st_size
            f.unlink(missing_ok=True)


def open_for(planner: Any, directory: str | Path | None = None) -> EdgeCostCache | None:
    """The planner's cache (lattice mode only), or None with a warning when its namespace cannot be computed."""
    if planner.mode != "lattice":
        return None
    try:
        ns = planner_namespace(planner)
    except Exception as exc:  # the model's probe failed: plan without the disk cache
        warnings.warn(f"edge-cost cache disabled: cannot fingerprint the model ({exc})", EdgeCacheWarning,
                      stacklevel=2)
        return None
    return EdgeCostCache(ns, directory)


_LIVE: weakref.WeakSet[EdgeCostCache] = weakref.WeakSet()


@atexit.register
def _flush_all() -> None:
    """Write every live cache's deferred entries when the interpreter exits (a failure only warns)."""
    for cache in list(_LIVE):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", EdgeCacheWarning)
            cache.flush(force=True)
