"""`Conv1DEnergyModel`: the paper's 1-D convolutional energy estimator (section III-B), in PyTorch.

The input is the 32×8 wheel-trace grid of an edge: its 32 rows (6.25 cm steps of arc length, in the order the
robot meets them) are the *time* axis of the 1-D convolutions and its 8 columns (two lateral bands of 4 cells)
are the *channels*. The network (`joulepath.models.nets.build_net`) is the paper's, layer for layer::

    (n, 8, 32) ─ Conv1d k2 'same' ─ ReLU ─ Conv1d k2 'same' ─ ReLU ─ MaxPool 2 ─►  (n, w1, 16)
               ─ Conv1d k3 valid  ─ ReLU ─ Conv1d k3 valid  ─ ReLU ─ MaxPool 2 ─►  (n, w2,  6)   (16→14→12→6)
               ─ Conv1d k3 valid  ─ ReLU ─ Conv1d k3 valid  ─ ReLU ─ MaxPool 2 ─►  (n, w3,  1)   (6→4→2→1)
               ─ flatten (n, w3) [─ concat (curvature, speed) for ``conv1d+``] ─ FC 128 ReLU ─ FC 2 ─► (E_c, E_r)

Widths ``w1-w2-w3`` default to 32-64-128 (the paper gives none). Normalisation lives with the weights:

* input: one global scalar mean and standard deviation over every cell of the training grids,
  ``x' = (z − μ_z) / σ_z``. A single scalar (not per-grid, not per-column) keeps the absolute relief the energy
  depends on — the climb between the first and last rows, the height of a bump, the difference between the left
  and right bands — in physical proportion, and the grids are already relative to the start pose's ground height.
* extra inputs of ``conv1d+``: per-feature mean and standard deviation of curvature [1/m] and speed [m/s].
* output: per-target mean and standard deviation of (E_c, E_r) [J]; the network regresses the standardised
  targets with MSE. Predictions are de-standardised and clipped to ≥ 0.
"""

from __future__ import annotations

import contextlib
import copy
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from joulepath.errors import ModelFileError
from joulepath.features.grid import GRID_COLS, GRID_ROWS
from joulepath.metrics import energy_metrics
from joulepath.models.base import EnergyPrediction, bounded
from joulepath.models.checkpoint import check_spec, read_checkpoint, write_checkpoint
from joulepath.models.nets import build_net

if TYPE_CHECKING:

    from joulepath.features.edges import EdgeBatch
    from joulepath.models.resume import TrainingState

VARIANTS = ("conv1d", "conv1d+")
SMALL_BATCH = 64
"""Batches of at most this many edges take the small-batch runtime (see ``Conv1DEnergyModel.runtime``)."""
SMALL_BATCH_RUNTIME = "numpy"
"""Fastest runtime for the planner's 9-edge batches on this CPU (``benchmarks/train.py``; docs/models.md)."""

ProgressCallback = Callable[[int, float, float], None]
"""``callback(epoch, train_loss, val_loss)`` after every epoch (epoch counts from 1; losses are standardised MSE)."""


@dataclass(frozen=True)
class Normalisation:
    """Standardisation constants stored with the weights.

    Attributes
    ----------
    x_mean, x_std : float
        Global mean and standard deviation of the training grid cells [m].
    extra_mean, extra_std : (k,) float
        Of the extra inputs (curvature [1/m], speed [m/s]); k = 0 for ``conv1d``.
    y_mean, y_std : (2,) float
        Of the targets (E_c, E_r) [J].
    """

    x_mean: float
    x_std: float
    extra_mean: tuple[float, ...]
    extra_std: tuple[float, ...]
    y_mean: tuple[float, float]
    y_std: tuple[float, float]

    def to_dict(self) -> dict[str, Any]:
        return {"x_mean": self.x_mean, "x_std": self.x_std, "extra_mean": list(self.extra_mean),
                "extra_std": list(self.extra_std), "y_mean": list(self.y_mean), "y_std": list(self.y_std)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Normalisation:
        return cls(float(d["x_mean"]), float(d["x_std"]), tuple(float(v) for v in d["extra_mean"]),
                   tuple(float(v) for v in d["extra_std"]), tuple(float(v) for v in d["y_mean"]),  # type: ignore[arg-type]
                   tuple(float(v) for v in d["y_std"]))  # type: ignore[arg-type]


def _safe_std(a: np.ndarray, axis: int | None = None) -> np.ndarray:
    s = np.std(a, axis=axis, dtype=np.float64)
    return np.where(s > 1e-9, s, 1.0)


@contextlib.contextmanager
def _torch_threads(n: int | None) -> Iterator[None]:
    import torch

    if n is None:
        yield
        return
    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def _check_grids(grids: np.ndarray) -> np.ndarray:
    g = np.asarray(grids, dtype=np.float32)
    if g.ndim != 3 or g.shape[1:] != (GRID_ROWS, GRID_COLS):
        raise ValueError(f"grids must have shape (n, {GRID_ROWS}, {GRID_COLS}), got {g.shape}")
    # Cells the features could not fill (no points at all, off the map) read as the reference level.
    return np.nan_to_num(g, nan=0.0, posinf=0.0, neginf=0.0)


class Conv1DEnergyModel:
    """The paper's Conv1D energy model (``variant="conv1d"``) or its ``conv1d+`` variant with curvature and speed.

    scikit-learn style: hyperparameters only here, ``fit`` returns ``self``, learned state ends in ``_``.

    Parameters
    ----------
    variant : {"conv1d", "conv1d+"}
        ``conv1d+`` concatenates (curvature [1/m], speed [m/s]) to the flattened convolution output.
    widths : (3,) int
        Channels of the three convolution stacks (paper: not given; default 32-64-128).
    fc_units : int
        Units of the hidden fully connected layer (paper: 128).
    epochs, batch_size, learning_rate : int, int, float
        Paper: 100, 64, 1e-4 (RMSprop, MSE).
    val_fraction : float
        Random validation split (paper: 0.2).
    train_fraction : float
        Train on this random fraction of the training split only (the paper's "25 %" model). The split itself
        depends only on ``seed`` and n, so models of different fractions with one seed share the validation set.
    seed : int
        Seeds the split, the initial weights and the batch order: same seed, same data, same threads → same weights.
    split_seed : int or None
        Seeds the train/validation split instead of ``seed`` (the members of a `Conv1DEnsemble` share one split
        and differ in their initial weights and batch order); None: ``seed``.
    patience : int or None
        Early stopping: stop when the validation loss has not improved for this many epochs and keep the best
        epoch's weights. None (the paper's setting) trains all epochs and keeps the last.
    num_threads : int or None
        Torch threads used while fitting (1 keeps training bit-for-bit reproducible and polite on shared CPUs).
    runtime : {"auto", "torch", "numpy", "onnxruntime"}
        Forward path of ``predict``. ``auto`` runs batches of ≤ ``SMALL_BATCH`` edges on the small-batch runtime
        measured fastest on this CPU (``SMALL_BATCH_RUNTIME``) and larger ones in ``torch.inference_mode``.
    """

    def __init__(self, variant: str = "conv1d", widths: tuple[int, int, int] = (32, 64, 128), fc_units: int = 128,
                 epochs: int = 100, batch_size: int = 64, learning_rate: float = 1e-4, val_fraction: float = 0.2,
                 train_fraction: float = 1.0, seed: int = 0, patience: int | None = None, num_threads: int | None = 1,
                 runtime: str = "auto", split_seed: int | None = None) -> None:
        self.variant = variant
        self.widths = widths
        self.fc_units = fc_units
        self.epochs = epochs
        self.batch_size = batch_size
        self.learning_rate = learning_rate
        self.val_fraction = val_fraction
        self.train_fraction = train_fraction
        self.seed = seed
        self.patience = patience
        self.num_threads = num_threads
        self.runtime = runtime
        self.split_seed = split_seed

    # ------------------------------------------------------------------ properties
    @property
    def name(self) -> str:
        return self.variant

    @property
    def n_extra(self) -> int:
        return 2 if self.variant == "conv1d+" else 0

    def get_params(self) -> dict[str, Any]:
        """Hyperparameters (JSON-able)."""
        return {"variant": self.variant, "widths": [int(w) for w in self.widths], "fc_units": int(self.fc_units),
                "epochs": int(self.epochs), "batch_size": int(self.batch_size),
                "learning_rate": float(self.learning_rate), "val_fraction": float(self.val_fraction),
                "train_fraction": float(self.train_fraction),
                "seed": int(self.seed), "patience": None if self.patience is None else int(self.patience),
                "num_threads": self.num_threads, "runtime": self.runtime,
                "split_seed": None if self.split_seed is None else int(self.split_seed)}

    def _validate(self) -> None:
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {self.variant!r}")
        if len(tuple(self.widths)) != 3:
            raise ValueError(f"widths must have 3 entries, got {self.widths!r}")
        if self.runtime not in ("auto", "torch", "numpy", "onnxruntime"):
            raise ValueError(f"unknown runtime {self.runtime!r}")

    def _extra(self, n: int, curvature: np.ndarray | None, speed: np.ndarray | None) -> np.ndarray:
        if not self.n_extra:
            return np.zeros((n, 0), dtype=np.float32)
        if curvature is None:
            raise ValueError("conv1d+ needs the curvature of each edge")
        k = np.broadcast_to(np.asarray(curvature, dtype=np.float64), (n,))
        if speed is None:
            from joulepath.rover import default_spec

            speed = default_spec().control.speed
        v = np.broadcast_to(np.asarray(speed, dtype=np.float64), (n,))
        return np.stack([k, v], axis=1).astype(np.float32)

    # ------------------------------------------------------------------ training
    def fit(self, grids: np.ndarray, energy_consumed: np.ndarray, energy_recovered: np.ndarray, *,
            curvature: np.ndarray | None = None, speed: np.ndarray | None = None,
            callback: ProgressCallback | None = None, state: TrainingState | None = None,
            on_epoch: Callable[[TrainingState], None] | None = None,
            sample_weight: np.ndarray | None = None) -> Conv1DEnergyModel:
        """Train on n edges (MSE on standardised targets, RMSprop, random train/validation split).

        Parameters
        ----------
        grids : (n, 32, 8) float
            Wheel-trace grids [m].
        energy_consumed, energy_recovered : (n,) float
            Targets E_c, E_r [J].
        curvature, speed : (n,) float, optional
            Extra inputs of ``conv1d+`` [1/m], [m/s] (speed defaults to the rover spec's).
        callback : callable, optional
            ``callback(epoch, train_loss, val_loss)`` after each epoch.
        state : TrainingState, optional
            Continue after ``state.epoch`` from a state ``on_epoch`` was given by a fit with the same
            hyperparameters on the same data; the result is bit-identical to an uninterrupted fit. A state that
            does not fit the network or optimiser raises `joulepath.models.resume.ResumeError`.
        on_epoch : callable, optional
            ``on_epoch(state)`` after each epoch (after ``callback``), with a copy of everything needed to resume
            (`joulepath.models.resume.TrainingState`), e.g. to write it to a resume file.
        sample_weight : (n,) float ≥ 0, optional
            Weight of each sample in the training loss (per-family weights of a training mixture): the loss of a
            mini-batch is Σ wᵢ·MSEᵢ / Σ wᵢ. The validation loss and metrics stay unweighted. None: plain MSE.
        """
        import torch

        from joulepath.models.resume import TrainingState

        self._validate()
        x = _check_grids(grids)
        n = x.shape[0]
        y = np.stack([np.asarray(energy_consumed, np.float64), np.asarray(energy_recovered, np.float64)], axis=1)
        if y.shape != (n, 2) or not np.isfinite(y).all():
            raise ValueError(f"need {n} finite energy_consumed and energy_recovered values")
        e = self._extra(n, curvature, speed)
        w_all = None
        if sample_weight is not None:
            w_all = np.asarray(sample_weight, dtype=np.float64).reshape(-1)
            if w_all.shape != (n,) or not np.isfinite(w_all).all() or (w_all < 0).any() or w_all.sum() <= 0:
                raise ValueError(f"sample_weight must be {n} finite values ≥ 0, not all 0")
        rng = np.random.default_rng(self.seed if self.split_seed is None else self.split_seed)
        perm = rng.permutation(n)
        n_val = int(round(self.val_fraction * n))
        if n_val < 1 or n - n_val < 1:
            raise ValueError(f"{n} samples are too few for a {self.val_fraction:.0%} validation split")
        val_idx, train_idx = np.sort(perm[:n_val]), np.sort(perm[n_val:])
        if not 0.0 < self.train_fraction <= 1.0:
            raise ValueError(f"train_fraction must be in (0, 1], got {self.train_fraction}")
        if self.train_fraction < 1.0:
            keep = max(int(round(self.train_fraction * train_idx.size)), 1)
            sub = np.random.default_rng([self.seed, 1]).permutation(train_idx.size)[:keep]
            train_idx = np.sort(train_idx[sub])

        xt = x[train_idx]
        norm = Normalisation(
            x_mean=float(xt.mean(dtype=np.float64)), x_std=float(_safe_std(xt)),
            extra_mean=tuple(float(v) for v in e[train_idx].mean(axis=0, dtype=np.float64)),
            extra_std=tuple(float(v) for v in _safe_std(e[train_idx], axis=0)),
            y_mean=tuple(float(v) for v in y[train_idx].mean(axis=0)),  # type: ignore[arg-type]
            y_std=tuple(float(v) for v in _safe_std(y[train_idx], axis=0)),  # type: ignore[arg-type]
        )
        xn, en, yn = self._standardise(x, norm), self._standardise_extra(e, norm), self._standardise_y(y, norm)
        X, E, Y = torch.from_numpy(xn), torch.from_numpy(en), torch.from_numpy(yn)
        W = None if w_all is None else torch.from_numpy((w_all / w_all[train_idx].mean()).astype(np.float32))
        tr, va = torch.from_numpy(train_idx), torch.from_numpy(val_idx)

        history: list[dict[str, float]] = []
        t0 = time.perf_counter()
        with _torch_threads(self.num_threads), torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            net = build_net(tuple(int(w) for w in self.widths), int(self.fc_units), self.n_extra,  # type: ignore[arg-type]
                            GRID_COLS)
            opt = torch.optim.RMSprop(net.parameters(), lr=self.learning_rate)
            loss_fn = torch.nn.MSELoss()
            gen = torch.Generator().manual_seed(self.seed)
            best = (math.inf, 0, copy.deepcopy(net.state_dict()))
            first, stopped, spent = 1, False, 0.0
            if state is not None:
                from joulepath.models.resume import restore_training

                restore_training(state, int(self.epochs), net, opt, gen)
                best = (state.best_loss, state.best_epoch, copy.deepcopy(state.best_net))
                history = [dict(h) for h in state.history]
                first, stopped, spent = state.epoch + 1, state.stopped, state.seconds
            for epoch in range(first, int(self.epochs) + 1):
                if stopped:
                    break
                net.train()
                order = tr[torch.randperm(tr.numel(), generator=gen)]
                total = 0.0
                for i in range(0, order.numel(), int(self.batch_size)):
                    b = order[i:i + int(self.batch_size)]
                    opt.zero_grad(set_to_none=True)
                    if W is None:
                        loss = loss_fn(net(X[b], E[b]), Y[b])
                    else:
                        wb = W[b]
                        loss = (wb * ((net(X[b], E[b]) - Y[b]) ** 2).mean(dim=1)).sum() / wb.sum().clamp_min(1e-12)
                    loss.backward()
                    opt.step()
                    total += float(loss.detach()) * b.numel()
                train_loss = total / tr.numel()
                net.eval()
                with torch.inference_mode():
                    val_loss = sum(float(((net(X[b], E[b]) - Y[b]) ** 2).sum()) for b in va.split(4096))
                val_loss /= 2 * va.numel()
                history.append({"epoch": epoch, "train_loss": train_loss, "val_loss": val_loss})
                if callback is not None:
                    callback(epoch, train_loss, val_loss)
                if val_loss < best[0]:
                    best = (val_loss, epoch, copy.deepcopy(net.state_dict()))
                elif self.patience is not None and epoch - best[1] >= int(self.patience):
                    stopped = True
                if on_epoch is not None:
                    on_epoch(TrainingState(
                        epoch=epoch, net=copy.deepcopy(net.state_dict()), optimizer=copy.deepcopy(opt.state_dict()),
                        best_loss=best[0], best_epoch=best[1], best_net=copy.deepcopy(best[2]),
                        history=[dict(h) for h in history], torch_rng=torch.get_rng_state(),
                        shuffle_rng=gen.get_state(), stopped=stopped, seconds=spent + time.perf_counter() - t0))
            if self.patience is not None:
                net.load_state_dict(best[2])
                self.best_epoch_ = best[1]
            else:
                self.best_epoch_ = len(history)
        net.eval()
        self.net_ = net
        self.normalisation_ = norm
        self.history_ = history
        self.train_seconds_ = spent + time.perf_counter() - t0
        self.n_train_ = int(train_idx.size)
        self.n_val_ = int(val_idx.size)
        self.train_index_ = train_idx
        self.val_index_ = val_idx
        self._reset_runtimes()
        p = self.predict_grids(x[val_idx], curvature=e[val_idx, 0] if self.n_extra else None,
                               speed=e[val_idx, 1] if self.n_extra else None)
        self.val_metrics_ = energy_metrics(y[val_idx, 0], y[val_idx, 1], p.energy_consumed, p.energy_recovered)
        return self

    @staticmethod
    def _standardise(x: np.ndarray, norm: Normalisation) -> np.ndarray:
        """(n, 32, 8) grids → (n, 8, 32) standardised float32 (channels = columns, time = rows)."""
        xn = (x.astype(np.float64) - norm.x_mean) / norm.x_std
        return np.ascontiguousarray(xn.transpose(0, 2, 1), dtype=np.float32)

    @staticmethod
    def _standardise_extra(e: np.ndarray, norm: Normalisation) -> np.ndarray:
        if e.shape[1] == 0:
            return np.zeros((e.shape[0], 0), dtype=np.float32)
        return ((e - np.asarray(norm.extra_mean)) / np.asarray(norm.extra_std)).astype(np.float32)

    @staticmethod
    def _standardise_y(y: np.ndarray, norm: Normalisation) -> np.ndarray:
        return ((y - np.asarray(norm.y_mean)) / np.asarray(norm.y_std)).astype(np.float32)

    # ------------------------------------------------------------------ prediction
    def _check_fitted(self) -> None:
        if not hasattr(self, "net_"):
            raise RuntimeError("Conv1DEnergyModel is not fitted: call fit() or Conv1DEnergyModel.load()")

    def _reset_runtimes(self) -> None:
        self._numpy_net: NumpyConv1D | None = None
        self._ort_session: Any = None

    def predict(self, edges: EdgeBatch) -> EnergyPrediction:
        """(E_c, E_r) [J] of the edges, from their wheel-trace grids (and curvatures for ``conv1d+``).

        The net energy is never below the physics floor (`joulepath.models.base.bounded`: the shortfall is added
        to E_c); `predict_grids` gives the network's own output.
        """
        if len(edges) == 0:
            return EnergyPrediction(np.zeros(0), np.zeros(0))
        curv = edges.curvatures if self.n_extra else None
        speed = edges.spec.control.speed if self.n_extra else None
        return bounded(self.predict_grids(edges.features.grids, curvature=curv, speed=speed), edges)

    def predict_grids(self, grids: np.ndarray, *, curvature: np.ndarray | None = None,
                      speed: np.ndarray | float | None = None, runtime: str | None = None) -> EnergyPrediction:
        """(E_c, E_r) [J] of n grids (n, 32, 8) [m]; ``runtime`` overrides the model's."""
        self._check_fitted()
        x = _check_grids(grids)
        n = x.shape[0]
        e = self._extra(n, curvature, speed)
        rt = runtime or self.runtime
        if rt == "auto":
            rt = SMALL_BATCH_RUNTIME if n <= SMALL_BATCH else "torch"
        if rt == "numpy":
            y = self.numpy_net.forward(x, e)
        elif rt == "onnxruntime":
            y = self._ort_forward(x, e)
        elif rt == "torch":
            y = self._torch_forward(x, e)
        else:
            raise ValueError(f"unknown runtime {rt!r}")
        y = np.maximum(y.astype(np.float64), 0.0)
        return EnergyPrediction(y[:, 0].copy(), y[:, 1].copy())

    def _torch_forward(self, x: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Physical (n, 2) output before clipping, through torch.inference_mode."""
        import torch

        norm = self.normalisation_
        xn = torch.from_numpy(self._standardise(x, norm))
        en = torch.from_numpy(self._standardise_extra(e, norm))
        with torch.inference_mode():
            out = np.concatenate([self.net_(xb, eb).numpy() for xb, eb in zip(xn.split(8192), en.split(8192),
                                                                                strict=True)])
        return out.astype(np.float64) * np.asarray(norm.y_std) + np.asarray(norm.y_mean)

    @property
    def numpy_net(self) -> NumpyConv1D:
        """The numpy forward path (built from the weights once, cached)."""
        self._check_fitted()
        if getattr(self, "_numpy_net", None) is None:
            self._numpy_net = NumpyConv1D.from_model(self)
        return self._numpy_net  # type: ignore[return-value]

    def _ort_forward(self, x: np.ndarray, e: np.ndarray) -> np.ndarray:
        if getattr(self, "_ort_session", None) is None:
            from joulepath.models.onnx import ort_session, to_onnx

            self._ort_session = ort_session(to_onnx(self).SerializeToString())
        feeds = {"grids": x}
        if self.n_extra:
            feeds["extra"] = e
        return self._ort_session.run(None, feeds)[0].astype(np.float64)  # already clipped

    # ------------------------------------------------------------------ persistence
    def state(self) -> dict[str, np.ndarray]:
        """Weights as float32 numpy arrays, keyed as in the torch state dict."""
        self._check_fitted()
        return {k: v.detach().cpu().numpy().astype(np.float32) for k, v in self.net_.state_dict().items()}

    def save(self, path: str | Path, metadata: dict[str, Any] | None = None, spec_hash: str | None = None,
             val_split: dict[str, Any] | None = None) -> Path:
        """Write a ``.ckpt`` (``torch.save`` of plain dicts, lists, numbers and tensors; loads with weights_only).

        ``metadata`` is merged over the model's own (``metadata_``, validation metrics, best epoch); ``spec_hash``
        defaults to the model's own (or the default spec's). ``val_split`` maps dataset names to the ``sample_id``
        values of the validation rows (so ``joulepath evaluate --val-split-of`` can evaluate on exactly the
        held-out part); default: the model's own, if loaded with one. Layout: `joulepath.models.checkpoint`.
        """
        from joulepath.rover import default_spec

        self._check_fitted()
        meta = dict(getattr(self, "metadata_", {}) or {})
        meta.update(metadata or {})
        meta.setdefault("metrics", getattr(self, "val_metrics_", None))
        meta.setdefault("best_epoch", getattr(self, "best_epoch_", None))
        return write_checkpoint(
            path, hyperparameters=self.get_params(), state_dict=self.net_.state_dict(),
            normalisation=self.normalisation_.to_dict(),
            spec_hash=spec_hash or getattr(self, "spec_hash_", None) or default_spec().hash, metadata=meta,
            history=getattr(self, "history_", []),
            val_split=val_split if val_split is not None else getattr(self, "val_split_", {}))

    @classmethod
    def load(cls, path: str | Path, spec: Any = None) -> Conv1DEnergyModel:
        """A fitted model from a ``.ckpt``; ModelFileError if it is missing, corrupt or made for another rover spec."""
        blob = read_checkpoint(path)
        check_spec(path, blob.get("spec_hash"), spec)
        try:
            hp = dict(blob["hyperparameters"])
            hp["widths"] = tuple(hp["widths"])
            model = cls(**hp)
            model._validate()
            net = build_net(model.widths, model.fc_units, model.n_extra, GRID_COLS)
            net.load_state_dict(blob["state_dict"])
            net.eval()
            norm = Normalisation.from_dict(blob["normalisation"])
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise ModelFileError(
                f"{path}: inconsistent checkpoint ({type(exc).__name__}: {str(exc)[:120]})") from None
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

    def export_onnx(self, path: str | Path) -> Path:
        """Write the whole forward (normalisation, network, de-normalisation, clip) as ONNX."""
        from joulepath.models.onnx import export_onnx

        return export_onnx(self, path)


class NumpyConv1D:
    """The Conv1D forward in numpy (im2col + matmul, float32), for small batches where torch's overhead dominates.

    Layout is time-major ``(n, L, C)`` throughout; a kernel-k convolution concatenates the k shifted windows into
    ``(n, L_out, k·C)`` and multiplies by the weight reshaped to ``(k·C, C_out)``.
    """

    def __init__(self, state: dict[str, np.ndarray], norm: Normalisation) -> None:
        self.convs: list[tuple[np.ndarray, np.ndarray, int, bool]] = []
        for stack, pad in (("stack1", True), ("stack2", False), ("stack3", False)):
            for layer in (0, 2):
                w = state[f"{stack}.{layer}.weight"]  # (C_out, C_in, k)
                c_out, c_in, k = w.shape
                wm = np.ascontiguousarray(w.transpose(2, 1, 0).reshape(k * c_in, c_out), dtype=np.float32)
                self.convs.append((wm, state[f"{stack}.{layer}.bias"].astype(np.float32), k, pad))
        self.fc1_w = np.ascontiguousarray(state["fc1.weight"].T, dtype=np.float32)
        self.fc1_b = state["fc1.bias"].astype(np.float32)
        self.fc2_w = np.ascontiguousarray(state["fc2.weight"].T, dtype=np.float32)
        self.fc2_b = state["fc2.bias"].astype(np.float32)
        self.norm = norm
        self._x_mean, self._x_std = np.float32(norm.x_mean), np.float32(norm.x_std)
        self._e_mean = np.asarray(norm.extra_mean, dtype=np.float32)
        self._e_std = np.asarray(norm.extra_std, dtype=np.float32)
        self._y_mean = np.asarray(norm.y_mean, dtype=np.float32)
        self._y_std = np.asarray(norm.y_std, dtype=np.float32)

    @classmethod
    def from_model(cls, model: Conv1DEnergyModel) -> NumpyConv1D:
        return cls(model.state(), model.normalisation_)

    def forward(self, grids: np.ndarray, extra: np.ndarray) -> np.ndarray:
        """(n, 2) float32 physical (E_c, E_r) [J] before clipping, from grids (n, 32, 8) and extra (n, k)."""
        h = (np.asarray(grids, dtype=np.float32) - self._x_mean) / self._x_std
        for i, (w, b, k, pad) in enumerate(self.convs):
            n, length, c = h.shape
            if pad:  # PyTorch 'same' with an even kernel pads (k-1)//2 on the left, the rest on the right
                left = (k - 1) // 2
                hp = np.zeros((n, length + k - 1, c), dtype=np.float32)
                hp[:, left:left + length] = h
                h = hp
            l_out = h.shape[1] - k + 1
            cols = np.concatenate([h[:, j:j + l_out] for j in range(k)], axis=2)
            h = np.maximum(cols @ w + b, 0.0)
            if i % 2 == 1:  # MaxPool1d(2) after every second convolution
                n, length, c = h.shape
                h = h[:, : length // 2 * 2].reshape(n, length // 2, 2, c).max(axis=2)
        h = h.reshape(h.shape[0], -1)
        if self._e_mean.size:
            h = np.concatenate([h, (np.asarray(extra, dtype=np.float32) - self._e_mean) / self._e_std], axis=1)
        h = np.maximum(h @ self.fc1_w + self.fc1_b, 0.0)
        return (h @ self.fc2_w + self.fc2_b) * self._y_std + self._y_mean
