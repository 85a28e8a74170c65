"""`joulepath drive`: a receding-horizon mission in the real simulator on a small smooth map (a 5° ramp), the
simulated rover set apart from the model's (``--rover``), and bad inputs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from joulepath.cli import _register, run
from joulepath.terrain import HeightMap, io

TAN5 = np.tan(np.radians(5.0))
ARGS = ["--start", "2,5,0", "--goal", "7.5,5.5", "--model", "ramp", "--replan-every", "2", "--max-edges", "8"]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("drivecli")
    x = np.arange(81) * 0.125
    terrain = io.write(HeightMap(TAN5 * np.meshgrid(x, x)[0], 0.125, (0.0, 0.0)), d / "ramp5.npz")  # 10 m, +x up
    from importlib import resources

    text = resources.files("joulepath.rover").joinpath("marcel.toml").read_text()
    heavy = d / "heavy.toml"  # the same rover with 50 % heavier axle bodies (18 → 27 kg of its 25 kg)
    heavy.write_text(text.replace('name = "marcel"', 'name = "heavy"').replace("front_axle = 9.0", "front_axle = 13.5")
                     .replace("rear_axle = 9.0", "rear_axle = 13.5"))
    _register()
    return terrain, heavy, d


@pytest.fixture(scope="module")
def default_mission(files):
    terrain, _, d = files
    out = d / "default" / "mission.json"
    out.parent.mkdir()
    assert run(["drive", "--terrain", str(terrain), *ARGS, "--out", str(out)]) == 0
    return json.loads(out.read_text()), out


def test_a_short_mission_reaches_the_goal_and_costs_what_was_predicted(default_mission, capsys):
    doc, out = default_mission
    assert doc["reached"] is True and doc["reason"] == "reached"
    assert len(doc["edges"]) == 4 and doc["replans"] == 1  # 5.5 m: 4 edges, re-planned once after 2
    assert all(e["status"] == "ok" for e in doc["edges"])
    assert np.hypot(*(np.array(doc["driven_path"][-1][:2]) - [7.5, 5.5])) <= 0.5
    pred, meas = doc["total_predicted_energy"], doc["total_measured_energy"]
    assert pred == pytest.approx(sum(e["predicted_energy"] for e in doc["edges"]), rel=1e-12)
    assert meas == pytest.approx(sum(e["measured_energy"] for e in doc["edges"]), rel=1e-12)
    # Up a 5° ramp the work against gravity dominates: 25 kg · g · 5.5 m · sin 5° / 0.83 ≈ 142 J, plus rolling;
    # the shipped RampModel (fitted on ramp drives) predicts the closed-loop drive within 20 % (measured 13.5 %
    # low: curvature changes, the steering motor and the wheel torques of the turns are not in it).
    assert 142.0 < meas < 230.0
    assert abs(pred - meas) <= 0.20 * meas
    # the report beside mission.json
    for suffix, size in ((".png", 20_000), (".html", 20_000)):
        assert out.with_suffix(suffix).stat().st_size > size
    assert "data:image/png;base64," in out.with_suffix(".html").read_text()


def test_a_heavier_simulated_rover_measures_more_energy(files, default_mission):
    terrain, heavy, d = files
    base, _ = default_mission
    out = d / "heavy" / "mission.json"  # its directory does not exist yet: created
    assert run(["drive", "--terrain", str(terrain), *ARGS, "--rover", str(heavy), "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    # the model (planning for the default rover) plans the same first path; the heavier truth pays more for it:
    # 34 kg instead of 25 kg, so about 34/25 of the climbing work
    assert [e["primitive"] for e in doc["edges"][:2]] == [e["primitive"] for e in base["edges"][:2]]
    assert [e["predicted_energy"] for e in doc["edges"][:2]] == [e["predicted_energy"] for e in base["edges"][:2]]
    for a, b in zip(doc["edges"][:2], base["edges"][:2], strict=True):
        assert 1.2 * b["measured_energy"] < a["measured_energy"] < 1.5 * b["measured_energy"]
    assert doc["total_measured_energy"] > 1.2 * base["total_measured_energy"]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--start", "2,5", "--goal", "7.5,5.5"], "--start"),
        (["--start", "2,5,0", "--goal", "60,5"], "goal"),
        (["--start", "-3,5,0", "--goal", "7.5,5.5"], "off the map"),
        (["--start", "2,5,0", "--goal", "7.5,5.5", "--replan-every", "0"], "--replan-every"),
        (["--start", "2,5,0", "--goal", "7.5,5.5", "--max-edges", "-1"], "--max-edges"),
        (["--start", "2,5,0", "--goal", "7.5,5.5", "--rover", "missing.toml"], "--rover"),
        (["--start", "2,5,0", "--goal", "7.5,5.5", "--rover", "BROKEN"], "--rover"),
        (["--start", "2,5,0", "--goal", "7.5,5.5", "--model", "nosuchmodel"], "nosuchmodel"),
    ],
)
def test_drive_bad_input_exits_2_with_one_line(files, tmp_path, capsys, args, needle):
    terrain, _, _ = files
    broken = tmp_path / "broken.toml"
    broken.write_text('name = "x"\n[geometry]\nwheelbase = 0.6\n')
    args = [str(broken) if a == "BROKEN" else a for a in args]
    if "--model" not in args:
        args += ["--model", "ramp"]
    rc = run(["drive", "--terrain", str(terrain), *args, "--out", str(tmp_path / "m.json")])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1
    assert not (tmp_path / "m.json").exists()


def test_adapt_to_a_heavier_rover_says_so_and_learns_from_the_first_edges(files, capsys):
    """--adapt with the heavier truth: the output names both rovers; the first plan's edges keep the unadapted
    prediction (recorded before driving), and after them the predictions rise towards what the heavier rover
    measured (the update is monotone in the residual: every residual so far was positive)."""
    terrain, heavy, d = files
    out = d / "adapt" / "mission.json"
    assert run(["drive", "--terrain", str(terrain), *ARGS, "--rover", str(heavy), "--adapt", "--battery-wh", "0.2",
                "--hotel-power", "2", "--out", str(out)]) == 0
    said = " ".join(capsys.readouterr().out.split())
    assert "adapting ramp (made for marcel" in said and "to the simulated rover heavy" in said
    doc = json.loads(out.read_text())
    edges = doc["edges"]
    assert doc["reached"] and len(edges) >= 3
    first = edges[:2]
    assert all(e["measured_energy"] > e["predicted_energy"] for e in first)  # the heavier rover pays more
    later = edges[2]
    plain_ratio = np.mean([e["predicted_energy"] / e["measured_energy"] for e in first])
    assert later["predicted_energy"] / later["measured_energy"] > plain_ratio
    # the battery state: 0.2 Wh less what was measured and 2 W of hotel load over 6.875 s per edge, then the
    # terminal approach at the goal (its energy and its hotel load)
    bat = doc["battery"]
    assert doc["approach_energy"] > 0.0 and doc["goal_miss_m"] <= 0.3
    used = sum(e["measured_energy"] + 2.0 * 6.875 for e in edges) + doc["approach_energy"]
    used += 2.0 * doc["approach_duration_s"]
    assert bat["start_wh"] == pytest.approx(0.2) and bat["end_wh"] == pytest.approx(0.2 - used / 3600.0)
    # every edge's σ was recorded before driving (ramp's shipped spread, then the posterior), and it shrinks
    assert all(e["predicted_std"] > 0 for e in edges) and edges[-1]["predicted_std"] < edges[0]["predicted_std"]
    assert len(doc["predicted_band"]["mean_j"]) == len(edges) and out.with_suffix(".energy.png").stat().st_size > 20_000
