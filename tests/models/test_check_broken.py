"""check_energy_model, Gymnasium ``test_env_checker`` style: one deliberately broken model per check, exact message.

Each broken model is the well-behaved `Linear` model below with one thing wrong, so the check that catches it is
the first one it fails.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from models_synth import plane_terrain

from joulepath.features.edges import EdgeBatch
from joulepath.models import check_energy_model
from joulepath.models.base import EnergyPrediction, bound_prediction, bounded, net_floor
from joulepath.rover.bounds import BOUND_RISE_FACTOR, BOUND_SLACK_J

N = 10


@pytest.fixture(scope="module")
def edges() -> EdgeBatch:
    """10 edges whose features are never computed (these models read only the primitive ids)."""
    return EdgeBatch(np.tile([4.0, 4.0, 0.0], (N, 1)), np.arange(N) % 9, plane_terrain(size=2.0))


class Linear:
    """A well-behaved model: E_c = 10 J + 2 J per primitive id, E_r = 0.5 J per primitive id."""

    name = "linear"

    def predict(self, edges: EdgeBatch) -> EnergyPrediction:
        k = edges.primitives.astype(np.float64)
        return EnergyPrediction(10.0 + 2.0 * k, 0.5 * k)


class NoName(Linear):
    name = 3  # type: ignore[assignment]


class ReturnsTuple(Linear):
    def predict(self, edges):
        p = super().predict(edges)
        return p.energy_consumed, p.energy_recovered


class WrongShape(Linear):
    def predict(self, edges):
        p = super().predict(edges)
        return EnergyPrediction(p.energy_consumed[:3], p.energy_recovered)


class IntegerEnergy(Linear):
    def predict(self, edges):
        p = super().predict(edges)
        return EnergyPrediction(p.energy_consumed, p.energy_recovered.astype(np.int64))


class NaNEnergy(Linear):
    def predict(self, edges):
        p = super().predict(edges)
        return EnergyPrediction(np.where(edges.primitives == 2, np.nan, p.energy_consumed), p.energy_recovered)


class SignedRecovery(Linear):
    """Reports recovery as a negative energy instead of its magnitude."""

    def predict(self, edges):
        p = super().predict(edges)
        return EnergyPrediction(p.energy_consumed, -p.energy_recovered)


class Drifting(Linear):
    """Adds 1 J more on every call (hidden state)."""

    def __init__(self) -> None:
        self.calls = 0

    def predict(self, edges):
        self.calls += 1
        p = super().predict(edges)
        return EnergyPrediction(p.energy_consumed + self.calls, p.energy_recovered)


class BatchSizeDependent(Linear):
    """Adds 1 J per edge in the batch: predictions of a batch depend on what else is in it."""

    def predict(self, edges):
        p = super().predict(edges)
        return EnergyPrediction(p.energy_consumed + len(edges), p.energy_recovered)


class EmptyGivesOne(Linear):
    """Answers an empty batch with one prediction."""

    def predict(self, edges):
        if len(edges) == 0:
            return EnergyPrediction(np.zeros(1), np.zeros(1))
        return super().predict(edges)


def test_a_well_behaved_model_passes(edges):
    assert check_energy_model(Linear(), edges) is None
    p = Linear().predict(edges.subset(np.array([0, 8])))
    np.testing.assert_array_equal(p.net, [10.0, 10.0 + 16.0 - 4.0])


@pytest.mark.parametrize(("model", "message"), [
    (NoName(), "an EnergyModel needs a str `name`"),
    (ReturnsTuple(), "predict returned tuple, not EnergyPrediction"),
    (WrongShape(), f"energy_consumed has shape (3,), expected ({N},)"),
    (IntegerEnergy(), "energy_recovered has dtype int64, expected float"),
    (NaNEnergy(), "energy_consumed has 1 non-finite values"),
    (SignedRecovery(), "energy_recovered has negative values (min -4 J)"),
    (Drifting(), "predicting the same edges twice gave different energies"),
    (BatchSizeDependent(), "energy_consumed: predicting the batch in two parts differs from the whole by up to 5 J"),
    (EmptyGivesOne(), "an empty batch must give empty predictions"),
], ids=lambda v: type(v).__name__ if not isinstance(v, str) else "")
def test_each_broken_model_fails_its_check(edges, model, message):
    with pytest.raises(AssertionError, match=f"^{re.escape(message)}$"):
        check_energy_model(model, edges)


def test_one_edge_is_too_few_to_check(edges):
    with pytest.raises(AssertionError, match=f"^{re.escape('check_energy_model needs at least 2 edges')}$"):
        check_energy_model(Linear(), edges.subset(slice(0, 1)))


class UphillForFree(Linear):
    """Predicts 1 J for any edge: far below what climbing a 10 % plane must cost."""

    def predict(self, edges):
        return EnergyPrediction(np.ones(len(edges)), np.zeros(len(edges)))


def test_the_bound_check_rejects_a_net_prediction_below_the_physics_floor():
    """Uphill on a 10 % plane the floor is ≈ (0.85·m·g·Δz + C_rr·m·g·L)/η_motor − slack ≈ 35 J; downhill it is
    negative, so the same constant model passes there, and an off-map batch is not checked at all."""
    terrain = plane_terrain(size=8.0, slope=0.1)
    up = EdgeBatch(np.tile([3.0, 4.0, 0.0], (9, 1)), np.arange(9), terrain)
    down = EdgeBatch(np.tile([5.0, 4.0, np.pi], (9, 1)), np.arange(9), terrain)
    floor = net_floor(up)
    spec, length = up.spec, up.lattice.length
    weight = spec.mass.total * 9.81
    rise = 0.1 * up.lattice.end_poses(up.poses, up.primitives)[:, 0] - 0.1 * 3.0
    dissipation = spec.contact.rolling_friction / spec.geometry.wheel_radius * weight * length
    expected = (weight * BOUND_RISE_FACTOR * rise + dissipation) / spec.motor.efficiency_forward - BOUND_SLACK_J
    np.testing.assert_allclose(floor, expected, rtol=1e-6)
    assert floor.min() > 20.0
    with pytest.raises(AssertionError, match=r"^net energy below the physics lower bound on 9 of 9 edges"):
        check_energy_model(UphillForFree(), up)
    check_energy_model(UphillForFree(), down)
    # The shared clamp raises E_c by the shortfall and keeps E_r (never bounded by the net drop).
    p = bound_prediction(EnergyPrediction(np.ones(9), np.full(9, 2.0)), floor)
    np.testing.assert_allclose(p.net, floor)
    np.testing.assert_array_equal(p.energy_recovered, 2.0)
    check_energy_model(type("Clamped", (UphillForFree,), {"predict": lambda s, e: bounded(
        UphillForFree.predict(s, e), e)})(), up)
