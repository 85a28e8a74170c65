"""`joulepath plan` and `joulepath benchmark-planner` end to end on a small terrain with a hand-made RampModel."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import grid_map

from joulepath.cli import _register, run
from joulepath.models.ramp import Heuristic, RampCoefficients, RampModel
from joulepath.terrain import io

TAN5 = np.tan(np.radians(5.0))


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("plancli")
    hm = grid_map(10.0, fn=lambda x, y: TAN5 * x)  # 5° ramp rising towards +x
    terrain = d / "ramp5.npz"
    io.write(hm, terrain)
    model = RampModel()
    # Steady-state coefficients of a 25 kg rover (a_g = m·g, a_rr = 0.02·m·g) and the paper's heuristic constants.
    model.coef_ = RampCoefficients(a_g=245.25, a_rr=4.905, a_k=0.5, s=2.0)
    model.heuristic_ = Heuristic(G_up=6.13, G_down=1.18, beta=1.90)
    ramp = model.save(d / "ramp.json")
    _register()
    return terrain, ramp


def test_plan_writes_issue5_json_and_plot(files, tmp_path):
    terrain, ramp = files
    out, png = tmp_path / "plan.json", tmp_path / "plan.png"
    rc = run(["plan", "--terrain", str(terrain), "--start", "2,5,0", "--goal", "6.125,5", "--model", str(ramp),
              "--model", str(ramp), "--heuristic-constants", str(ramp), "--out", str(out), "--plot", str(png)])
    assert rc == 0
    doc = json.loads(out.read_text())
    assert len(doc["plans"]) == 2
    e = doc["plans"][0]
    for key in ("model", "found", "poses", "primitives", "edges", "predicted_energy", "nodes_expanded",
                "node_time_s", "total_time_s"):
        assert key in e
    assert e["found"] and len(e["poses"]) == len(e["primitives"]) + 1 == len(e["edges"]) + 1
    net = sum(d["energy_consumed"] - d["energy_recovered"] for d in e["edges"])
    assert e["predicted_energy"] == pytest.approx(net, rel=1e-12)
    # Uphill on a 5° ramp: each 1.375 m edge must at least lift 25 kg by 1.375·sin 5° (≈ 29 J at η = 0.83).
    assert e["predicted_energy"] > len(e["edges"]) * 25 * 9.81 * 1.375 * np.sin(np.radians(5)) / 0.83 * 0.9
    assert doc["plans"][1]["primitives"] == e["primitives"]  # same model twice: same plan
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--start", "-3,5,0", "--goal", "6,5"], "off the map"),
        (["--start", "2,5", "--goal", "6,5"], "--start"),
        (["--start", "2,5,0", "--goal", "60,5"], "goal"),
        (["--start", "2,5,0", "--goal", "6,5", "--heuristic", "magic"], "--heuristic"),
    ],
)
def test_plan_bad_input_exits_2_with_one_line(files, capsys, args, needle):
    terrain, ramp = files
    rc = run(["plan", "--terrain", str(terrain), "--model", str(ramp), "--heuristic-constants", str(ramp), *args])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1


def test_plan_verify_adds_real_energy(files, tmp_path):
    terrain, ramp = files
    out = tmp_path / "plan.json"
    rc = run(["plan", "--terrain", str(terrain), "--start", "2,5,0", "--goal", "4.75,5", "--model", str(ramp),
              "--heuristic-constants", str(ramp), "--verify", "--out", str(out)])
    assert rc == 0
    e = json.loads(out.read_text())["plans"][0]
    real = sum(d["real_energy_consumed"] - d["real_energy_recovered"] for d in e["edges"])
    assert e["real_energy"] == pytest.approx(real, rel=1e-12)
    # The simulator climbs the same 5° ramp: real energy is positive and within a factor 2 of the ramp model's.
    assert 0.5 * e["predicted_energy"] < e["real_energy"] < 2.0 * e["predicted_energy"]
