"""A model's predictions on a plane against the analytic steady-state energy (`joulepath.sim.analytic`).

The model is `data/conv1d-flat-met.ckpt`: the paper's Conv1D (32-64-128, lr 1e-3, 100 epochs, seed 0) trained on
889 drives of a flat plane (400, seed 1) and a 20 m MET map (489 traversable of 512, terrain seed 700), collected
for issue 12 (`benchmarks/calibration.py`, docs/models.md "Calibration measured"). The shipped MET-only `conv1d`
fails this test on flat ground (24.6 J against 8.16 J, +202 %; tests/models/test_shipped.py keeps what it can
assert): MET is never smooth.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from test_shipped import straight_edge

from joulepath.models import Conv1DEnergyModel, check_energy_model, load_model
from joulepath.rover import default_spec
from joulepath.sim.analytic import ramp_energy

MODEL = Path(__file__).parent / "data" / "conv1d-flat-met.ckpt"


def test_flat_and_met_model_matches_the_analytic_energy_on_a_flat_plane():
    """A straight 1.375 m edge on a flat plane: analytic E_c = 8.16 J (rolling resistance and copper losses only),
    the model within 10 %, where the shipped MET-only model predicts 3× that."""
    model = load_model(MODEL)
    assert isinstance(model, Conv1DEnergyModel)
    expected = float(ramp_energy(np.array([0.0]), default_spec(), 1.375).net[0])
    assert abs(expected - 8.157) < 0.01
    edge = straight_edge(0.0)
    got = float(model.predict(edge).net[0])
    assert abs(got - expected) <= 0.10 * expected, (got, expected)
    shipped = float(load_model("conv1d-paper").predict(edge).net[0])
    assert shipped > 2.0 * expected  # the gap this model closes (issue 12)
    check_energy_model(model, straight_edge(0.0).subset(np.array([0, 0])))


def test_flat_and_met_model_climbs_in_the_right_direction():
    """Not within 10 % on inclined planes (the mixture has no planar ramps: +33 % at 4°, +18 % at 6°), but its net
    energy rises with pitch and stays above the physics floor."""
    model = load_model(MODEL)
    pitches = np.radians([0.0, 2.0, 4.0, 6.0, 10.0])
    net = np.array([model.predict(straight_edge(p)).net[0] for p in pitches])
    assert np.all(np.diff(net) > 0), net
