"""End to end on a real (tiny) collected dataset: collect → features → RampModel / Conv1D → Table I.

The simulator model evaluated on the dataset it collected reproduces the recorded energies exactly (same physics,
deterministic rollouts), which checks that datasets, lazy terrains, features and evaluation line up.
"""

from __future__ import annotations

import numpy as np
import pytest

from joulepath.evaluation.table1 import evaluate_table1
from joulepath.models import Conv1DEnergyModel, RampModel, SimulatorModel, check_energy_model
from joulepath.models.data import chord_inclination, load_dataset
from joulepath.terrain import HeightMap


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    from joulepath.sim.collection import collect
    from joulepath.terrain.io import write

    root = tmp_path_factory.mktemp("pipeline")
    res = 0.0625
    xs = np.arange(int(8 / res) + 1) * res
    X, Y = np.meshgrid(xs, xs)
    write(HeightMap(0.12 * X + 0.04 * np.sin(2.5 * X) * np.cos(1.7 * Y), res), root / "bumpy.npz")
    collect(root / "bumpy.npz", root / "ds", 8, 0, shard_size=8)
    return root / "ds"


def test_sim_model_reproduces_the_dataset(collected):
    data = load_dataset(collected)
    assert len(data) >= 6
    sim = SimulatorModel()
    table = evaluate_table1({"sim": sim}, [data])
    m = table.to_json()["datasets"][data.name]["models"]["sim"]
    assert m["total"]["mae"] < 1e-9 and m["consumption"]["mae"] < 1e-9 and m["recovery"]["mae"] < 1e-9
    check_energy_model(sim, data.take(np.arange(2)).edges())


def test_sim_model_uses_the_dataset_timestep(collected):
    """A dataset collected at a 2 ms step is reproduced by the default sim model (it adopts the 2 ms step)."""
    from joulepath.sim.collection import collect

    root = collected.parent
    collect(root / "bumpy.npz", root / "ds2ms", 3, 4, shard_size=3, timestep=0.002)
    data = load_dataset(root / "ds2ms")
    assert data.timestep == 0.002
    m = evaluate_table1({"sim": SimulatorModel()}, [data]).to_json()["datasets"][data.name]["models"]["sim"]
    assert m["total"]["mae"] < 1e-9


def test_ramp_and_conv1d_fit_real_data(collected):
    data = load_dataset(collected)
    f = data.features
    ramp = RampModel().fit(f.pitch, f.roll, data.curvature, data.energy_consumed, data.energy_recovered, data.speed)
    theta, d = chord_inclination(data)
    ramp.fit_heuristic(theta, d, data.energy_consumed - data.energy_recovered)
    assert np.all(ramp.heuristic_(theta, d) <= data.energy_consumed - data.energy_recovered + 1e-9)
    # Driving up a 12 % slope must cost more than the flat-ground rolling term alone.
    uphill = theta > 3
    assert np.all(ramp.predict(data.edges()).net[uphill] > 0)
    conv = Conv1DEnergyModel(epochs=2, learning_rate=1e-3, val_fraction=0.25).fit(
        f.grids, data.energy_consumed, data.energy_recovered)
    check_energy_model(conv, data.edges())
    check_energy_model(ramp, data.edges())


@pytest.mark.slow
def test_ramp_model_fits_simulated_planes(tmp_path):
    """On simulated planar ramps (two planes, 8 % and 18 %, 96 random edges) the RampModel explains ≥ 99 % of the
    net energy and its gravity coefficient is within 15 % of m·g (the paper: R² 0.996 on its Ramps set)."""
    from joulepath.rover import default_spec
    from joulepath.sim.collection import collect
    from joulepath.terrain.io import write

    res = 0.0625
    xs = np.arange(int(8 / res) + 1) * res
    X, Y = np.meshgrid(xs, xs)
    sets = []
    for slope in (0.08, 0.18):
        write(HeightMap(slope * X + 0.3 * slope * Y, res), tmp_path / f"plane{slope}.npz")
        collect(tmp_path / f"plane{slope}.npz", tmp_path / f"ds{slope}", 48, 1, shard_size=48)
        sets.append(load_dataset(tmp_path / f"ds{slope}"))
    cat = {k: np.concatenate([getattr(d, k) for d in sets]) for k in
           ("curvature", "speed", "energy_consumed", "energy_recovered")}
    pitch = np.concatenate([d.features.pitch for d in sets])
    roll = np.concatenate([d.features.roll for d in sets])
    ramp = RampModel().fit(pitch, roll, cat["curvature"], cat["energy_consumed"], cat["energy_recovered"],
                           cat["speed"])
    from joulepath.evaluation.metrics import energy_metrics

    p = ramp.predict_arrays(pitch, roll, cat["curvature"], cat["speed"])
    m = energy_metrics(cat["energy_consumed"], cat["energy_recovered"], p.energy_consumed, p.energy_recovered)
    mg = default_spec().mass.total * 9.81
    print(ramp.coef_, m)
    assert m["total"]["r2"] >= 0.99
    assert abs(ramp.coef_.a_g - mg) <= 0.15 * mg
