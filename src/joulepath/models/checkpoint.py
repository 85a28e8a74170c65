"""Conv1D checkpoints: one ``.ckpt`` file (``torch.save`` of a plain dict) holding weights, normalisation,
rover-spec hash and training metadata. Only tensors, dicts, lists, strings and numbers go in, so it loads with
``torch.load(..., weights_only=True)``.

Layout::

    {"format": "joulepath.conv1d", "version": 1,
     "hyperparameters": {...Conv1DEnergyModel.get_params()...},
     "state_dict": {name: tensor}, "normalisation": {...}, "spec_hash": "…",
     "metadata": {"data": [...], "n_samples": n, "epochs": e, "seed": s, "metrics": {...}, "date": "…", ...},
     "history": [{"epoch", "train_loss", "val_loss"}, ...]}
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.errors import ModelFileError
from joulepath.models.conv1d import CHECKPOINT_FORMAT, CHECKPOINT_VERSION, Conv1DEnergyModel, Normalisation
from joulepath.rover import RoverSpec, default_spec


def _jsonable(obj: Any) -> Any:
    """Metadata as plain JSON types (what weights_only unpickling accepts)."""
    return json.loads(json.dumps(obj, default=lambda o: o.item() if hasattr(o, "item") else str(o)))


def save_checkpoint(model: Conv1DEnergyModel, path: str | Path, *, metadata: dict[str, Any] | None = None,
                    spec_hash: str | None = None, val_split: dict[str, Any] | None = None) -> Path:
    """Write ``model`` to ``path`` (.ckpt). ``spec_hash`` defaults to the model's own (or the default spec's).

    ``val_split`` maps dataset names to the ``sample_id`` values of the validation rows (so ``joulepath evaluate
    --val-split-of`` can evaluate on exactly the held-out part); default: the model's own, if loaded with one.
    """
    import torch

    model._check_fitted()
    path = Path(path)
    meta = dict(getattr(model, "metadata_", {}) or {})
    meta.update(metadata or {})
    meta.setdefault("metrics", getattr(model, "val_metrics_", None))
    meta.setdefault("best_epoch", getattr(model, "best_epoch_", None))
    blob = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "hyperparameters": model.get_params(),
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.net_.state_dict().items()},
        "normalisation": model.normalisation_.to_dict(),
        "spec_hash": spec_hash or getattr(model, "spec_hash_", None) or default_spec().hash,
        "metadata": _jsonable(meta),
        "history": _jsonable(getattr(model, "history_", [])),
        "val_split": {str(k): torch.as_tensor(np.asarray(v, dtype=np.int64))
                      for k, v in (val_split if val_split is not None else getattr(model, "val_split_", {})).items()},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(blob, path)
    return path


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The raw checkpoint dict; ModelFileError if the file is missing, unreadable or not a joulepath checkpoint."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"{path}: model file not found")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise ModelFileError(f"{path}: not a readable checkpoint ({type(exc).__name__})") from None
    if not isinstance(blob, dict) or blob.get("format") != CHECKPOINT_FORMAT:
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


def load_checkpoint(path: str | Path, spec: RoverSpec | None = None) -> Conv1DEnergyModel:
    """A fitted Conv1DEnergyModel from ``path``; ModelFileError if missing, corrupt or for another rover spec."""
    blob = read_checkpoint(path)
    check_spec(path, blob.get("spec_hash"), spec)
    try:
        hp = dict(blob["hyperparameters"])
        hp["widths"] = tuple(hp["widths"])
        model = Conv1DEnergyModel(**hp)
        model._validate()
        from joulepath.models.conv1d import _build_net

        net = _build_net(model.widths, model.fc_units, model.n_extra)
        net.load_state_dict(blob["state_dict"])
        net.eval()
        norm = Normalisation.from_dict(blob["normalisation"])
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise ModelFileError(f"{path}: inconsistent checkpoint ({type(exc).__name__}: {str(exc)[:120]})") from None
    model.net_ = net
    model.normalisation_ = norm
    model.spec_hash_ = blob["spec_hash"]
    model.metadata_ = blob.get("metadata", {})
    model.history_ = blob.get("history", [])
    model.val_metrics_ = model.metadata_.get("metrics")
    model.best_epoch_ = model.metadata_.get("best_epoch")
    model.val_split_ = {str(k): v.numpy().astype(np.int64) for k, v in (blob.get("val_split") or {}).items()}
    model._reset_runtimes()
    return model
