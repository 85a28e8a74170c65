"""`joulepath plan` and `joulepath benchmark-planner` end to end on a small terrain with a hand-made RampModel."""

from __future__ import annotations

import json

import numpy as np
import pytest
from planning_support import grid_map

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
        (["--start", "2,5,0", "--goal", "6,5", "--cell", "-0.5"], "--cell"),
        (["--start", "2,5,0", "--goal", "6,5", "--max-reopen", "-3"], "--max-reopen"),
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
    # The closed-loop drive of the whole path is reported separately ("driven"), per edge and in total.
    c = e["driven"]
    assert len(c["per_edge"]) == len(e["edges"])
    assert c["energy"] == pytest.approx(sum(c["per_edge"]), rel=1e-9)


def test_benchmark_planner_same_problems_resumable_table(files, tmp_path):
    terrain, ramp = files
    ramp2 = tmp_path / "ramp2.json"
    ramp2.write_text(ramp.read_text())
    out = tmp_path / "bench"
    argv = ["benchmark-planner", "--terrain", str(terrain), "--problems", "2", "--models", f"{ramp},{ramp2}",
            "--seed", "3", "--min-distance", "3", "--max-distance", "4", "--heuristic-constants", str(ramp),
            "--no-verify", "--out", str(out)]
    assert run(argv) == 0
    results = sorted((out / "results").glob("*.json"))
    assert [f.name for f in results] == ["p000-ramp.json", "p000-ramp2.json", "p001-ramp.json", "p001-ramp2.json"]
    a, b = (json.loads(f.read_text()) for f in results[:2])
    assert a["start"] == b["start"] and a["goal"] == b["goal"] and 3 <= a["distance"] <= 4
    assert a["primitives"] == b["primitives"]  # identical models on the same problem
    table = json.loads((out / "table2.json").read_text())
    assert table["n_common"] == 2 and [r["model"] for r in table["rows"]] == ["ramp", "ramp2"]
    row = table["rows"][0]
    per_problem = [json.loads(f.read_text()) for f in results[::2]]
    assert row["nodes_expanded"] == sum(e["nodes_expanded"] for e in per_problem)
    assert row["predicted_energy"] == pytest.approx(sum(e["predicted_energy"] for e in per_problem))
    assert row["real_energy"] is None and row["mse"] is None  # not verified
    # --resume keeps finished results byte for byte and rebuilds the same table.
    stamps = [f.stat().st_mtime_ns for f in results]
    assert run([*argv, "--resume"]) == 0
    assert [f.stat().st_mtime_ns for f in results] == stamps
    assert json.loads((out / "table2.json").read_text()) == table
    # Resuming with another seed would mix problems: refused.
    argv[argv.index("--seed") + 1] = "4"
    assert run([*argv, "--resume"]) == 2
