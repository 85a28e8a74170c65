"""Table I metrics against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from joulepath.evaluation.metrics import energy_metrics, mae, mse, r2, regression_metrics


def test_hand_computed_values():
    t = np.array([1.0, 2.0, 3.0, 4.0])
    p = np.array([1.5, 2.0, 2.0, 5.0])
    # errors 0.5, 0, −1, 1 → MAE 2.5/4, MSE 2.25/4; SS_tot = 5 → R² = 1 − 2.25/5
    assert mae(t, p) == pytest.approx(0.625)
    assert mse(t, p) == pytest.approx(0.5625)
    assert r2(t, p) == pytest.approx(0.55)
    assert regression_metrics(t, p) == pytest.approx({"mae": 0.625, "mse": 0.5625, "r2": 0.55})


def test_constant_truth_r2_is_finite():
    assert r2(np.zeros(3), np.zeros(3)) == 1.0
    assert r2(np.zeros(3), np.ones(3)) == 0.0


def test_total_is_net_energy():
    tc, tr = np.array([10.0, 20.0, 5.0]), np.array([0.0, 1.0, 4.0])
    pc, pr = np.array([12.0, 18.0, 5.0]), np.array([1.0, 1.0, 2.0])
    m = energy_metrics(tc, tr, pc, pr)
    net_t, net_p = tc - tr, pc - pr  # 10, 19, 1 vs 11, 17, 3 → errors 1, −2, 2
    assert m["total"]["mae"] == pytest.approx(5 / 3)
    assert m["total"]["mse"] == pytest.approx(3.0)
    assert m["total"]["r2"] == pytest.approx(1 - 9 / np.sum((net_t - net_t.mean()) ** 2))
    assert m["recovery"]["mae"] == pytest.approx((1 + 0 + 2) / 3)
    assert set(m) == {"consumption", "recovery", "total"}
    assert net_p.shape == (3,)


def test_mismatched_lengths_raise():
    with pytest.raises(ValueError):
        mae(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError):
        r2(np.zeros(0), np.zeros(0))
