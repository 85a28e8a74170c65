"""Resumable training: the per-epoch resume file beside a checkpoint, the settings it must be resumed with, the lock.

``train --out OUT.ckpt`` (the mean head, each ensemble member, and ``--head gaussian`` alike) writes
``OUT.ckpt.resume`` (`resume_path`) atomically after every finished epoch: a
``torch.save`` of a plain dict (loads with ``weights_only=True``)::

    {"format": "joulepath.conv1d-resume", "version": 1,
     "settings": {...what the run was started with, `training_settings`...},
     "state": {"epoch", "net", "optimizer", "best_loss", "best_epoch", "best_net", "history",
               "torch_rng", "shuffle_rng", "stopped", "seconds"}}

``state`` is a `TrainingState`: everything the training loop carries from one epoch to the next — weights, the
RMSprop state, the early-stopping best (loss, epoch, weights), the loss history, the torch RNG state and the
batch-order generator's state (the gaussian head of ``--head gaussian`` has no early stopping: its best loss is
inf, its best epoch the last, its best weights empty). The other random draws (the numpy generators of the
validation split and of ``--fraction``'s subset) happen once before epoch 1 and depend only on the seed and the
data, which the settings pin, so a resumed fit redraws them identically; Python's ``random`` is not used. A
resumed run therefore ends bit-identical to an uninterrupted one (weights, history), `tests/models/test_resume.py`
checks it after SIGKILLs (`tests/models/test_train_head.py` for the gaussian head).

Rules (`check_resume`): without ``--resume`` an existing resume file is refused (it holds unfinished work); with
``--resume`` its settings must equal the new run's, else one line names each difference. The resume file is
removed once the checkpoint is written; a finished checkpoint of the same settings makes ``--resume`` a no-op.

`output_lock` is an OS lock (``flock``) on ``.OUT.ckpt.lock`` beside the checkpoint — one lock per output file,
not per directory, so two runs into different files of one directory may proceed, while two runs into the same
``--out`` cannot. The kernel drops it when the process dies, so a killed run leaves no stale lock.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.errors import JoulepathError
from joulepath.fileio import DirectoryLock, OutputError, atomic_path

RESUME_FORMAT = "joulepath.conv1d-resume"
RESUME_VERSION = 1

OPTION_NAMES = {
    "data": "--data", "data_sha256": "--data (content)", "n_samples": "--data (samples)", "variant": "--variant",
    "fraction": "--fraction", "epochs": "--epochs", "seed": "--seed", "patience": "--patience",
    "batch_size": "--batch-size", "learning_rate": "--lr", "threads": "--threads", "spec_hash": "rover spec",
    "widths": "widths", "fc_units": "fc_units", "val_fraction": "val_fraction", "head": "--head",
    "warmup": "--warmup", "family_weights": "--family-weight",
}
"""Setting key → the option a user changes it with (for the refusal message)."""

DEFAULTS = {"head": "mean"}
"""Settings a run records only when they differ from these (the mean head's runs predate ``--head``)."""


class ResumeError(JoulepathError):
    """A resume file is in the way (no ``--resume``), unreadable, or was started with other settings."""


@dataclass
class TrainingState:
    """What the Conv1D training loop carries over between epochs, after epoch ``epoch`` has finished.

    Attributes
    ----------
    epoch : int
        Epochs finished (1-based count).
    net, best_net : dict of str → tensor
        Current weights, and the weights of the best validation epoch so far.
    optimizer : dict
        ``torch.optim.RMSprop.state_dict()``.
    best_loss : float
        Lowest validation loss so far (standardised MSE; inf before epoch 1).
    best_epoch : int
    history : list of dict
        ``{"epoch", "train_loss", "val_loss"}`` per finished epoch.
    torch_rng, shuffle_rng : uint8 tensor
        ``torch.get_rng_state()`` and the batch-order ``torch.Generator``'s ``get_state()``.
    stopped : bool
        Early stopping ended the run at ``epoch``.
    seconds : float
        Training time spent so far [s].
    """

    epoch: int
    net: dict[str, Any]
    optimizer: dict[str, Any]
    best_loss: float
    best_epoch: int
    best_net: dict[str, Any]
    history: list[dict[str, float]] = field(default_factory=list)
    torch_rng: Any = None
    shuffle_rng: Any = None
    stopped: bool = False
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"epoch": int(self.epoch), "net": self.net, "optimizer": self.optimizer,
                "best_loss": float(self.best_loss), "best_epoch": int(self.best_epoch), "best_net": self.best_net,
                "history": [dict(h) for h in self.history], "torch_rng": self.torch_rng,
                "shuffle_rng": self.shuffle_rng, "stopped": bool(self.stopped), "seconds": float(self.seconds)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TrainingState:
        return cls(epoch=int(d["epoch"]), net=dict(d["net"]), optimizer=copy.deepcopy(dict(d["optimizer"])),
                   best_loss=float(d["best_loss"]), best_epoch=int(d["best_epoch"]), best_net=dict(d["best_net"]),
                   history=[dict(h) for h in d["history"]], torch_rng=d["torch_rng"], shuffle_rng=d["shuffle_rng"],
                   stopped=bool(d["stopped"]), seconds=float(d["seconds"]))


def restore_training(state: TrainingState, epochs: int, net: Any, optimizer: Any, shuffle: Any) -> None:
    """Load a saved ``state`` into a fresh ``net``, its ``optimizer`` and the ``shuffle`` generator, and the global
    torch RNG (the one restore both training loops share).

    Raises
    ------
    ValueError
        ``state.epoch`` is outside 0 … ``epochs``.
    ResumeError
        The saved weights or optimizer state do not fit this model.
    """
    import torch

    if not 0 <= state.epoch <= int(epochs):
        raise ValueError(f"cannot resume after epoch {state.epoch} of {epochs}")
    try:
        net.load_state_dict(state.net)
        optimizer.load_state_dict(copy.deepcopy(state.optimizer))
        torch.set_rng_state(state.torch_rng)
        shuffle.set_state(state.shuffle_rng)
    except (RuntimeError, KeyError, TypeError, ValueError) as exc:
        raise ResumeError(f"the saved training state does not fit this model ({type(exc).__name__}: "
                          f"{' '.join(str(exc).split())[:160]})") from None


def resume_path(out: str | Path) -> Path:
    """The resume file of checkpoint ``out``: ``OUT.ckpt`` → ``OUT.ckpt.resume`` (same directory)."""
    out = Path(out)
    return out.with_name(out.name + ".resume")


def data_fingerprint(*arrays: np.ndarray) -> str:
    """Hex SHA-256 over the dtype, shape and bytes of each array (the training data's identity)."""
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def write_resume(path: str | Path, settings: Mapping[str, Any], state: TrainingState) -> Path:
    """Atomically replace the resume file ``path`` with ``settings`` and ``state`` (layout: module docstring)."""
    import torch

    path = Path(path)
    blob = {"format": RESUME_FORMAT, "version": RESUME_VERSION, "settings": dict(settings),
            "state": state.to_dict()}
    with atomic_path(path) as tmp:
        torch.save(blob, tmp)
    return path


def read_resume(path: str | Path) -> tuple[dict[str, Any], TrainingState]:
    """``(settings, state)`` of a resume file; ResumeError if it is unreadable or not a joulepath resume file."""
    import torch

    path = Path(path)
    fix = "remove it to start over"
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise ResumeError(f"{path}: not a readable resume file ({type(exc).__name__}); {fix}") from None
    if not isinstance(blob, dict) or blob.get("format") != RESUME_FORMAT:
        raise ResumeError(f"{path}: not a joulepath training resume file; {fix}")
    if blob.get("version") != RESUME_VERSION:
        raise ResumeError(f"{path}: resume file version {blob.get('version')}, this joulepath reads "
                          f"{RESUME_VERSION}; {fix}")
    try:
        return dict(blob["settings"]), TrainingState.from_dict(blob["state"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ResumeError(f"{path}: inconsistent resume file ({type(exc).__name__}: {exc}); {fix}") from None


def settings_diff(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
    """``"--seed 0 then, 1 now"`` for each key of ``new`` whose value differs in ``old`` (in ``new``'s order)."""
    old, new = {**DEFAULTS, **old}, {**DEFAULTS, **new}
    out = []
    for k, v in new.items():
        if k in ("data_sha256",) and old.get(k) != v:
            out.append(f"{OPTION_NAMES[k]} differs")
        elif old.get(k) != v:
            out.append(f"{OPTION_NAMES.get(k, k)} {old.get(k)!r} then, {v!r} now")
    return out


def check_resume(out: str | Path, *, resume: bool | str, settings: Mapping[str, Any]) -> TrainingState | None:
    """The state to resume ``out``'s training from, or None to start at epoch 1.

    ``settings`` may be partial (only the keys known so far, e.g. before the data is read): only those are compared.
    ``resume="matching"`` (for callers that check their own settings, such as ``reproduce --resume``) resumes when
    the settings match and otherwise starts at epoch 1, replacing the resume file, instead of raising.

    Raises
    ------
    ResumeError
        A resume file exists and ``resume`` is false; or it is unreadable, or its settings differ from
        ``settings`` (one line naming each difference).
    """
    rp = resume_path(out)
    if not rp.exists():
        return None
    if not resume:
        raise ResumeError(f"{rp} holds an interrupted training run: pass --resume to continue it, or remove it "
                          "to start over")
    try:
        old, state = read_resume(rp)
    except ResumeError:
        if resume == "matching":
            return None
        raise
    diff = settings_diff(old, settings)
    if diff and resume == "matching":
        return None
    if diff:
        raise ResumeError(f"--resume: {rp} was started with other settings: {'; '.join(diff)} "
                          "(use those, or remove it to start over)")
    return state


_HELD: dict[Path, int] = {}


@contextlib.contextmanager
def output_lock(out: str | Path) -> Iterator[Path]:
    """Hold an exclusive ``flock`` on ``.NAME.lock`` beside ``out`` (re-entrant within one process).

    Raises OutputError ("OUT: another joulepath run is writing it (pid N)") when another process holds it.
    Yields the lock file's path; the (empty) lock file stays, the lock itself dies with the process.
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    key = out.resolve()
    if key in _HELD:
        _HELD[key] += 1
        try:
            yield out.with_name(f".{out.name}.lock")
        finally:
            _HELD[key] -= 1
        return
    lock = DirectoryLock(out.parent)
    lock.NAME = f".{out.name}.lock"  # type: ignore[misc]  # one lock per output file, not per directory
    try:
        lock.__enter__()
    except OutputError:
        try:
            pid = (out.parent / lock.NAME).read_text().strip() or "?"
        except OSError:
            pid = "?"
        raise OutputError(f"{out}: another joulepath run is writing it (pid {pid}); wait for it or choose "
                          "another --out") from None
    _HELD[key] = 1
    try:
        yield out.parent / lock.NAME
    finally:
        del _HELD[key]
        lock.__exit__(None, None, None)
