"""Per-edge uncertainty from the network itself: a deep ensemble and a heteroscedastic head, each in one pass.

`Conv1DEnsemble` trains K `Conv1DEnergyModel` members on one train/validation split (they differ in their
initial weights and batch order, ``seed + k``) and predicts with all K in **one** batched numpy forward
(`StackedConv1D`: every weight stacked on a leading member axis, one broadcast matmul per layer), so a planner
node's 9 edges cost one pass, not K. The prediction is the members' mean (E_c, E_r); the standard deviations of
E_c, E_r and the net energy are the members' spread, recalibrated on the validation split
(`AffineVariance`: σ² = a²·s² + b², maximum likelihood), because a small ensemble's raw spread is overconfident.

`HeteroscedasticConv1D` is the paper's network with a 5-output head: the standardised means of E_c and E_r and
the log-variances of E_c, E_r and the net energy, trained with the Gaussian negative log-likelihood
(Nix & Weigend 1994; Kendall & Gal 2017) after a few mean-only (MSE) epochs; its variances are recalibrated on
the validation split the same way.

Both give ``predict(edges) -> EnergyPrediction`` with ``std_consumed``, ``std_recovered``, ``std_net`` [J] and
the physics floor applied to the mean (`joulepath.models.base.bounded`). docs/models.md compares them with the
model-agnostic `joulepath.models.uncertainty.ResidualSpread`.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from joulepath.features.grid import GRID_COLS
from joulepath.metrics import energy_metrics
from joulepath.models.base import EnergyPrediction, bounded
from joulepath.models.conv1d import (
    Conv1DEnergyModel,
    Normalisation,
    ProgressCallback,
    _check_grids,
    _safe_std,
    _torch_threads,
)
from joulepath.models.nets import build_net

if TYPE_CHECKING:
    from joulepath.features.edges import EdgeBatch
    from joulepath.models.resume import TrainingState


@dataclass(frozen=True)
class AffineVariance:
    """Recalibrated standard deviation σ = sqrt(a²·s² + b²) of a raw spread s [J]: ``a`` scales, ``b`` [J] floors.

    `fit` maximises the Gaussian likelihood of held-out residuals (a, b ≥ 0).
    """

    a: float = 1.0
    b: float = 0.0

    def __call__(self, s: np.ndarray) -> np.ndarray:
        s = np.asarray(s, dtype=np.float64)
        return np.sqrt((self.a * s) ** 2 + self.b**2)

    @classmethod
    def fit(cls, residual: np.ndarray, s: np.ndarray, min_b: float = 0.05) -> AffineVariance:
        """ML (a, b ≥ ``min_b`` [J]) for residuals r ~ N(0, a²s² + b²), each (n,)."""
        from scipy.optimize import minimize

        r2 = np.asarray(residual, dtype=np.float64) ** 2
        s2 = np.asarray(s, dtype=np.float64) ** 2

        def nll(p: np.ndarray) -> float:
            v = np.exp(2 * p[0]) * s2 + np.exp(2 * p[1]) + min_b**2
            return float(np.mean(np.log(v) + r2 / v))

        scale = math.sqrt(max(float(np.mean(r2)) / max(float(np.mean(s2)), 1e-12), 1e-6))
        res = minimize(nll, np.array([math.log(scale), math.log(math.sqrt(max(float(np.mean(r2)), 1e-6)) / 4)]),
                       method="Nelder-Mead", options={"xatol": 1e-4, "fatol": 1e-8, "maxiter": 2000})
        a, b = float(np.exp(res.x[0])), float(math.sqrt(np.exp(2 * res.x[1]) + min_b**2))
        return cls(a, b)


def _bmm(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(K, m, c) @ (K, c, o) → (K, m, o): one 2-D BLAS product per member, written into one output array.

    The stacked products are K times one model's, so on a loaded machine they cross OpenBLAS's threading threshold
    sooner: with BLAS threads on these 2 busy cores a 9-edge ensemble pass took 35 ms instead of 1.5 ms. Run the
    planner with ``OPENBLAS_NUM_THREADS=1`` (as `benchmarks/calibration.py` does) for the figures in docs/models.md.
    """
    out = np.empty((a.shape[0], a.shape[1], b.shape[2]), dtype=np.result_type(a, b))
    for i in range(a.shape[0]):
        np.matmul(a[i], b[i], out=out[i])
    return out


class StackedConv1D:
    """K Conv1D networks of one architecture in one batched numpy forward (float32).

    Every weight carries a leading member axis; a kernel-k convolution concatenates the k shifted windows of
    ``(K, n, L, C)`` into ``(K, n·L_out, k·C)`` and multiplies by ``(K, k·C, C_out)``: one batched product per
    layer (`_bmm`, K BLAS calls), so the planner's 9 edges go through all K members in one pass (the single-model
    `joulepath.models.conv1d.NumpyConv1D` with K stacked).
    """

    def __init__(self, states: list[dict[str, np.ndarray]], norms: list[Normalisation]) -> None:
        def stack(key: str) -> np.ndarray:
            return np.stack([np.asarray(s[key], dtype=np.float32) for s in states])

        self.k = len(states)
        self.convs: list[tuple[np.ndarray, np.ndarray, int, bool]] = []
        for name, pad in (("stack1", True), ("stack2", False), ("stack3", False)):
            for layer in (0, 2):
                w = stack(f"{name}.{layer}.weight")  # (K, C_out, C_in, k)
                _, c_out, c_in, k = w.shape
                wm = np.ascontiguousarray(w.transpose(0, 3, 2, 1).reshape(self.k, k * c_in, c_out))
                self.convs.append((wm, stack(f"{name}.{layer}.bias")[:, None, :], k, pad))
        self.fc1_w = np.ascontiguousarray(stack("fc1.weight").transpose(0, 2, 1))  # (K, in, units)
        self.fc1_b = stack("fc1.bias")[:, None, :]
        self.fc2_w = np.ascontiguousarray(stack("fc2.weight").transpose(0, 2, 1))
        self.fc2_b = stack("fc2.bias")[:, None, :]
        self.x_mean = np.array([nm.x_mean for nm in norms], dtype=np.float32)[:, None, None, None]
        self.x_std = np.array([nm.x_std for nm in norms], dtype=np.float32)[:, None, None, None]
        self.e_mean = np.array([nm.extra_mean for nm in norms], dtype=np.float32).reshape(self.k, 1, -1)
        self.e_std = np.array([nm.extra_std for nm in norms], dtype=np.float32).reshape(self.k, 1, -1)

    def forward(self, grids: np.ndarray, extra: np.ndarray) -> np.ndarray:
        """(K, n, n_out) float32 standardised outputs of grids (n, 32, 8) [m] and extra inputs (n, k_extra)."""
        h = (np.asarray(grids, dtype=np.float32)[None] - self.x_mean) / self.x_std  # (K, n, L=32, C=8)
        for i, (w, b, k, pad) in enumerate(self.convs):
            kk, n, length, c = h.shape
            if pad:  # PyTorch 'same' with an even kernel pads (k-1)//2 on the left, the rest on the right
                left = (k - 1) // 2
                hp = np.zeros((kk, n, length + k - 1, c), dtype=np.float32)
                hp[:, :, left:left + length] = h
                h = hp
            l_out = h.shape[2] - k + 1
            cols = np.concatenate([h[:, :, j:j + l_out] for j in range(k)], axis=3).reshape(kk, n * l_out, k * c)
            h = np.maximum(_bmm(cols, w) + b, 0.0).reshape(kk, n, l_out, -1)
            if i % 2 == 1:  # MaxPool1d(2)
                kk, n, length, c = h.shape
                h = h[:, :, : length // 2 * 2].reshape(kk, n, length // 2, 2, c).max(axis=3)
        h = h.reshape(h.shape[0], h.shape[1], -1)
        if self.e_mean.shape[2]:
            e = (np.asarray(extra, dtype=np.float32)[None] - self.e_mean) / self.e_std
            h = np.concatenate([h, e], axis=2)
        h = np.maximum(_bmm(np.ascontiguousarray(h), self.fc1_w) + self.fc1_b, 0.0)
        return _bmm(h, self.fc2_w) + self.fc2_b


def _edge_inputs(model: Any, edges: EdgeBatch) -> tuple[np.ndarray, np.ndarray | None, float | None]:
    curv = edges.curvatures if model.variant == "conv1d+" else None
    speed = edges.spec.control.speed if model.variant == "conv1d+" else None
    return edges.features.grids, curv, speed


class Conv1DEnsemble:
    """A deep ensemble of K `Conv1DEnergyModel` members sharing one split, predicted in one batched pass.

    Parameters
    ----------
    n_members : int
        K (5 by default; Lakshminarayanan et al. 2017 found 5 enough).
    seed : int
        Member k uses ``seed + k`` for its weights and batch order; the split uses ``seed``.
    **member_params
        Any other `Conv1DEnergyModel` hyperparameter (variant, epochs, learning_rate, …), shared by all members.

    Attributes
    ----------
    members_ : list of Conv1DEnergyModel
    calibration_ : dict of str → AffineVariance
        For "consumed", "recovered", "net": σ = calibration(members' spread), fitted on the validation split.
    val_index_ : (m,) int
        The shared validation rows.
    """

    predicts_std = True

    def __init__(self, n_members: int = 5, seed: int = 0, **member_params: Any) -> None:
        self.n_members = n_members
        self.seed = seed
        self.member_params = member_params

    @property
    def name(self) -> str:
        return f"{self.member_params.get('variant', 'conv1d')}-ens{self.n_members}"

    @property
    def variant(self) -> str:
        return str(self.member_params.get("variant", "conv1d"))

    def fit(self, grids: np.ndarray, energy_consumed: np.ndarray, energy_recovered: np.ndarray, *,
            curvature: np.ndarray | None = None, speed: np.ndarray | None = None,
            sample_weight: np.ndarray | None = None) -> Conv1DEnsemble:
        """Fit every member on the same split, then the variance calibration on the validation rows; returns self.

        Arrays as `Conv1DEnergyModel.fit` ((n, 32, 8) grids [m], (n,) E_c, E_r [J]).
        """
        if int(self.n_members) < 2:
            raise ValueError(f"an ensemble needs at least 2 members, got {self.n_members}")
        t0 = time.perf_counter()
        self.members_ = [
            Conv1DEnergyModel(**{**self.member_params, "seed": int(self.seed) + k, "split_seed": int(self.seed)}).fit(
                grids, energy_consumed, energy_recovered, curvature=curvature, speed=speed,
                sample_weight=sample_weight)
            for k in range(int(self.n_members))]
        self.train_seconds_ = time.perf_counter() - t0
        return self.calibrate(grids, energy_consumed, energy_recovered, self.members_[0].val_index_,
                              curvature=curvature, speed=speed)

    @classmethod
    def from_members(cls, members: list[Conv1DEnergyModel], grids: np.ndarray, energy_consumed: np.ndarray,
                     energy_recovered: np.ndarray, rows: np.ndarray, *, curvature: np.ndarray | None = None,
                     speed: np.ndarray | None = None, seed: int = 0) -> Conv1DEnsemble:
        """An ensemble of already trained ``members`` (one split), calibrated on their validation ``rows``."""
        if len(members) < 2:
            raise ValueError(f"an ensemble needs at least 2 members, got {len(members)}")
        params = members[0].get_params()
        for key in ("seed", "split_seed", "num_threads", "runtime"):
            params.pop(key, None)
        params["widths"] = tuple(params["widths"])
        model = cls(n_members=len(members), seed=seed, **params)
        model.members_ = list(members)
        return model.calibrate(grids, energy_consumed, energy_recovered, rows, curvature=curvature, speed=speed)

    def calibrate(self, grids: np.ndarray, energy_consumed: np.ndarray, energy_recovered: np.ndarray,
                  rows: np.ndarray, *, curvature: np.ndarray | None = None,
                  speed: np.ndarray | None = None) -> Conv1DEnsemble:
        """Fit `calibration_` (σ² = a²·s² + b² per target, ML) on ``rows`` (the members' validation rows); self."""
        self.val_index_ = np.asarray(rows)
        self._stacked: StackedConv1D | None = None
        v = self.val_index_
        self.calibration_ = {key: AffineVariance() for key in ("consumed", "recovered", "net")}
        raw = self.predict_grids(np.asarray(grids)[v],
                                 curvature=None if curvature is None else np.asarray(curvature)[v],
                                 speed=None if speed is None else np.asarray(speed)[v])
        truth = {"consumed": np.asarray(energy_consumed)[v], "recovered": np.asarray(energy_recovered)[v]}
        truth["net"] = truth["consumed"] - truth["recovered"]
        means = {"consumed": raw.energy_consumed, "recovered": raw.energy_recovered, "net": raw.net}
        spreads = {"consumed": raw.std_consumed, "recovered": raw.std_recovered, "net": raw.std_net}
        self.calibration_ = {key: AffineVariance.fit(truth[key] - means[key], spreads[key]) for key in truth}
        return self

    @property
    def stacked(self) -> StackedConv1D:
        """The members' batched numpy forward (built once, cached)."""
        if getattr(self, "_stacked", None) is None:
            self._stacked = StackedConv1D([m.state() for m in self.members_], [m.normalisation_ for m in self.members_])
        return self._stacked  # type: ignore[return-value]

    def member_outputs(self, grids: np.ndarray, *, curvature: np.ndarray | None = None,
                       speed: np.ndarray | float | None = None) -> np.ndarray:
        """(K, n, 2) float64 every member's (E_c, E_r) [J], clipped ≥ 0, from one batched forward."""
        x = _check_grids(grids)
        e = self.members_[0]._extra(x.shape[0], curvature, speed)
        y = self.stacked.forward(x, e).astype(np.float64)
        y_std = np.array([m.normalisation_.y_std for m in self.members_])[:, None, :]
        y_mean = np.array([m.normalisation_.y_mean for m in self.members_])[:, None, :]
        return np.maximum(y * y_std + y_mean, 0.0)

    def predict_grids(self, grids: np.ndarray, *, curvature: np.ndarray | None = None,
                      speed: np.ndarray | float | None = None) -> EnergyPrediction:
        """Members' mean (E_c, E_r) [J] and calibrated standard deviations of E_c, E_r, net, for (n, 32, 8) grids."""
        if np.asarray(grids).shape[0] == 0:
            z = np.zeros(0)
            return EnergyPrediction(z, z, z, z, z)
        y = self.member_outputs(grids, curvature=curvature, speed=speed)
        net = y[:, :, 0] - y[:, :, 1]
        cal = self.calibration_
        return EnergyPrediction(y[:, :, 0].mean(axis=0), y[:, :, 1].mean(axis=0),
                                cal["consumed"](y[:, :, 0].std(axis=0, ddof=1)),
                                cal["recovered"](y[:, :, 1].std(axis=0, ddof=1)),
                                cal["net"](net.std(axis=0, ddof=1)))

    def predict(self, edges: EdgeBatch) -> EnergyPrediction:
        """Mean (E_c, E_r) [J] with per-edge standard deviations; the mean's net never below the physics floor."""
        if len(edges) == 0:
            z = np.zeros(0)
            return EnergyPrediction(z, z, z, z, z)
        g, curv, speed = _edge_inputs(self, edges)
        return bounded(self.predict_grids(g, curvature=curv, speed=speed), edges)


class HeteroscedasticConv1D:
    """The paper's Conv1D with a Gaussian head: means of (E_c, E_r) and log-variances of (E_c, E_r, net).

    Parameters
    ----------
    variant, widths, fc_units, epochs, batch_size, learning_rate, val_fraction, seed, num_threads
        As `Conv1DEnergyModel`.
    warmup : int
        Mean-only (MSE) epochs before the negative log-likelihood takes over (stabilises the variances).
    """

    predicts_std = True

    def __init__(self, variant: str = "conv1d", widths: tuple[int, int, int] = (32, 64, 128), fc_units: int = 128,
                 epochs: int = 100, batch_size: int = 64, learning_rate: float = 1e-4, val_fraction: float = 0.2,
                 seed: int = 0, num_threads: int | None = 1, warmup: int = 10) -> None:
        self.variant = variant
        self.widths = widths
        self.fc_units = fc_units
        self.epochs = epochs
        self.batch_size = batch_size
        self.learning_rate = learning_rate
        self.val_fraction = val_fraction
        self.seed = seed
        self.num_threads = num_threads
        self.warmup = warmup

    @property
    def name(self) -> str:
        return f"{self.variant}-hetero"

    @property
    def n_extra(self) -> int:
        return 2 if self.variant == "conv1d+" else 0

    def fit(self, grids: np.ndarray, energy_consumed: np.ndarray, energy_recovered: np.ndarray, *,
            curvature: np.ndarray | None = None, speed: np.ndarray | None = None,
            sample_weight: np.ndarray | None = None, callback: ProgressCallback | None = None,
            state: TrainingState | None = None,
            on_epoch: Callable[[TrainingState], None] | None = None) -> HeteroscedasticConv1D:
        """Train on n edges (same split rule as `Conv1DEnergyModel`), then recalibrate on the validation split.

        Parameters
        ----------
        grids : (n, 32, 8) float
            Wheel-trace grids [m].
        energy_consumed, energy_recovered : (n,) float
            Targets E_c, E_r [J].
        curvature, speed : (n,) float, optional
            Extra inputs of ``conv1d+`` [1/m], [m/s].
        sample_weight : (n,) float ≥ 0, optional
            Per-row weight of the training loss (a mixture's family weights); validation stays unweighted.
        callback : callable, optional
            ``callback(epoch, train_loss, val_loss)`` after each epoch (the epoch's loss: MSE during the warm-up,
            then the Gaussian NLL, both on standardised targets).
        state : TrainingState, optional
            Continue after ``state.epoch`` from a state ``on_epoch`` gave a fit with the same hyperparameters on
            the same data: the result is bit-identical to an uninterrupted fit (ResumeError if it does not fit).
        on_epoch : callable, optional
            ``on_epoch(state)`` after each epoch (after ``callback``), with everything needed to resume.
        """
        import torch

        from joulepath.models.resume import TrainingState, restore_training

        helper = Conv1DEnergyModel(variant=self.variant)
        x = _check_grids(grids)
        n = x.shape[0]
        y = np.stack([np.asarray(energy_consumed, np.float64), np.asarray(energy_recovered, np.float64)], axis=1)
        if y.shape != (n, 2) or not np.isfinite(y).all():
            raise ValueError(f"need {n} finite energy_consumed and energy_recovered values")
        e = helper._extra(n, curvature, speed)
        w = np.ones(n) if sample_weight is None else np.asarray(sample_weight, dtype=np.float64).reshape(-1)
        if w.shape != (n,) or not np.isfinite(w).all() or (w < 0).any() or w.sum() <= 0:
            raise ValueError(f"sample_weight must be {n} finite values ≥ 0, not all 0")
        perm = np.random.default_rng(self.seed).permutation(n)
        n_val = int(round(self.val_fraction * n))
        if n_val < 1 or n - n_val < 1:
            raise ValueError(f"{n} samples are too few for a {self.val_fraction:.0%} validation split")
        val_idx, train_idx = np.sort(perm[:n_val]), np.sort(perm[n_val:])
        xt = x[train_idx]
        net_t = y[train_idx, 0] - y[train_idx, 1]
        norm = Normalisation(
            x_mean=float(xt.mean(dtype=np.float64)), x_std=float(_safe_std(xt)),
            extra_mean=tuple(float(v) for v in e[train_idx].mean(axis=0, dtype=np.float64)),
            extra_std=tuple(float(v) for v in _safe_std(e[train_idx], axis=0)),
            y_mean=tuple(float(v) for v in y[train_idx].mean(axis=0)),  # type: ignore[arg-type]
            y_std=tuple(float(v) for v in _safe_std(y[train_idx], axis=0)),  # type: ignore[arg-type]
        )
        self.net_scale_ = (float(net_t.mean()), float(_safe_std(net_t)))
        X = torch.from_numpy(Conv1DEnergyModel._standardise(x, norm))
        E = torch.from_numpy(Conv1DEnergyModel._standardise_extra(e, norm))
        Y = torch.from_numpy(Conv1DEnergyModel._standardise_y(y, norm))
        N = torch.from_numpy(((y[:, 0] - y[:, 1] - self.net_scale_[0]) / self.net_scale_[1]).astype(np.float32))
        Wt = torch.from_numpy((w / w[train_idx].mean()).astype(np.float32))
        ys = torch.tensor(norm.y_std, dtype=torch.float32) / self.net_scale_[1]
        ym = (torch.tensor(norm.y_mean, dtype=torch.float32)[0] - norm.y_mean[1] - self.net_scale_[0]) / \
            self.net_scale_[1]
        tr, va = torch.from_numpy(train_idx), torch.from_numpy(val_idx)
        t0 = time.perf_counter()

        def loss_of(out: torch.Tensor, b: torch.Tensor, nll: bool, weighted: bool = True) -> torch.Tensor:
            mu = out[:, :2]
            mu_net = mu[:, 0] * ys[0] - mu[:, 1] * ys[1] + ym  # net mean in the net's own standard units
            if not nll:
                per = ((mu - Y[b]) ** 2).mean(dim=1)
            else:
                lv = out[:, 2:].clamp(-12.0, 8.0)
                res2 = torch.cat([(mu - Y[b]) ** 2, ((mu_net - N[b]) ** 2)[:, None]], dim=1)
                per = (0.5 * (lv + res2 * torch.exp(-lv))).mean(dim=1)
            if not weighted:
                return per.mean()
            wb = Wt[b]
            return (wb * per).sum() / wb.sum().clamp_min(1e-12)

        history: list[dict[str, float]] = []
        first, spent = 1, 0.0
        with _torch_threads(self.num_threads), torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            net = build_net(tuple(int(v) for v in self.widths), int(self.fc_units), self.n_extra,  # type: ignore[arg-type]
                            GRID_COLS, n_out=5)
            opt = torch.optim.RMSprop(net.parameters(), lr=self.learning_rate)
            gen = torch.Generator().manual_seed(self.seed)
            if state is not None:
                restore_training(state, int(self.epochs), net, opt, gen)
                history = [dict(h) for h in state.history]
                first, spent = state.epoch + 1, state.seconds
            for epoch in range(first, int(self.epochs) + 1):
                nll = epoch > int(self.warmup)
                net.train()
                order = tr[torch.randperm(tr.numel(), generator=gen)]
                total = 0.0
                for i in range(0, order.numel(), int(self.batch_size)):
                    b = order[i:i + int(self.batch_size)]
                    opt.zero_grad(set_to_none=True)
                    loss = loss_of(net(X[b], E[b]), b, nll)
                    loss.backward()
                    opt.step()
                    total += float(loss.detach()) * b.numel()
                net.eval()
                with torch.inference_mode():
                    val_loss = sum(float(loss_of(net(X[b], E[b]), b, nll, weighted=False)) * b.numel()
                                   for b in va.split(4096)) / va.numel()
                history.append({"epoch": epoch, "train_loss": total / tr.numel(), "val_loss": val_loss})
                if callback is not None:
                    callback(epoch, total / tr.numel(), val_loss)
                if on_epoch is not None:
                    on_epoch(TrainingState(
                        epoch=epoch, net=copy.deepcopy(net.state_dict()), optimizer=copy.deepcopy(opt.state_dict()),
                        best_loss=math.inf, best_epoch=epoch, best_net={}, history=[dict(h) for h in history],
                        torch_rng=torch.get_rng_state(), shuffle_rng=gen.get_state(),
                        seconds=spent + time.perf_counter() - t0))
        net.eval()
        self.net_ = net
        self.normalisation_ = norm
        self.history_ = history
        self.train_seconds_ = spent + time.perf_counter() - t0
        self.n_train_, self.n_val_ = int(train_idx.size), int(val_idx.size)
        self.val_index_ = val_idx
        self._stacked: StackedConv1D | None = None
        self.calibration_ = {key: AffineVariance() for key in ("consumed", "recovered", "net")}
        v = val_idx
        raw = self.predict_grids(x[v], curvature=e[v, 0] if self.n_extra else None,
                                 speed=e[v, 1] if self.n_extra else None)
        truth = {"consumed": y[v, 0], "recovered": y[v, 1], "net": y[v, 0] - y[v, 1]}
        means = {"consumed": raw.energy_consumed, "recovered": raw.energy_recovered, "net": raw.net}
        spreads = {"consumed": raw.std_consumed, "recovered": raw.std_recovered, "net": raw.std_net}
        self.calibration_ = {key: AffineVariance.fit(truth[key] - means[key], spreads[key]) for key in truth}
        self.val_metrics_ = energy_metrics(y[v, 0], y[v, 1], raw.energy_consumed, raw.energy_recovered)
        return self

    @property
    def stacked(self) -> StackedConv1D:
        if getattr(self, "_stacked", None) is None:
            state = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in self.net_.state_dict().items()}
            self._stacked = StackedConv1D([state], [self.normalisation_])
        return self._stacked  # type: ignore[return-value]

    def predict_grids(self, grids: np.ndarray, *, curvature: np.ndarray | None = None,
                      speed: np.ndarray | float | None = None) -> EnergyPrediction:
        """Mean (E_c, E_r) [J] (clipped ≥ 0) and calibrated standard deviations of E_c, E_r and net [J]."""
        x = _check_grids(grids)
        if x.shape[0] == 0:
            z = np.zeros(0)
            return EnergyPrediction(z, z, z, z, z)
        e = Conv1DEnergyModel(variant=self.variant)._extra(x.shape[0], curvature, speed)
        out = self.stacked.forward(x, e)[0].astype(np.float64)
        norm = self.normalisation_
        y_std, y_mean = np.asarray(norm.y_std), np.asarray(norm.y_mean)
        mu = np.maximum(out[:, :2] * y_std + y_mean, 0.0)
        sd = np.exp(0.5 * np.clip(out[:, 2:], -12.0, 8.0)) * np.array([y_std[0], y_std[1], self.net_scale_[1]])
        cal = self.calibration_
        return EnergyPrediction(mu[:, 0], mu[:, 1], cal["consumed"](sd[:, 0]), cal["recovered"](sd[:, 1]),
                                cal["net"](sd[:, 2]))

    def predict(self, edges: EdgeBatch) -> EnergyPrediction:
        if len(edges) == 0:
            z = np.zeros(0)
            return EnergyPrediction(z, z, z, z, z)
        g, curv, speed = _edge_inputs(self, edges)
        return bounded(self.predict_grids(g, curvature=curv, speed=speed), edges)



# ---------------------------------------------------------------------------------------------------- persistence
ENSEMBLE_FORMAT = "joulepath.conv1d-uncertain"
"""Checkpoint format of `Conv1DEnsemble` and `HeteroscedasticConv1D` (``torch.save`` of plain dicts, weights_only):
``{"format", "version": 1, "kind": "ensemble" | "hetero", "params", "members": [{"hyperparameters",
"state_dict", "normalisation"}], "calibration": {"consumed" | "recovered" | "net": [a, b]}, "net_scale",
"spec_hash", "metadata"}``. ``metadata["val_split"]`` (dataset label → validation sample ids), when
`joulepath.models.training` wrote it, becomes the loaded model's ``val_split_`` (``evaluate --val-split-of``)."""


def save_uncertain(model: Conv1DEnsemble | HeteroscedasticConv1D, path: str | Path,
                   metadata: dict[str, Any] | None = None, spec_hash: str | None = None) -> Path:
    """Write a fitted ensemble or heteroscedastic model to one ``.ckpt`` file atomically (format above)."""
    import torch

    from joulepath.fileio import atomic_path
    from joulepath.models.checkpoint import jsonable
    from joulepath.rover import default_spec

    if isinstance(model, Conv1DEnsemble):
        kind, params = "ensemble", {"n_members": int(model.n_members), "seed": int(model.seed),
                                    **jsonable({k: list(v) if isinstance(v, tuple) else v
                                                for k, v in model.member_params.items()})}
        members = [{"hyperparameters": m.get_params(), "state_dict": {k: v.detach().cpu().clone() for k, v in
                                                                       m.net_.state_dict().items()},
                    "normalisation": m.normalisation_.to_dict()} for m in model.members_]
        net_scale = [0.0, 1.0]
    else:
        kind = "hetero"
        params = {"variant": model.variant, "widths": [int(w) for w in model.widths], "fc_units": int(model.fc_units),
                  "epochs": int(model.epochs), "batch_size": int(model.batch_size),
                  "learning_rate": float(model.learning_rate), "val_fraction": float(model.val_fraction),
                  "seed": int(model.seed), "num_threads": model.num_threads, "warmup": int(model.warmup)}
        members = [{"hyperparameters": params, "state_dict": {k: v.detach().cpu().clone() for k, v in
                                                               model.net_.state_dict().items()},
                    "normalisation": model.normalisation_.to_dict()}]
        net_scale = [float(v) for v in model.net_scale_]
    blob = {"format": ENSEMBLE_FORMAT, "version": 1, "kind": kind, "params": params, "members": members,
            "calibration": {k: [float(c.a), float(c.b)] for k, c in model.calibration_.items()},
            "net_scale": net_scale, "spec_hash": spec_hash or default_spec().hash,
            "metadata": jsonable(metadata or {})}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        torch.save(blob, tmp)
    return path


def load_checkpoint_model(path: str | Path, spec: Any = None) -> Any:
    """The model in any joulepath ``.ckpt``: `Conv1DEnergyModel`, `Conv1DEnsemble` or `HeteroscedasticConv1D`.

    ModelFileError for a missing, corrupt or foreign file, or one made for another rover spec.
    """
    from joulepath.errors import ModelFileError
    from joulepath.models.checkpoint import CHECKPOINT_FORMAT, check_spec, read_checkpoint

    blob = read_checkpoint(path, (CHECKPOINT_FORMAT, ENSEMBLE_FORMAT))
    if blob["format"] == CHECKPOINT_FORMAT:
        return Conv1DEnergyModel.load(path, spec=spec)
    check_spec(path, blob.get("spec_hash"), spec)
    try:
        cal = {k: AffineVariance(float(a), float(b)) for k, (a, b) in blob["calibration"].items()}
        params = dict(blob["params"])
        if "widths" in params:
            params["widths"] = tuple(params["widths"])
        if blob["kind"] == "ensemble":
            model: Any = Conv1DEnsemble(**params)
            model.members_ = []
            for mb in blob["members"]:
                hp = dict(mb["hyperparameters"])
                hp["widths"] = tuple(hp["widths"])
                m = Conv1DEnergyModel(**hp)
                m.net_ = build_net(m.widths, m.fc_units, m.n_extra, GRID_COLS)
                m.net_.load_state_dict(mb["state_dict"])
                m.net_.eval()
                m.normalisation_ = Normalisation.from_dict(mb["normalisation"])
                m._reset_runtimes()
                model.members_.append(m)
        else:
            model = HeteroscedasticConv1D(**params)
            (mb,) = blob["members"]
            model.net_ = build_net(model.widths, model.fc_units, model.n_extra, GRID_COLS, n_out=5)
            model.net_.load_state_dict(mb["state_dict"])
            model.net_.eval()
            model.normalisation_ = Normalisation.from_dict(mb["normalisation"])
            model.net_scale_ = tuple(float(v) for v in blob["net_scale"])
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise ModelFileError(f"{path}: inconsistent checkpoint ({type(exc).__name__}: {str(exc)[:120]})") from None
    model.calibration_ = cal
    model._stacked = None
    model.metadata_ = blob.get("metadata", {})
    model.spec_hash_ = blob["spec_hash"]
    model.val_split_ = {str(k): np.asarray(v, dtype=np.int64)
                        for k, v in (model.metadata_.get("val_split") or {}).items()}
    return model
