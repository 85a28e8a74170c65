"""`joulepath demo`: mission terrain → plans → per-edge check and closed-loop drive → report, on the library and
through the CLI.

The CLI tests pass models trained here on physical synthetic data (`synth_models.trained_models`) as files and a
short ``--distance`` so they stay fast; the default 30 m mission with the shipped models is the slow test.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from synth_models import trained_models  # noqa: E402

from joulepath.cli import run  # noqa: E402
from joulepath.evaluation.demo import (  # noqa: E402
    ROUGHNESS_RMS,
    DemoProblem,
    add_roughness,
    choose_window,
    real_terrain,
    run_demo,
)
from joulepath.lattice import Lattice  # noqa: E402
from joulepath.planning import DEFAULT_GRID, DEFAULT_TOLERANCE  # noqa: E402
from joulepath.terrain import HeightMap  # noqa: E402

REAL = Path("/work/shared/data/real")
if not REAL.is_dir():
    REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real"


@pytest.fixture(scope="module")
def model_files(tmp_path_factory):
    conv, ramp = trained_models(seed=0)
    d = tmp_path_factory.mktemp("models")
    return conv.save(d / "conv1d.ckpt"), ramp.save(d / "ramp.json")


def _check_chain(poses: np.ndarray, prims: np.ndarray, start, goal) -> None:
    lat = Lattice()
    np.testing.assert_allclose(poses[0], start, atol=1e-6)
    ends = lat.end_poses(poses[:-1], prims)
    # lattice mode: each edge ends in the cell (and heading bin) of the next pose
    assert np.all(np.abs(ends[:, :2] - poses[1:, :2]) <= DEFAULT_GRID.cell / 2 + 1e-6)
    dyaw = np.angle(np.exp(1j * (ends[:, 2] - poses[1:, 2])))
    assert np.all(np.abs(dyaw) <= np.pi / DEFAULT_GRID.heading_bins + 1e-6)
    assert np.hypot(*(poses[-1, :2] - goal)) <= DEFAULT_TOLERANCE + 1e-9


def test_demo_cli_end_to_end(tmp_path, model_files, capsys):
    conv, ramp = model_files
    out = tmp_path / "demo"
    rc = run(["demo", "--out", str(out), "--models", f"{conv},{ramp}", "--problems", "1", "--seed", "3",
              "--distance", "4"])
    stdout, stderr = capsys.readouterr()
    assert rc == 0, stderr
    assert f"report: {out / 'report.html'}" in " ".join(stdout.split())
    for name in ("report.md", "report.html", "report.json", "paths.png", "energy.png"):
        assert (out / name).is_file()
    rep = json.loads((out / "report.json").read_text())
    assert [p["model"] for p in rep["plans"]] == ["conv1d", "ramp"]
    for p in rep["plans"]:
        assert p["found"], p
        poses, prims = np.array(p["poses"]), np.array(p["primitives"])
        _check_chain(poses, prims, poses[0], np.array([0.0, 0.0]) + poses[-1, :2])
        # predicted and real totals are the sums of their edges; real comes from the simulator (E_c > 0 on
        # every edge: the wheels always do work against rolling resistance)
        assert p["predicted_energy"] == pytest.approx(sum(p["energy_consumed"]) - sum(p["energy_recovered"]))
        real_c, real_r = np.array(p["real_energy_consumed"]), np.array(p["real_energy_recovered"])
        assert real_c.shape == prims.shape and np.all(real_c > 0) and np.all(real_r >= 0)
        assert p["real_energy"] == pytest.approx(float(real_c.sum() - real_r.sum()))
        # the closed-loop drive: issue-10 keys; completed, its net energy is consumed − recovered, and its
        # per-edge energies sum to it (wheels and steering motor)
        d = p["driven"]
        assert set(d) == {"status", "energy", "energy_consumed", "energy_recovered", "per_edge", "goal_miss_m",
                          "cross_track_rms_m", "cross_track_max_m", "duration_s", "approach_energy"}
        assert np.isfinite(d["approach_energy"]) and d["goal_miss_m"] <= 0.3  # the terminal approach, apart
        assert d["status"] == "ok" and p["problem"] == "P1"
        assert d["energy"] == pytest.approx(d["energy_consumed"] - d["energy_recovered"])
        assert sum(d["per_edge"]) == pytest.approx(d["energy"], rel=1e-9, abs=1e-9)
        assert len(d["per_edge"]) == len(prims) and d["energy_consumed"] > 0
        # 0.2 m/s over k arcs of 1.375 m: the drive takes about k·6.9 s
        assert d["duration_s"] == pytest.approx(len(prims) * 1.375 / 0.2, rel=0.25)
    row = {r["model"]: r for r in rep["headline"]}
    assert row["ramp"]["error"] == pytest.approx(row["ramp"]["predicted_energy"] - row["ramp"]["real_energy"])
    drv = {p["model"]: p["driven"]["energy"] for p in rep["plans"]}
    assert row["ramp"]["driven_energy"] == pytest.approx(drv["ramp"])
    s = rep["summary"]
    assert s["problems"] == ["P1"] and s["candidate"] == "conv1d" and s["baseline"] == "ramp"
    assert s["saving_j"] == pytest.approx(drv["ramp"] - drv["conv1d"])
    assert s["saving_pct"] == pytest.approx(100 * (drv["ramp"] - drv["conv1d"]) / drv["ramp"])
    b = rep["battery"]
    assert b["budget_j"] == pytest.approx(1800.0) and b["confidence"] == 0.95
    assert [r["within_budget_driven"] for r in b["per_plan"]] == [v <= 1800.0 for v in drv.values()]
    # models from files without a fitted spread: no "within budget at P" (never a made-up probability)
    assert all(r["within_budget"] is None for r in b["per_plan"]) and "not assessed" in " ".join(stdout.split())
    assert (out / "route.png").is_file()
    assert "predicted" in stdout and "P1 conv1d: found" in stdout and "P1 ramp: found" in stdout
    assert "against ramp" in " ".join(stdout.split())


def test_demo_problems_share_start_and_goal(tmp_path, model_files):
    from joulepath.models import load_model

    conv, ramp = (load_model(p) for p in model_files)
    prob = DemoProblem("P1", np.array([6.0, 6.0, 0.0]), np.array([9.0, 6.0]))
    res = run_demo(tmp_path / "d", models=[conv, ramp], problems=[prob], seed=0, size=16.0, drive=False)
    assert len(res.plans) == 2
    for e in res.plans:
        assert e.found and e.problem == "P1"
        _check_chain(e.poses, e.primitives, prob.start, prob.goal)
        assert e.verification is not None and np.isfinite(e.real_energy)
    # the same edge driven from the same pose gets the same real energy, whichever model planned it
    a, b = res.plans
    if len(a.primitives) and len(b.primitives) and a.primitives[0] == b.primitives[0]:
        assert a.verification.energy_consumed[0] == pytest.approx(b.verification.energy_consumed[0], rel=1e-9)
    page = res.files["html"].read_text()
    assert str(round(float(a.poses[1, 0]), 4)) in page


@pytest.mark.slow
def test_demo_with_simulator_planner_has_zero_error(tmp_path, model_files):
    """DynSim's cost is the simulator's energy of each edge from its nominal start pose, which is also the real
    energy: its prediction error is exactly zero (paper, Table II) — provided the check drives the exact poses
    (poses rounded to 1 µm, as in plan.json, already change an edge's energy by ~1e-4 J)."""
    from joulepath.models import SimulatorModel, load_model

    conv, ramp = (load_model(p) for p in model_files)
    res = run_demo(tmp_path / "d", models=[conv, ramp, SimulatorModel()], n_problems=1, distances=(6.0,),
                   sim_max_nodes=30, sim_leg=3.0, seed=0, size=16.0)
    # DynSim plans only the leg (P1-leg), and so does every other model: that leg is compared like with like
    assert sorted(e.problem for e in res.plans if e.model == "sim") == ["P1-leg"]
    assert {e.model for e in res.plans if e.problem == "P1-leg"} == {"conv1d", "ramp", "sim"}
    assert {r["model"] for r in res.headline} == {"conv1d", "ramp"}  # the missions' headline
    sim = next(e for e in res.plans if e.model == "sim")
    if sim.found:
        np.testing.assert_allclose(sim.energy_net, sim.verification.energy_net, rtol=1e-12, atol=1e-9)
        from joulepath.evaluation.report import headline_table

        row = next(r for r in headline_table([e for e in res.plans if e.problem == "P1-leg"]) if r["model"] == "sim")
        assert abs(row["error"]) < 1e-9
    assert 'id="leg"' in res.files["html"].read_text()


def test_real_terrain_resampled_window():
    for name in ("hirise_mars_crater_wall_1m.npy", "Pozo_USGS_UTM11_NAD83_cat17_clg_cl2_1m.tif"):
        path = REAL / name
        if not path.exists():
            pytest.skip(f"{path} is absent")
        t = real_terrain(path, seed=0, size=16.0)
        hm = t.heightmap
        assert hm.resolution == 0.0625 and hm.shape == (257, 257)
        assert np.isfinite(hm.z).all()
        assert len(t.cloud) == pytest.approx(256 * 16 * 16, rel=0.01)
        # the same window without roughness differs by the documented roughness (RMS 5 mm)
        smooth = real_terrain(path, seed=0, roughness=0.0, size=16.0).heightmap
        assert np.std(hm.z - smooth.z) == pytest.approx(ROUGHNESS_RMS, rel=1e-6)
        # bilinear resampling of a metre grid: the smooth map is piecewise linear between the survey's samples
        step = int(round(1.0 / 0.0625))
        row = smooth.z[0, :]
        mid = row[step // 2 : -step : step]
        ends = 0.5 * (row[0:-step:step] + row[step::step])
        if name.endswith(".tif"):
            np.testing.assert_allclose(mid[: len(ends)], ends[: len(mid)], atol=1e-6)


def test_add_roughness_and_window_choice():
    hm = HeightMap(np.zeros((100, 100)), 0.0625)
    r = add_roughness(hm, 0.01, seed=1)
    assert np.std(r.z) == pytest.approx(0.01)
    np.testing.assert_array_equal(r.z, add_roughness(hm, 0.01, seed=1).z)
    # lag-1 correlation is high for a 12.5 cm correlation length on 6.25 cm cells
    c = np.corrcoef(r.z[:, :-1].ravel(), r.z[:, 1:].ravel())[0, 1]
    assert c > 0.7
    # a map steep on its left half and flat on its right: the flattest window is chosen
    x = np.arange(81) * 1.0
    z = np.where(x[None, :] < 40, 0.5 * x[None, :], 20.0) + 0 * x[:, None]
    xmin, _ = choose_window(HeightMap(z, 1.0), 16.0)
    assert xmin >= 40


def test_demo_bad_terrain_file(tmp_path, capsys):
    bad = tmp_path / "bad.npy"
    bad.write_bytes(b"not numpy")
    rc = run(["demo", "--out", str(tmp_path / "o"), "--terrain", str(bad), "--models", "sim"])
    _, err = capsys.readouterr()
    assert rc == 2 and "bad.npy" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    rc = run(["demo", "--out", str(tmp_path / "o"), "--terrain", str(tmp_path / "none.tif")])
    _, err = capsys.readouterr()
    assert rc == 2 and "no such file" in err
    rc = run(["demo", "--out", str(tmp_path / "o"), "--models", str(tmp_path / "missing.ckpt")])
    _, err = capsys.readouterr()
    assert rc == 2 and "missing.ckpt" in err and len(err.strip().splitlines()) == 1
    assert re.search(r"error", err)


def test_mission_terrain_has_rough_and_smooth_parts():
    """The default mission terrain: where the mask says rough, the ground is the rocky `met` map; where it says
    smooth, the gentle rock-free one. Its rough parts are rougher (local-plane residual) and steeper."""
    from joulepath.evaluation.demo import DEMO_SIZE, demo_terrain, rough_mask

    t = demo_terrain(0)
    hm = t.heightmap
    assert hm.shape == (641, 641) and (hm.bounds[2] - hm.bounds[0]) == pytest.approx(DEMO_SIZE)
    w = rough_mask(hm.shape, hm.resolution, 0)
    assert 0.3 < float((w > 0.5).mean()) < 0.7  # about half of each
    slope = np.degrees(hm.slope())
    assert np.median(slope[w > 0.9]) > 1.5 * np.median(slope[w < 0.1])
    np.testing.assert_array_equal(hm.z, demo_terrain(0).heightmap.z)  # same seed, same bytes


def test_demo_missions_are_25_to_40_m_and_valid():
    from joulepath.evaluation.demo import DEMO_DISTANCES, demo_problems, demo_terrain
    from joulepath.models import load_model
    from joulepath.planning import Planner

    t = demo_terrain(0)
    probs = demo_problems(Planner(load_model("ramp"), t), n=3, seed=0)
    assert [p.distance for p in probs] == pytest.approx(list(DEMO_DISTANCES), abs=1e-3)
    assert all(25.0 <= p.distance <= 40.0 for p in probs)


@pytest.mark.slow
def test_default_demo_conv1d_drives_cheaper_than_ramp(tmp_path):
    """The done-means of issue 16 on the default mission (shipped models): both models drive it to completion
    and Conv1D's driven energy is below RampModel's."""
    rc = run(["demo", "--out", str(tmp_path / "d")])
    assert rc == 0
    rep = json.loads((tmp_path / "d" / "report.json").read_text())
    assert sorted({p["problem"] for p in rep["plans"] if p["model"] == "conv1d"}) == sorted(
        {p["problem"] for p in rep["plans"] if p["model"] == "ramp"})
    assert all(p["driven"]["status"] == "ok" for p in rep["plans"])
    assert rep["summary"]["saving_j"] > 0
    # the shipped models carry a fitted spread: the battery line is a probability at the stated confidence
    for p in rep["plans"]:
        assert 0.0 <= p["p_within_budget"] <= 1.0 and p["within_budget"] == (p["p_within_budget"] >= 0.95)
        assert p["energy_quantile"] > p["budget"]["energy_mean_j"]  # the 95 % quantile lies above the mean
