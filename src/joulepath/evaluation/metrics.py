"""Regression metrics of the paper's Table I (MAE, MSE, R²), re-exported from `joulepath.metrics`.

They live at the bottom of the layer order, so the simulator's validation and the models' validation split use
the same functions as evaluation.
"""

from __future__ import annotations

from joulepath.metrics import TARGETS, energy_metrics, mae, mse, r2, regression_metrics

__all__ = ["TARGETS", "energy_metrics", "mae", "mse", "r2", "regression_metrics"]
