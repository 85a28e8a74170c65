"""``manifest.json``: read (with its keys' types checked), write (atomically), compare configs, hash files.

Besides ``format``, ``version`` and ``config``, a manifest records under ``shards`` the SHA-256 of every shard file
written for it (file name → hex digest, added as each shard completes), so a resumed collection recognises its own
shards by their bytes and refuses to overwrite anything else.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from joulepath.dataset.schema import FORMAT, FORMAT_VERSION, MANIFEST, READABLE_VERSIONS
from joulepath.errors import DatasetError
from joulepath.fileio import write_json

_HEX64 = re.compile(r"[0-9a-f]{64}")
_INT, _NUMBER, _STR, _DICT = "an integer", "a number", "a string", "an object"

CONFIG_TYPES: dict[str, tuple[str, bool]] = {
    "terrain": (_STR, False),
    "terrain_sha256": (_STR, False),
    "resolution": (_NUMBER, True),
    "n_trajectories": (_INT, False),
    "seed": (_INT, False),
    "shard_size": (_INT, False),
    "timestep": (_NUMBER, True),
    "spec_name": (_STR, False),
    "spec_hash": (_STR, False),
    "lattice": (_DICT, False),
    "protocol": (_DICT, False),
    "sampler": (_DICT, False),
}
"""Known ``config`` keys → (JSON type, may be null). Checked where present; `require_config` names the needed ones."""


_RANGES = {"timestep": (0.0, 0.01), "resolution": (0.005, 5.0)}  # [s], [m]: (0, 0.01] and [0.005, 5]


def file_sha256(path: str | os.PathLike) -> str:
    """Hex SHA-256 of the bytes of file ``path`` (the manifest's ``terrain_sha256`` and ``shards`` values)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _type_error(value: Any, kind: str) -> bool:
    if kind == _INT:
        return isinstance(value, bool) or not isinstance(value, int)
    if kind == _NUMBER:
        return isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value)
    if kind == _STR:
        return not isinstance(value, str)
    return not isinstance(value, dict)


def _check_types(path: Path, data: dict[str, Any]) -> None:
    """DatasetError naming the first manifest value of the wrong type or out of its range."""
    cfg = data["config"]
    if not isinstance(cfg, dict):
        raise DatasetError(f"{path}: config must be an object, got {type(cfg).__name__}")
    for key, (kind, nullable) in CONFIG_TYPES.items():
        if key not in cfg or (nullable and cfg[key] is None):
            continue
        if _type_error(cfg[key], kind):
            raise DatasetError(f"{path}: config.{key} must be {kind}, got {cfg[key]!r}")
    for key in ("n_trajectories", "shard_size"):
        if key in cfg and cfg[key] < 1:
            raise DatasetError(f"{path}: config.{key} must be at least 1, got {cfg[key]}")
    if "seed" in cfg and not 0 <= cfg["seed"] < 2**63:
        raise DatasetError(f"{path}: config.seed must be in [0, 2^63), got {cfg['seed']}")
    for key, (lo, hi) in _RANGES.items():  # the command line's documented ranges (joulepath.cli.validation)
        if cfg.get(key) is not None and not (lo < cfg[key] <= hi if key == "timestep" else lo <= cfg[key] <= hi):
            interval = f"({lo:g}, {hi:g}]" if key == "timestep" else f"[{lo:g}, {hi:g}]"
            raise DatasetError(f"{path}: config.{key} must be in {interval}, got {cfg[key]}")
    name = cfg.get("terrain")
    if name is not None and (name in ("", ".", "..") or Path(name).name != name or "\\" in name
                             or not name.isprintable()):
        raise DatasetError(f"{path}: config.terrain must be a file name inside the dataset directory, got {name!r}")
    if "terrain_sha256" in cfg and not _HEX64.fullmatch(cfg["terrain_sha256"]):
        raise DatasetError(f"{path}: config.terrain_sha256 must be 64 hex digits, got {cfg['terrain_sha256']!r}")
    if "complete" in data and not isinstance(data["complete"], bool):
        raise DatasetError(f"{path}: complete must be true or false, got {data['complete']!r}")
    shards = data.get("shards", {})
    if not isinstance(shards, dict) or not all(
        isinstance(k, str) and isinstance(v, str) and _HEX64.fullmatch(v) for k, v in shards.items()
    ):
        raise DatasetError(f"{path}: shards must map shard file names to 64-hex-digit SHA-256 values")


def read_manifest(out: str | os.PathLike) -> dict[str, Any]:
    """The parsed ``manifest.json`` of dataset ``out``.

    Raises
    ------
    DatasetError
        Directory or manifest missing, not JSON, not a joulepath manifest, a format version not in
        `READABLE_VERSIONS` (version 1 is read: `read_dataset` upgrades its shards), or a known key
        of the wrong type (`CONFIG_TYPES`; ``complete`` a bool; ``shards`` names → SHA-256), one line naming it.
    """
    path = Path(out) / MANIFEST
    if not Path(out).is_dir():
        raise DatasetError(f"dataset directory {out} does not exist")
    if not path.is_file():
        raise DatasetError(f"{out} is not a joulepath dataset: {MANIFEST} is missing")
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, ValueError) as exc:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        reason = " ".join(str(exc).split())
        raise DatasetError(f"{path} is not valid JSON ({reason})") from None
    except RecursionError:
        raise DatasetError(f"{path} is not valid JSON (nested too deeply)") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT or "config" not in data:
        raise DatasetError(f"{path} is not a joulepath dataset manifest")
    version = data.get("version")
    if isinstance(version, bool) or version not in READABLE_VERSIONS:
        older = ", ".join(str(v) for v in READABLE_VERSIONS if v != FORMAT_VERSION)
        raise DatasetError(f"{path} has format version {version!r}, this joulepath reads {FORMAT_VERSION} "
                           f"(and {older})")
    _check_types(path, data)
    return data


def require_config(manifest: dict[str, Any], keys: Iterable[str], out: str | os.PathLike) -> dict[str, Any]:
    """``manifest["config"]``, or DatasetError naming the ``keys`` it lacks (the manifest of dataset ``out``)."""
    cfg = manifest["config"]
    missing = [k for k in keys if k not in cfg]
    if missing:
        raise DatasetError(f"{Path(out) / MANIFEST} lacks config key(s) {', '.join(missing)}")
    return cfg


def write_manifest(out: str | os.PathLike, config: dict[str, Any], **extra: Any) -> None:
    """Write ``manifest.json`` atomically (`joulepath.fileio.write_json`: fsync, rename): format, version,
    ``config``, then the ``extra`` keys. OutputError (one line) where it cannot be written."""
    data = {"format": FORMAT, "version": FORMAT_VERSION, "config": config, **extra}
    write_json(Path(out) / MANIFEST, data, indent=2)


def config_diff(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """One line per key whose value differs between manifest configs ``old`` and ``new`` (sorted by key)."""
    keys = sorted(set(old) | set(new))
    return [f"{k}: {old.get(k)!r} in the manifest, {new.get(k)!r} now" for k in keys if old.get(k) != new.get(k)]


def config_fingerprint(config: dict[str, Any]) -> str:
    """Hex SHA-256 of ``config`` without ``n_trajectories`` (growing a collection keeps its samples): stored in
    each shard file, so a shard names the settings it was collected with."""
    rest = {k: v for k, v in config.items() if k != "n_trajectories"}
    return hashlib.sha256(json.dumps(rest, sort_keys=True).encode()).hexdigest()
