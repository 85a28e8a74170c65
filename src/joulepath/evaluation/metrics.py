"""Regression metrics of the paper's Table I (MAE, MSE, R²), re-exported from `joulepath.models.metrics`.

They live with the models, which score their own validation split; evaluation uses the same functions.
"""

from __future__ import annotations

from joulepath.models.metrics import TARGETS, energy_metrics, mae, mse, r2, regression_metrics

__all__ = ["TARGETS", "energy_metrics", "mae", "mse", "r2", "regression_metrics"]
