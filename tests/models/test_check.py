"""check_energy_model over every model, and load_model's names (broken models: test_check_broken.py)."""

from __future__ import annotations

import numpy as np
import pytest
from models_synth import plane_terrain, synthetic_edges

from joulepath.errors import ModelFileError
from joulepath.features.edges import EdgeBatch
from joulepath.models import RampModel, SimulatorModel, check_energy_model, load_model, load_models


@pytest.fixture(scope="module")
def ramp(data):
    return RampModel().fit(data["pitch"], data["roll"], data["curvature"], data["ec"], data["er"])


@pytest.mark.parametrize("variant", ["conv1d", "conv1d+"])
def test_conv1d_models_pass_on_synthetic_features(data, terrain, small_models, variant):
    check_energy_model(small_models[variant], synthetic_edges(data, terrain, np.arange(200)))
    check_energy_model(small_models[variant], synthetic_edges(data, terrain, np.arange(120)))  # torch vs numpy halves
    check_energy_model(small_models[variant], synthetic_edges(data, terrain, np.arange(9)))  # planner-sized


def test_ramp_model_passes(data, terrain, ramp):
    check_energy_model(ramp, synthetic_edges(data, terrain, np.arange(100)))


@pytest.mark.parametrize("name", ["conv1d", "conv1d+", "ramp"])
def test_models_pass_on_real_features_of_a_plane(small_models, ramp, name):
    """End to end through joulepath.features on a 10 % plane: the 9 successors of a node."""
    terrain = plane_terrain(slope=0.1)
    edges = EdgeBatch(np.tile([4.0, 4.0, 0.3], (9, 1)), np.arange(9), terrain)
    model = ramp if name == "ramp" else small_models[name]
    check_energy_model(model, edges)
    assert np.isfinite(edges.features.grids).all()
    if name == "ramp":
        # Uphill along +x: the ramp model must predict more energy going up than down the same plane.
        down = EdgeBatch(np.tile([4.0, 4.0, np.pi + 0.3], (9, 1)), np.arange(9), terrain)
        assert (ramp.predict(edges).net > ramp.predict(down).net).all()


def test_simulator_model_passes_on_a_tiny_map():
    terrain = plane_terrain(size=5.0, slope=0.05, res=0.05)
    model = SimulatorModel()
    edges = EdgeBatch(np.array([[2.5, 2.5, 0.0], [2.5, 2.5, np.pi]]), np.array([4, 4]), terrain)
    check_energy_model(model, edges)
    p = model.predict(edges)
    assert (model.last_status_ == "ok").all()
    assert p.net[0] > p.net[1]  # uphill costs more than downhill
    assert len(model._sims) == 1  # one simulator per terrain, reused


def test_load_model_names():
    assert isinstance(load_model("sim"), SimulatorModel)
    models = load_models(["sim", "sim"])  # one label each, as Table I's columns need
    assert list(models) == ["sim", "sim#2"] and all(isinstance(m, SimulatorModel) for m in models.values())
    with pytest.raises(ModelFileError, match="no such model file"):
        load_model("nonsense")
    with pytest.raises(ModelFileError, match="unknown model file type"):
        load_model(__file__)
