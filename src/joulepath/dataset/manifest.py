"""``manifest.json``: read, write (atomically), compare configs, hash the terrain copy."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from joulepath.dataset.schema import FORMAT, FORMAT_VERSION, MANIFEST
from joulepath.errors import DatasetError


def file_sha256(path: str | os.PathLike) -> str:
    """Hex SHA-256 of the bytes of file ``path`` (the manifest's ``terrain_sha256``)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_manifest(out: str | os.PathLike) -> dict[str, Any]:
    """The parsed ``manifest.json`` of dataset ``out``; DatasetError if missing or not a joulepath dataset."""
    path = Path(out) / MANIFEST
    if not Path(out).is_dir():
        raise DatasetError(f"dataset directory {out} does not exist")
    if not path.is_file():
        raise DatasetError(f"{out} is not a joulepath dataset: {MANIFEST} is missing")
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{path} is not valid JSON ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT or "config" not in data:
        raise DatasetError(f"{path} is not a joulepath dataset manifest")
    if data.get("version") != FORMAT_VERSION:
        raise DatasetError(f"{path} has format version {data.get('version')}, this joulepath reads {FORMAT_VERSION}")
    return data


def write_manifest(out: str | os.PathLike, config: dict[str, Any], **extra: Any) -> None:
    """Write ``manifest.json`` atomically: format, version, ``config``, then the ``extra`` keys."""
    data = {"format": FORMAT, "version": FORMAT_VERSION, "config": config, **extra}
    tmp = Path(out) / f".{MANIFEST}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n")
    os.replace(tmp, Path(out) / MANIFEST)


def config_diff(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """One line per key whose value differs between manifest configs ``old`` and ``new`` (sorted by key)."""
    keys = sorted(set(old) | set(new))
    return [f"{k}: {old.get(k)!r} in the manifest, {new.get(k)!r} now" for k in keys if old.get(k) != new.get(k)]
