"""`check_energy_model`: the contract every `EnergyModel` must honour (like Gymnasium's ``check_env``)."""

from __future__ import annotations

import numpy as np

from joulepath.features.edges import EdgeBatch
from joulepath.models.base import EnergyModel, EnergyPrediction, net_floor


def check_energy_model(model: EnergyModel, edges: EdgeBatch, *, rtol: float = 1e-5, atol: float = 1e-4) -> None:
    """Raise AssertionError unless ``model`` predicts well-formed energies for ``edges`` (n ≥ 2).

    Checks: the result is an `EnergyPrediction` of two (n,) float arrays; every value is finite and ≥ 0; the net
    energy is never below the physics floor `net_floor` (``atol`` [J] of rounding allowed; edges off the height
    map, or a terrain without one, are not checked); standard deviations, where given, are (n,), finite and ≥ 0;
    predicting the same batch twice gives identical values (determinism); predicting the first half and the
    second half separately gives the whole batch's values within ``rtol``/``atol`` [J] (batch invariance — a
    planner batches 9 successors, an evaluation thousands); an empty batch gives empty arrays.
    """
    n = len(edges)
    assert n >= 2, "check_energy_model needs at least 2 edges"
    assert isinstance(getattr(model, "name", None), str), "an EnergyModel needs a str `name`"
    p = model.predict(edges)
    assert isinstance(p, EnergyPrediction), f"predict returned {type(p).__name__}, not EnergyPrediction"
    for label, a in (("energy_consumed", p.energy_consumed), ("energy_recovered", p.energy_recovered)):
        a = np.asarray(a)
        assert a.shape == (n,), f"{label} has shape {a.shape}, expected ({n},)"
        assert np.issubdtype(a.dtype, np.floating), f"{label} has dtype {a.dtype}, expected float"
        assert np.isfinite(a).all(), f"{label} has {int((~np.isfinite(a)).sum())} non-finite values"
        assert (a >= 0).all(), f"{label} has negative values (min {a.min():.4g} J)"
    floor = net_floor(edges)
    below = np.isfinite(floor) & (np.asarray(p.net, dtype=np.float64) < floor - atol)
    assert not below.any(), (
        f"net energy below the physics lower bound on {int(below.sum())} of {n} edges (worst "
        f"{float(np.max((floor - p.net)[below])):.3g} J below)")
    for label, s in (("std_consumed", p.std_consumed), ("std_recovered", p.std_recovered), ("std_net", p.std_net)):
        if s is not None:
            s = np.asarray(s)
            assert s.shape == (n,), f"{label} has shape {s.shape}, expected ({n},)"
            assert np.isfinite(s).all() and (s >= 0).all(), f"{label} must be finite and ≥ 0"
    q = model.predict(edges)
    assert np.array_equal(p.energy_consumed, q.energy_consumed) and np.array_equal(
        p.energy_recovered, q.energy_recovered), "predicting the same edges twice gave different energies"
    k = n // 2
    a, b = model.predict(edges.subset(slice(0, k))), model.predict(edges.subset(slice(k, n)))
    for label, whole, parts in (
        ("energy_consumed", p.energy_consumed, np.concatenate([a.energy_consumed, b.energy_consumed])),
        ("energy_recovered", p.energy_recovered, np.concatenate([a.energy_recovered, b.energy_recovered])),
    ):
        err = np.abs(whole - parts)
        assert np.all(err <= atol + rtol * np.abs(whole)), (
            f"{label}: predicting the batch in two parts differs from the whole by up to {err.max():.3g} J")
    e = model.predict(edges.subset(slice(0, 0)))
    assert np.asarray(e.energy_consumed).shape == (0,) and np.asarray(e.energy_recovered).shape == (0,), (
        "an empty batch must give empty predictions")
