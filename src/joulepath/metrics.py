"""Regression metrics of the paper's Table I: MAE, MSE and R² for consumption, recovery and total (net) energy.

The one implementation in joulepath: plain numpy that imports nothing from joulepath, so every layer may use it
(``sim`` scores its ramp validation, ``models`` their validation split, ``evaluation`` Table I and II;
`joulepath.evaluation.metrics` re-exports it). It sits at the bottom of the layer order, beside `joulepath.errors`.
"""

from __future__ import annotations

import numpy as np

TARGETS = ("consumption", "recovery", "total")


def mae(y_true: np.ndarray, y_pred: np.ndarray) -> float:
    """Mean absolute error [J] of (n,) arrays."""
    t, p = _pair(y_true, y_pred)
    return float(np.mean(np.abs(p - t)))


def mse(y_true: np.ndarray, y_pred: np.ndarray) -> float:
    """Mean squared error [J²] of (n,) arrays."""
    t, p = _pair(y_true, y_pred)
    return float(np.mean((p - t) ** 2))


def r2(y_true: np.ndarray, y_pred: np.ndarray) -> float:
    """Coefficient of determination 1 − SS_res / SS_tot.

    As scikit-learn's ``r2_score`` (``force_finite=True``): when ``y_true`` is constant (SS_tot = 0) it is 1.0 for
    a perfect prediction and 0.0 otherwise, so a table never shows NaN or −inf.
    """
    t, p = _pair(y_true, y_pred)
    ss_res = float(np.sum((t - p) ** 2))
    ss_tot = float(np.sum((t - t.mean()) ** 2))
    if ss_tot == 0.0:
        return 1.0 if ss_res == 0.0 else 0.0
    return 1.0 - ss_res / ss_tot


def regression_metrics(y_true: np.ndarray, y_pred: np.ndarray) -> dict[str, float]:
    """``{"mae", "mse", "r2"}`` of (n,) arrays."""
    return {"mae": mae(y_true, y_pred), "mse": mse(y_true, y_pred), "r2": r2(y_true, y_pred)}


def energy_metrics(true_consumed: np.ndarray, true_recovered: np.ndarray, pred_consumed: np.ndarray,
                   pred_recovered: np.ndarray) -> dict[str, dict[str, float]]:
    """Table I's metrics of one model on one dataset.

    Parameters
    ----------
    true_consumed, true_recovered, pred_consumed, pred_recovered : (n,) float
        E_c and E_r (≥ 0, magnitude) [J], measured and predicted.

    Returns
    -------
    dict
        ``{"consumption": {"mae", "mse", "r2"}, "recovery": {…}, "total": {…}}``; total is the net energy
        E_c − E_r.
    """
    tc, pc = _pair(true_consumed, pred_consumed)
    tr, pr = _pair(true_recovered, pred_recovered)
    if tc.shape != tr.shape:
        raise ValueError(f"consumption has {tc.size} samples but recovery {tr.size}")
    return {
        "consumption": regression_metrics(tc, pc),
        "recovery": regression_metrics(tr, pr),
        "total": regression_metrics(tc - tr, pc - pr),
    }


def _pair(y_true: np.ndarray, y_pred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(y_true, dtype=np.float64).reshape(-1)
    p = np.asarray(y_pred, dtype=np.float64).reshape(-1)
    if t.shape != p.shape:
        raise ValueError(f"y_true has {t.size} values but y_pred {p.size}")
    if t.size == 0:
        raise ValueError("metrics need at least one sample")
    return t, p
