"""Training orchestration behind ``joulepath train``, ``fit-ramp`` and ``evaluate --val-split-of``.

`train_conv1d` joins datasets, fits a `Conv1DEnergyModel`, records which rows it validated on (per dataset, by
``sample_id``) and writes the checkpoint with its metadata; `train_ensemble` and `train_gaussian_head` do the same,
resumably too, for a deep ensemble and the heteroscedastic head (``train --members K`` / ``--head gaussian``);
`fit_ramp` fits and writes a `RampModel`; `validation_rows` keeps only the rows a checkpoint was validated on.
Nothing here prints: progress goes to the callbacks, and the returned models carry what a caller shows
(``val_metrics_``, ``metadata_``, ``history_``).
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.errors import DatasetError, JoulepathError, ModelFileError
from joulepath.metrics import energy_metrics
from joulepath.models.checkpoint import jsonable
from joulepath.models.conv1d import VARIANTS, Conv1DEnergyModel, ProgressCallback
from joulepath.models.data import DatasetArrays, chord_inclination, load_datasets, unique_names
from joulepath.models.ramp import RampModel
from joulepath.models.resume import (
    ResumeError,
    check_resume,
    data_fingerprint,
    output_lock,
    resume_path,
    write_resume,
)
from joulepath.rover import RoverSpec, default_spec

MIN_SAMPLES = 5
"""Fewest usable samples `train_conv1d` accepts (a 20 % validation split needs at least one row)."""


@dataclass(frozen=True)
class TrainingSet:
    """The usable rows of several datasets, joined in order.

    Attributes
    ----------
    grids : (n, 32, 8) float32
        Wheel-trace grids [m].
    energy_consumed, energy_recovered : (n,) float64
        Targets E_c, E_r [J].
    curvature : (n,) float64 [1/m]
    speed : (n,) float64 [m/s]
    owner : (n,) int64
        Index into ``names`` of each row's dataset.
    sample_id : (n,) int64
        Each row's ``sample_id`` in its dataset.
    names : tuple of str
        Dataset labels, unique (``unique_names``).
    paths : tuple of str
        The dataset directories as given.
    """

    grids: np.ndarray
    energy_consumed: np.ndarray
    energy_recovered: np.ndarray
    curvature: np.ndarray
    speed: np.ndarray
    owner: np.ndarray
    sample_id: np.ndarray
    names: tuple[str, ...]
    paths: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.grids.shape[0])

    def split_ids(self, index: np.ndarray) -> dict[str, np.ndarray]:
        """Dataset label → (m,) int64 ``sample_id`` of the joined rows ``index`` that belong to it."""
        index = np.asarray(index)
        return {name: self.sample_id[index[self.owner[index] == i]] for i, name in enumerate(self.names)}


def join_datasets(sets: Sequence[DatasetArrays]) -> TrainingSet:
    """One `TrainingSet` of ``sets`` (in order); DatasetError when fewer than ``MIN_SAMPLES`` rows are usable."""
    n = sum(len(d) for d in sets)
    if n < MIN_SAMPLES:
        where = ", ".join(str(d.path if d.path is not None else d.name) for d in sets)
        raise DatasetError(f"only {n} usable samples in {where}; collect more")
    return TrainingSet(
        grids=np.concatenate([d.features.grids for d in sets]),
        energy_consumed=np.concatenate([d.energy_consumed for d in sets]),
        energy_recovered=np.concatenate([d.energy_recovered for d in sets]),
        curvature=np.concatenate([d.curvature for d in sets]),
        speed=np.concatenate([d.speed for d in sets]),
        owner=np.concatenate([np.full(len(d), i) for i, d in enumerate(sets)]),
        sample_id=np.concatenate([d.sample_id for d in sets]),
        names=tuple(unique_names([d.name for d in sets])),
        paths=tuple(str(d.path if d.path is not None else d.name) for d in sets),
    )


def family_sample_weight(data: TrainingSet, weights: Mapping[str, float] | Sequence[float] | None) -> np.ndarray | None:
    """(n,) float64 per-row training weights of a mixture from per-dataset weights, or None (unweighted).

    ``weights`` maps dataset labels (``data.names``) to a weight ≥ 0, or lists one weight per dataset in order; a
    dataset a mapping leaves out weighs 1. Each row gets its dataset's weight divided by the dataset's row count
    times the mean row count, so a weight is the share of the loss a *family* gets whatever its size: weights
    (1, 1) give two datasets of 20,000 and 500 rows equal say. JoulepathError for an unknown label, a negative or
    non-finite weight, or a list of the wrong length.
    """
    if weights is None:
        return None
    k = len(data.names)
    if isinstance(weights, Mapping):
        unknown = sorted(set(weights) - set(data.names))
        if unknown:
            raise JoulepathError(f"family weight for {', '.join(unknown)}: no such dataset "
                                 f"(datasets: {', '.join(data.names)})")
        w = np.array([float(weights.get(name, 1.0)) for name in data.names])
    else:
        w = np.asarray([float(v) for v in weights])
        if w.size != k:
            raise JoulepathError(f"{w.size} family weights for {k} datasets; give one per --data")
    if not np.isfinite(w).all() or (w < 0).any() or w.sum() <= 0:
        raise JoulepathError("family weights must be finite, ≥ 0 and not all 0")
    counts = np.bincount(data.owner, minlength=k).astype(np.float64)
    per_row = np.where(counts > 0, w / np.maximum(counts, 1.0), 0.0) * counts.mean()
    return per_row[data.owner]


HEADS = ("mean", "gaussian")
"""Output heads of ``train --head``: ``mean`` (the paper's E_c, E_r; MSE; ``--members K`` makes an ensemble of it)
and ``gaussian`` (`HeteroscedasticConv1D`: means and log-variances, Gaussian NLL, `train_gaussian_head`)."""


def check_train_options(*, variant: str, fraction: float, out: str | Path, resume: bool | str = False,
                        head: str = "mean", members: int = 1, **settings: Any) -> None:
    """Refuse bad `train_conv1d` options before any data is read (JoulepathError / ModelFileError / ResumeError).

    ``head`` must be one of `HEADS`; the gaussian head trains one model at the full training split without early
    stopping, so it refuses ``members`` > 1, ``fraction`` < 1 and a ``patience``. An existing resume file of
    ``out`` is refused without ``resume``; with it, the ``settings`` given here (any of `training_settings`' keys
    but the data's, plus ``warmup`` for the gaussian head) must match the resume file's.
    """
    if variant not in VARIANTS:
        raise JoulepathError(f"--variant must be conv1d or conv1d+, got {variant!r}")
    if not 0.0 < fraction <= 1.0:
        raise JoulepathError(f"--fraction must be in (0, 1], got {fraction}")
    if head not in HEADS:
        raise JoulepathError(f"--head must be {' or '.join(HEADS)}, got {head!r}")
    if head == "gaussian":
        if int(members) > 1:
            raise JoulepathError(f"--head gaussian trains one model with its own variances; --members {members} "
                                 "is for an ensemble of the mean head (drop one of them)")
        if fraction != 1.0:
            raise JoulepathError(f"--head gaussian trains on the whole training split; --fraction {fraction} is "
                                 "for the mean head")
        if settings.get("patience") is not None:
            raise JoulepathError("--head gaussian has no early stopping; drop --patience")
    elif "warmup" in settings:
        raise JoulepathError("--warmup is for --head gaussian (the mean-only epochs before its NLL)")
    check_model_out(out, ".ckpt")
    check_resume(out, resume=resume, settings={"variant": variant, "fraction": fraction, "head": head, **settings})


def training_settings(data: TrainingSet, *, variant: str, fraction: float, epochs: int, seed: int,
                      patience: int | None, batch_size: int, learning_rate: float, threads: int | None,
                      spec_hash: str) -> dict[str, Any]:
    """Everything that decides a training run's result, as recorded in its resume file and checkpoint.

    The data enters by its dataset labels, row count and a SHA-256 of its arrays (not by its paths, so a dataset
    moved or named by another relative path still resumes); ``threads`` is in because torch's sums, and so the
    last bits of the weights, depend on it.
    """
    model = Conv1DEnergyModel()
    return {"data": list(data.names), "n_samples": len(data),
            "data_sha256": data_fingerprint(data.grids, data.energy_consumed, data.energy_recovered, data.curvature,
                                            data.speed, data.owner, data.sample_id),
            "variant": variant, "fraction": float(fraction), "epochs": int(epochs), "seed": int(seed),
            "patience": None if patience is None else int(patience), "batch_size": int(batch_size),
            "learning_rate": float(learning_rate), "threads": None if threads is None else int(threads),
            "spec_hash": spec_hash, "widths": [int(w) for w in model.widths], "fc_units": int(model.fc_units),
            "val_fraction": float(model.val_fraction)}


def _finished(out: Path, settings: dict[str, Any], kind: type = Conv1DEnergyModel) -> Any:
    """The ``kind`` checkpoint at ``out`` when it is readable and was trained with exactly ``settings``, else None."""
    from joulepath.models.ensemble import load_checkpoint_model

    if not out.is_file():
        return None
    try:
        model = Conv1DEnergyModel.load(out) if kind is Conv1DEnergyModel else load_checkpoint_model(out)
    except ModelFileError:
        return None
    if not isinstance(model, kind):
        return None
    return model if (model.metadata_ or {}).get("settings") == jsonable(settings) else None


def check_model_out(out: str | Path, suffix: str) -> None:
    """ModelFileError unless ``out`` ends in ``suffix`` (``.ckpt`` for Conv1D, ``.json`` for RampModel)."""
    what = {".ckpt": "a checkpoint file", ".json": "a RampModel file"}[suffix]
    if Path(out).suffix != suffix:
        raise ModelFileError(f"--out {out}: {what} must end in {suffix}")


def train_conv1d(data: TrainingSet | Sequence[DatasetArrays | str | Path], out: str | Path, *,
                 variant: str = "conv1d", fraction: float = 1.0, epochs: int = 100, seed: int = 0,
                 patience: int | None = None, batch_size: int = 64, learning_rate: float = 1e-4,
                 threads: int | None = 1, spec: RoverSpec | None = None, resume: bool | str = False,
                 callback: ProgressCallback | None = None,
                 family_weights: Mapping[str, float] | Sequence[float] | None = None,
                 split_seed: int | None = None) -> Conv1DEnergyModel:
    """Train a Conv1D model on datasets and write its checkpoint to ``out`` (``.ckpt``).

    Parameters
    ----------
    data : TrainingSet, or sequence of DatasetArrays or dataset directories
        Directories are read with ``load_datasets`` (features cached next to each).
    out : path
        Checkpoint to write; it records the hyperparameters, validation metrics, the datasets, the validation
        rows' sample ids per dataset (for ``evaluate --val-split-of``) and the run's date and duration.
    variant, fraction, epochs, seed, patience, batch_size, learning_rate, threads
        As `Conv1DEnergyModel` (``fraction`` is its ``train_fraction``; ``threads`` its ``num_threads``).
    spec : RoverSpec, optional
        The rover the data was collected for (default: the default spec); its hash goes in the checkpoint.
    resume : bool or "matching"
        Continue an interrupted run from its resume file ``OUT.resume`` (`joulepath.models.resume`): the result is
        bit-identical to an uninterrupted run. Without a resume file the run starts at epoch 1, unless ``out``
        already holds the finished checkpoint of these same settings, which is then returned as it is
        (``resumed_`` = "finished"). Without ``resume``, an existing resume file is refused (ResumeError); with
        True, one of other settings is refused; with "matching", one of other settings is replaced.
    callback : callable, optional
        ``callback(epoch, train_loss, val_loss)`` after each epoch.
    family_weights : mapping of dataset label → float, or one float per dataset, optional
        Per-family weights of a training mixture (`family_sample_weight`: a family's share of the loss whatever
        its row count); recorded in the checkpoint's settings. None: every row weighs the same (the paper).
    split_seed : int, optional
        Seed of the train/validation split instead of ``seed`` (`train_ensemble`'s members share one split).

    Every finished epoch is saved to ``OUT.resume`` (atomically); the file is removed once the checkpoint is
    written. The checkpoint itself is written atomically. A lock beside ``out`` (`output_lock`) refuses a second
    run into the same ``out`` while this one runs (OutputError).

    Returns
    -------
    Conv1DEnergyModel
        Fitted, with ``metadata_`` (what the checkpoint holds), ``val_split_`` and ``resumed_`` (None, the
        epoch it resumed after, or "finished") set.
    """
    check_model_out(out, ".ckpt")
    out = Path(out)
    with output_lock(out):
        check_train_options(variant=variant, fraction=fraction, out=out, resume=resume)
        spec = spec or default_spec()
        if not isinstance(data, TrainingSet):
            data = join_datasets([d if isinstance(d, DatasetArrays) else load_datasets([d], spec=spec)[0]
                                  for d in data])
        settings = training_settings(data, variant=variant, fraction=fraction, epochs=epochs, seed=seed,
                                     patience=patience, batch_size=batch_size, learning_rate=learning_rate,
                                     threads=threads, spec_hash=spec.hash)
        row_weight = family_sample_weight(data, family_weights)
        if row_weight is not None:
            given = (family_weights if isinstance(family_weights, Mapping)
                     else dict(zip(data.names, family_weights, strict=True)))  # type: ignore[arg-type]
            settings["family_weights"] = {name: float(given.get(name, 1.0)) for name in data.names}
        if split_seed is not None:
            settings["split_seed"] = int(split_seed)
        state = check_resume(out, resume=resume, settings=settings)
        if resume and state is None:
            done = _finished(out, settings)
            if done is not None:
                done.resumed_ = "finished"
                return done
        rpath = resume_path(out)
        model = Conv1DEnergyModel(variant=variant, epochs=epochs, batch_size=batch_size,
                                  learning_rate=learning_rate, train_fraction=fraction, seed=seed, patience=patience,
                                  num_threads=threads, split_seed=split_seed)
        try:
            model.fit(data.grids, data.energy_consumed, data.energy_recovered, curvature=data.curvature,
                      speed=data.speed, callback=callback, state=state,
                      on_epoch=lambda s: write_resume(rpath, settings, s), sample_weight=row_weight)
        except ResumeError as exc:
            raise ResumeError(f"{rpath}: {exc}; remove it to start over") from None
        meta: dict[str, Any] = {
            "data": list(data.paths), "datasets": list(data.names), "n_samples": int(model.n_train_ + model.n_val_),
            "n_available": len(data), "fraction": fraction, "epochs": epochs, "epochs_run": len(model.history_),
            "seed": seed, "patience": patience, "metrics": model.val_metrics_, "n_train": model.n_train_,
            "n_val": model.n_val_, "train_seconds": round(model.train_seconds_, 2),
            "resumed_after_epoch": None if state is None else state.epoch,
            "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"), "settings": settings,
        }
        split = data.split_ids(model.val_index_)
        model.save(out, metadata=meta, spec_hash=spec.hash, val_split=split)
        rpath.unlink(missing_ok=True)
    model.metadata_ = {**meta, "best_epoch": model.best_epoch_}
    model.val_split_ = split
    model.spec_hash_ = spec.hash
    model.resumed_ = None if state is None else state.epoch
    return model


def member_path(out: str | Path, k: int) -> Path:
    """Checkpoint of member ``k`` of the ensemble written to ``out``: ``OUT.member<k>.ckpt`` beside it."""
    out = Path(out)
    return out.with_name(f"{out.stem}.member{k}.ckpt")


def train_ensemble(data: TrainingSet | Sequence[DatasetArrays | str | Path], out: str | Path, *, members: int = 5,
                   seed: int = 0, resume: bool | str = False, spec: RoverSpec | None = None,
                   callback: ProgressCallback | None = None, **options: Any) -> Any:
    """Train a `Conv1DEnsemble` of ``members`` Conv1D models and write it to ``out`` (``.ckpt``).

    Member k is an ordinary `train_conv1d` run into `member_path` (``seed + k``, the split of ``seed``), so each one
    is resumable on its own, and a finished member is reused by a run with ``resume``; the variance calibration is
    then fitted on their shared validation split and the ensemble written atomically (`save_uncertain`).
    ``options`` are `train_conv1d`'s (variant, fraction, epochs, learning_rate, family_weights, …).
    ``callback(epoch, train_loss, val_loss)`` sees every member's epochs in turn.
    """
    from joulepath.models.ensemble import Conv1DEnsemble, save_uncertain

    check_model_out(out, ".ckpt")
    if int(members) < 2:
        raise JoulepathError(f"--members must be at least 2 for an ensemble, got {members}")
    spec = spec or default_spec()
    if not isinstance(data, TrainingSet):
        data = join_datasets([d if isinstance(d, DatasetArrays) else load_datasets([d], spec=spec)[0] for d in data])
    fitted = [train_conv1d(data, member_path(out, k), seed=int(seed) + k, split_seed=int(seed), resume=resume,
                           spec=spec, callback=callback, **options) for k in range(int(members))]
    split = fitted[0].val_split_
    rows = np.flatnonzero(np.concatenate([np.isin(data.sample_id[data.owner == i], split.get(name, []))
                                          for i, name in enumerate(data.names)]))
    ens = Conv1DEnsemble.from_members(fitted, data.grids, data.energy_consumed, data.energy_recovered, rows,
                                      curvature=data.curvature, speed=data.speed, seed=int(seed))
    meta = {**{k: v for k, v in fitted[0].metadata_.items() if k not in ("metrics", "settings")},
            "members": [str(member_path(out, k)) for k in range(int(members))],
            "calibration": {k: [c.a, c.b] for k, c in ens.calibration_.items()},
            "val_split": {k: [int(i) for i in v] for k, v in split.items()}}
    save_uncertain(ens, out, metadata=meta, spec_hash=spec.hash)
    ens.metadata_ = meta
    return ens


def train_gaussian_head(data: TrainingSet | Sequence[DatasetArrays | str | Path], out: str | Path, *,
                        variant: str = "conv1d", epochs: int = 100, seed: int = 0, batch_size: int = 64,
                        learning_rate: float = 1e-4, threads: int | None = 1, warmup: int = 10,
                        spec: RoverSpec | None = None, resume: bool | str = False,
                        callback: ProgressCallback | None = None,
                        family_weights: Mapping[str, float] | Sequence[float] | None = None) -> Any:
    """Train a `HeteroscedasticConv1D` (``train --head gaussian``) and write it to ``out`` (``.ckpt``).

    The same machinery as `train_conv1d`: ``data`` (datasets joined in order), ``family_weights`` (a mixture's
    per-family loss shares), the ``output_lock``, and every finished epoch saved atomically to ``OUT.resume``, so
    a killed run continued with ``resume`` ends bit-identical to an uninterrupted one (``resume`` as in
    `train_conv1d`: True refuses a resume file of other settings, "matching" replaces it; a finished checkpoint of
    these settings is returned as it is, ``resumed_ = "finished"``). ``warmup`` is the model's mean-only epochs.
    The checkpoint (`save_uncertain`, atomic) holds the settings, validation metrics and per-dataset validation
    sample ids (for ``evaluate --val-split-of``) in its metadata; `load_model` reads it.

    Returns
    -------
    HeteroscedasticConv1D
        Fitted, with ``metadata_``, ``val_split_``, ``spec_hash_`` and ``resumed_`` (None, the epoch it resumed
        after, or "finished").
    """
    from joulepath.models.ensemble import HeteroscedasticConv1D, save_uncertain

    check_model_out(out, ".ckpt")
    out = Path(out)
    with output_lock(out):
        check_train_options(variant=variant, fraction=1.0, out=out, resume=resume, head="gaussian",
                            warmup=int(warmup))
        spec = spec or default_spec()
        if not isinstance(data, TrainingSet):
            data = join_datasets([d if isinstance(d, DatasetArrays) else load_datasets([d], spec=spec)[0]
                                  for d in data])
        settings = training_settings(data, variant=variant, fraction=1.0, epochs=epochs, seed=seed, patience=None,
                                     batch_size=batch_size, learning_rate=learning_rate, threads=threads,
                                     spec_hash=spec.hash)
        settings.update(head="gaussian", warmup=int(warmup))
        row_weight = family_sample_weight(data, family_weights)
        if row_weight is not None:
            given = (family_weights if isinstance(family_weights, Mapping)
                     else dict(zip(data.names, family_weights, strict=True)))  # type: ignore[arg-type]
            settings["family_weights"] = {name: float(given.get(name, 1.0)) for name in data.names}
        state = check_resume(out, resume=resume, settings=settings)
        if resume and state is None:
            done = _finished(out, settings, HeteroscedasticConv1D)
            if done is not None:
                done.resumed_ = "finished"
                return done
        rpath = resume_path(out)
        model = HeteroscedasticConv1D(variant=variant, epochs=epochs, batch_size=batch_size,
                                      learning_rate=learning_rate, seed=seed, num_threads=threads, warmup=warmup)
        try:
            model.fit(data.grids, data.energy_consumed, data.energy_recovered, curvature=data.curvature,
                      speed=data.speed, sample_weight=row_weight, callback=callback, state=state,
                      on_epoch=lambda s: write_resume(rpath, settings, s))
        except ResumeError as exc:
            raise ResumeError(f"{rpath}: {exc}; remove it to start over") from None
        split = data.split_ids(model.val_index_)
        meta: dict[str, Any] = {
            "data": list(data.paths), "datasets": list(data.names), "n_samples": len(data), "n_available": len(data),
            "head": "gaussian", "epochs": epochs, "epochs_run": len(model.history_), "warmup": int(warmup),
            "seed": seed, "metrics": model.val_metrics_, "n_train": model.n_train_, "n_val": model.n_val_,
            "train_seconds": round(model.train_seconds_, 2),
            "resumed_after_epoch": None if state is None else state.epoch,
            "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"), "settings": settings,
            "calibration": {k: [c.a, c.b] for k, c in model.calibration_.items()},
            "history": model.history_, "val_split": {k: [int(i) for i in v] for k, v in split.items()},
        }
        save_uncertain(model, out, metadata=meta, spec_hash=spec.hash)
        rpath.unlink(missing_ok=True)
    model.metadata_ = jsonable(meta)
    model.val_split_ = split
    model.spec_hash_ = spec.hash
    model.resumed_ = None if state is None else state.epoch
    return model


def fit_ramp(data: DatasetArrays | str | Path, out: str | Path) -> RampModel:
    """Fit a `RampModel` (coefficients and the planner's heuristic G_up, G_down, β) on ramps data; write ``out``.

    Returns the fitted model; ``metadata_["metrics"]`` holds its Table I metrics on ``data`` itself.
    """
    check_model_out(out, ".json")
    d = data if isinstance(data, DatasetArrays) else load_datasets([data])[0]
    f = d.features
    model = RampModel(spec=d.spec, lattice=d.lattice).fit(f.pitch, f.roll, d.curvature, d.energy_consumed,
                                                        d.energy_recovered, d.speed)
    theta, dist = chord_inclination(d)
    model.fit_heuristic(theta, dist, d.energy_consumed - d.energy_recovered)
    p = model.predict_arrays(f.pitch, f.roll, d.curvature, d.speed)
    m = energy_metrics(d.energy_consumed, d.energy_recovered, p.energy_consumed, p.energy_recovered)
    meta = {"data": str(d.path if d.path is not None else d.name), "metrics": m,
            "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")}
    model.save(out, metadata=meta)
    model.metadata_ = model.to_dict(meta)["metadata"]
    return model


def validation_rows(sets: Sequence[DatasetArrays], checkpoint: str | Path | Any) -> list[DatasetArrays]:
    """``sets`` with every dataset the checkpoint trained on cut to its validation rows, renamed ``"<name> (val)"``.

    ``checkpoint`` is any joulepath ``.ckpt`` (a Conv1D, an ensemble of `train_ensemble`, a gaussian head of
    `train_gaussian_head`) or a loaded model with ``val_split_``. Datasets are matched by name
    (``DatasetArrays.name``, as the training recorded them); others pass unchanged.

    Raises
    ------
    DatasetError
        None of ``sets`` was used to train the checkpoint.
    ModelFileError
        The checkpoint is missing, corrupt or for another rover spec.
    """
    from joulepath.models.ensemble import load_checkpoint_model

    model = checkpoint if hasattr(checkpoint, "predict") else load_checkpoint_model(checkpoint)
    split = getattr(model, "val_split_", {}) or {}
    out = []
    for d in sets:
        if d.name in split:
            v = d.take(np.flatnonzero(np.isin(d.sample_id, split[d.name])))
            v.name = f"{d.name} (val)"
            out.append(v)
        else:
            out.append(d)
    if not any(d.name in split for d in sets):
        raise DatasetError(f"--val-split-of {checkpoint}: none of the datasets was used to train it "
                           f"(it holds {', '.join(split) or 'no split'})")
    return out
