"""Regression metrics of the paper's Table I (MAE, MSE, R², re-exported from `joulepath.metrics`) and the
calibration metrics of a predictive distribution (90 % interval coverage and width, Gaussian NLL, reliability).

They live at the bottom of the layer order, so the simulator's validation and the models' validation split use
the same functions as evaluation. The calibration metrics take the net energy's predictive mean and standard
deviation of each edge, N(mean, std²), and reuse `joulepath.models.uncertainty`'s coverage and NLL.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import norm

from joulepath.metrics import TARGETS, energy_metrics, mae, mse, r2, regression_metrics
from joulepath.models.uncertainty import gaussian_nll, interval_coverage

__all__ = ["RELIABILITY_LEVELS", "TARGETS", "calibration_metrics", "energy_metrics", "interval_metrics", "mae", "mse",
           "nll", "r2", "regression_metrics", "reliability"]

RELIABILITY_LEVELS = tuple(round(p, 2) for p in np.arange(0.1, 0.96, 0.05))
"""Nominal central-interval levels of a reliability diagram (0.10, 0.15, …, 0.95)."""


def _triple(y_true: np.ndarray, mean: np.ndarray, std: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.asarray(y_true, dtype=np.float64).reshape(-1)
    m = np.asarray(mean, dtype=np.float64).reshape(-1)
    s = np.asarray(std, dtype=np.float64).reshape(-1)
    if not t.shape == m.shape == s.shape:
        raise ValueError(f"y_true, mean and std have {t.size}, {m.size} and {s.size} values")
    if t.size == 0:
        raise ValueError("metrics need at least one sample")
    if not (np.isfinite(s).all() and (s > 0).all()):
        raise ValueError("std must be finite and > 0")
    return t, m, s


def interval_metrics(y_true: np.ndarray, mean: np.ndarray, std: np.ndarray, level: float = 0.9) -> dict[str, float]:
    """``{"coverage", "mean_width"}`` of the central ``level`` intervals mean ± z·std, z = Φ⁻¹((1 + level)/2).

    Parameters
    ----------
    y_true, mean, std : (n,) float
        Measured values, predictive means and standard deviations (> 0) [J].

    Returns
    -------
    dict
        ``coverage``: fraction of ``y_true`` inside its interval (ends included); ``mean_width``: mean interval
        width 2·z·std [J].
    """
    t, m, s = _triple(y_true, mean, std)
    cov = interval_coverage(t - m, s, (level,))[f"{level:g}"]
    return {"coverage": cov, "mean_width": float(2.0 * norm.ppf(0.5 + 0.5 * level) * np.mean(s))}


def nll(y_true: np.ndarray, mean: np.ndarray, std: np.ndarray) -> float:
    """Mean Gaussian negative log-likelihood [nats] of ``y_true`` under N(mean, std²), each (n,) [J]."""
    t, m, s = _triple(y_true, mean, std)
    return gaussian_nll(t - m, s)


def reliability(y_true: np.ndarray, mean: np.ndarray, std: np.ndarray,
                levels: tuple[float, ...] = RELIABILITY_LEVELS) -> tuple[np.ndarray, np.ndarray]:
    """(nominal (k,), observed (k,)) coverage of the central intervals at ``levels``: a reliability diagram's
    points (observed = nominal for a calibrated model)."""
    t, m, s = _triple(y_true, mean, std)
    cov = interval_coverage(t - m, s, tuple(levels))
    return np.asarray(levels, dtype=np.float64), np.array([cov[f"{p:g}"] for p in levels])


def calibration_metrics(y_true: np.ndarray, mean: np.ndarray, std: np.ndarray) -> dict[str, object]:
    """``{"interval_90": {"coverage", "mean_width"}, "nll"}`` of a net-energy predictive distribution."""
    return {"interval_90": interval_metrics(y_true, mean, std, 0.9), "nll": nll(y_true, mean, std)}
