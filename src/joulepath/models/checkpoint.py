"""The Conv1D checkpoint file format: one ``.ckpt`` file (``torch.save`` of a plain dict) holding weights,
normalisation, rover-spec hash and training metadata. Only tensors, dicts, lists, strings and numbers go in, so it
loads with ``torch.load(..., weights_only=True)``.

Layout::

    {"format": "joulepath.conv1d", "version": 1,
     "hyperparameters": {...Conv1DEnergyModel.get_params()...},
     "state_dict": {name: tensor}, "normalisation": {...}, "spec_hash": "…",
     "metadata": {"data": [...], "n_samples": n, "epochs": e, "seed": s, "metrics": {...}, "date": "…", ...},
     "history": [{"epoch", "train_loss", "val_loss"}, ...],
     "val_split": {dataset name: (m,) int64 tensor of sample ids}}

This module reads and writes that dict; `Conv1DEnergyModel.save` / ``.load`` turn a model into it and back.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.errors import ModelFileError
from joulepath.fileio import atomic_path
from joulepath.rover import RoverSpec, default_spec

CHECKPOINT_FORMAT = "joulepath.conv1d"
CHECKPOINT_VERSION = 1


def jsonable(obj: Any) -> Any:
    """``obj`` as plain JSON types (what weights_only unpickling accepts); numpy scalars become numbers."""
    return json.loads(json.dumps(obj, default=lambda o: o.item() if hasattr(o, "item") else str(o)))


def write_checkpoint(path: str | Path, *, hyperparameters: dict[str, Any], state_dict: Mapping[str, Any],
                     normalisation: dict[str, Any], spec_hash: str, metadata: dict[str, Any],
                     history: list[dict[str, Any]], val_split: Mapping[str, Any]) -> Path:
    """Write one checkpoint file (layout in the module docstring) atomically; creates the parent directory.

    ``state_dict`` maps names to tensors (copied to CPU); ``val_split`` maps dataset names to sample ids
    ((m,) int); ``metadata`` and ``history`` are made JSON-plain.
    """
    import torch

    path = Path(path)
    blob = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "hyperparameters": hyperparameters,
        "state_dict": {k: v.detach().cpu().clone() for k, v in state_dict.items()},
        "normalisation": normalisation,
        "spec_hash": spec_hash,
        "metadata": jsonable(metadata),
        "history": jsonable(history),
        "val_split": {str(k): torch.as_tensor(np.asarray(v, dtype=np.int64)) for k, v in val_split.items()},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:  # a failed or killed save leaves the previous checkpoint as it was
        torch.save(blob, tmp)
    return path


def read_checkpoint(path: str | Path, formats: tuple[str, ...] = (CHECKPOINT_FORMAT,)) -> dict[str, Any]:
    """The raw checkpoint dict; ModelFileError if the file is missing, unreadable or not a joulepath checkpoint of
    one of ``formats`` (the single Conv1D by default; `joulepath.models.ensemble` adds its own)."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"{path}: model file not found")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise ModelFileError(f"{path}: not a readable checkpoint ({type(exc).__name__})") from None
    if not isinstance(blob, dict) or blob.get("format") not in formats:
        fmt = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        raise ModelFileError(f"{path}: not a joulepath Conv1D checkpoint (format {fmt!r})")
    if int(blob.get("version", -1)) > CHECKPOINT_VERSION:
        raise ModelFileError(f"{path}: checkpoint version {blob.get('version')} is newer than this joulepath reads")
    return blob


def check_spec(path: str | Path, spec_hash: str | None, spec: RoverSpec | None) -> str:
    """Refuse a model file made for another rover spec; returns the current spec's hash."""
    current = (spec or default_spec()).hash
    if spec_hash != current:
        raise ModelFileError(
            f"{path}: made for rover spec {spec_hash}, but the current rover spec is {current}; "
            "retrain it for this rover (joulepath train / fit-ramp)")
    return current
