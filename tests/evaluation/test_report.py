"""The report writer: files written, every path's numbers inside the HTML, no external resources."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from joulepath.evaluation.figures import MAX_SURFACE, decimate, hillshade
from joulepath.evaluation.report import headline_table, write_report
from joulepath.lattice import Lattice
from joulepath.planning.result import PlanResult
from joulepath.terrain import HeightMap, Terrain, sample_cloud


def _terrain(n: int = 321, res: float = 0.0625) -> Terrain:
    x = np.arange(n) * res
    xx, yy = np.meshgrid(x, x)
    z = 0.3 * np.sin(xx / 3.0) + 0.05 * xx + 0.2 * np.cos(yy / 4.0)
    hm = HeightMap(z, res, (0.0, 0.0))
    return Terrain(sample_cloud(hm, density=64.0, seed=0), hm, "synthetic")


def _chain(start, prims, model, ec_scale=1.0, real=True):
    lat = Lattice()
    poses = [np.asarray(start, dtype=float)]
    for p in prims:
        poses.append(lat.end_poses(poses[-1][None], np.array([p]))[0])
    ec = [10.0 * ec_scale + i for i in range(len(prims))]
    er = [1.0 * i for i in range(len(prims))]
    edges = [{"energy_consumed": c, "energy_recovered": r} for c, r in zip(ec, er, strict=True)]
    if real:
        for e in edges:
            e["real_energy_consumed"] = e["energy_consumed"] + 2.0
            e["real_energy_recovered"] = e["energy_recovered"]
    return {"model": model, "found": True, "poses": np.array(poses).tolist(), "primitives": list(prims),
            "edges": edges, "predicted_energy": float(sum(ec) - sum(er)), "nodes_expanded": 40,
            "node_time_s": 0.002, "total_time_s": 0.1, "start": list(start), "goal": poses[-1][:2].tolist()}


@pytest.fixture()
def plans():
    return [
        _chain((3.0, 3.0, 0.0), [4, 4, 5, 3], "conv1d"),
        _chain((3.0, 3.0, 0.0), [4, 3, 5, 4], "ramp", ec_scale=1.5),
        _chain((4.0, 10.0, 0.5), [4, 4], "sim"),
        {"model": "ramp", "found": False, "reason": "budget_exhausted", "poses": [], "primitives": [], "edges": [],
         "predicted_energy": None,
         "nodes_expanded": 7, "node_time_s": 0.001, "total_time_s": 0.02},
    ]


def test_headline_sums_edges(plans):
    rows = {r["model"]: r for r in headline_table(plans)}
    # conv1d: E_c = 10, 11, 12, 13; E_r = 0, 1, 2, 3 → net 40; real adds 2 J per edge → 48.
    assert rows["conv1d"]["predicted_energy"] == pytest.approx(40.0)
    assert rows["conv1d"]["real_energy"] == pytest.approx(48.0)
    assert rows["conv1d"]["error"] == pytest.approx(-8.0)
    assert rows["conv1d"]["error_pct"] == pytest.approx(-100 * 8 / 48)
    assert rows["conv1d"]["edge_mae"] == pytest.approx(2.0)
    assert rows["ramp"]["found"] == 1 and rows["ramp"]["problems"] == 2
    assert rows["ramp"]["planning_time_s"] == pytest.approx(0.12)
    assert rows["ramp"]["nodes_expanded"] == 47


def test_report_files_and_html(tmp_path, plans):
    files = write_report(tmp_path / "rep", _terrain(), plans, title="test report")
    for key in ("markdown", "html", "json", "paths_png", "energy_png"):
        assert files[key].is_file() and files[key].stat().st_size > 0
    for png in ("paths_png", "energy_png"):
        assert files[png].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = files["markdown"].read_text()
    assert "| conv1d | 1/1 | 40.0 | 48.0 | -8.0 |" in md
    assert "| – | ramp | budget_exhausted | 0 |" in md
    page = files["html"].read_text()
    # Self-contained: plotly.js inlined, no script/link/img loaded from elsewhere.
    assert "Plotly.newPlot" in page and len(page) > 1_000_000
    assert page.count("<td>budget_exhausted</td>") == 1 and page.count("<td>found</td>") == 3
    assert not re.search(r"""<(script|link|img|iframe)[^>]+(src|href)\s*=\s*["']?(https?:)?//""", page, re.I)
    assert "cdn.plot.ly/plotly" not in page.split("<script type=\"text/javascript\">")[0]
    # The embedded data holds every path's poses, primitives and energies.
    data = json.loads(re.search(r'<script type="application/json" id="joulepath-data">(.*?)</script>', page,
                                re.S).group(1))
    assert len(data["plans"]) == len(plans)
    for p, d in zip(plans, data["plans"], strict=True):
        assert d["model"] == p["model"]
        np.testing.assert_allclose(np.array(d["poses"]).reshape(-1, 3), np.array(p["poses"]).reshape(-1, 3),
                                   atol=1e-6)
        assert d["primitives"] == p["primitives"]
    # The plotly traces: one surface plus one 3D line per found path, drawn on the path's arcs.
    groups = re.findall(r'"legendgroup":"([^"]+)"', page)
    assert groups == ["conv1d", "ramp", "sim"]
    for p in plans[:3]:
        x0, y0 = p["poses"][0][:2]
        assert f"{round(x0, 4)}" in page and f"{round(y0, 4)}" in page


def test_lines_lie_above_surface(plans):
    from joulepath.evaluation.figures import LIFT, plotly_figure

    t = _terrain()
    fig = plotly_figure(t.heightmap, [PlanResult.from_json(p) for p in plans])
    lines = [tr for tr in fig.data if tr.type == "scatter3d"]
    for tr in lines:
        x, y, z = (np.asarray(v, dtype=float) for v in (tr.x, tr.y, tr.z))
        np.testing.assert_allclose(z - t.heightmap.height(x, y), LIFT, atol=1e-3)
        # consecutive samples of an arc are < 1.375 m / 12 apart plus rounding
        assert np.max(np.hypot(np.diff(x), np.diff(y))) < 0.2


def test_decimate_keeps_extent_and_limit():
    t = _terrain(n=450)
    x, y, z = decimate(t.heightmap)
    assert z.shape == (len(y), len(x)) and max(z.shape) <= MAX_SURFACE
    assert x[0] == t.heightmap.x[0] and x[-1] == t.heightmap.x[-1]
    assert y[-1] == t.heightmap.y[-1]


def test_hillshade_flat_and_facing_light():
    flat = HeightMap(np.zeros((10, 10)), 0.1)
    # a flat surface lit from 45° altitude has shade sin(45°)
    np.testing.assert_allclose(hillshade(flat), np.sin(np.pi / 4))
    xx, yy = np.meshgrid(np.arange(10) * 0.1, np.arange(10) * 0.1)
    # slope facing north-west (down towards -x, +y) at 45°: faces the default light (azimuth 315°, altitude 45°)
    z = (xx - yy) / np.sqrt(2)
    s = hillshade(HeightMap(z, 0.1))
    assert np.all(s > hillshade(HeightMap(-z, 0.1)))
    np.testing.assert_allclose(s, 1.0, atol=1e-9)


def _driven(p: dict, energies: list[float], status: str = "ok") -> dict:
    """``p`` with a driven record whose per-edge net energies are ``energies`` [J]."""
    e = sum(energies)
    p = dict(p)
    p["driven"] = {"status": status, "energy": e, "energy_consumed": e + 3.0, "energy_recovered": 3.0,
                   "per_edge": energies, "goal_miss_m": 0.2, "cross_track_rms_m": 0.02, "cross_track_max_m": 0.05,
                   "duration_s": 6.875 * len(energies)}
    return p


def _missions():
    out = []
    for pid, (c, r) in {"P1": (50.0, 60.0), "P2": (45.0, 40.0), "P3": (70.0, 100.0)}.items():
        for model, e in (("conv1d", c), ("ramp", r)):
            p = _chain((3.0, 3.0, 0.0), [4, 4], model)
            p["problem"] = pid
            out.append(_driven(p, [0.4 * e, 0.6 * e]))
    return out


def test_mission_summary_compares_the_same_problems():
    from joulepath.evaluation.report import mission_summary

    plans = _missions()
    s = mission_summary(plans)
    assert s["problems"] == ["P1", "P2", "P3"] and s["candidate"] == "conv1d" and s["baseline"] == "ramp"
    assert s["per_model"]["conv1d"]["driven"] == pytest.approx(165.0)
    assert s["per_model"]["ramp"]["driven"] == pytest.approx(200.0)
    assert s["saving_j"] == pytest.approx(35.0) and s["saving_pct"] == pytest.approx(17.5)
    pct = [100 * 10 / 60, 100 * -5 / 40, 100 * 30 / 100]
    assert s["saving_pct_spread"]["mean"] == pytest.approx(np.mean(pct))
    assert s["saving_pct_spread"]["std"] == pytest.approx(np.std(pct, ddof=1))
    assert s["wins"] == 2
    # predicted (20 J per plan, E_c 10 + 11, E_r 0 + 1) − driven, on the same problems
    assert s["per_model"]["conv1d"]["error"] == pytest.approx(60.0 - 165.0)
    # a faulted drive takes its problem out of the comparison for every model (never totalled)
    plans[2] = _driven(plans[2], [10.0, 5.0], status="tipped_over")
    s = mission_summary(plans)
    assert s["problems"] == ["P1", "P3"] and "conv1d tipped_over" in s["excluded"]["P2"]
    assert s["saving_j"] == pytest.approx(40.0)


def test_battery_summary_and_headline_driven_columns():
    from joulepath.evaluation.report import battery_summary, headline_lines, mission_summary

    plans = _missions()
    b = battery_summary(plans, battery_wh=0.025)  # 90 J
    assert b["budget_j"] == pytest.approx(90.0) and b["confidence"] is None
    within = {(r["model"], r["problem"]): r["within_budget_driven"] for r in b["per_plan"]}
    assert within[("conv1d", "P3")] is True and within[("ramp", "P3")] is False
    r = b["per_model"]["ramp"]
    assert (r["within"], r["of"], r["of_at_p"]) == (2, 3, 0) and r["max_used_pct"] == pytest.approx(100 * 100 / 90)
    rows = {r["model"]: r for r in headline_table(plans)}
    assert rows["ramp"]["driven_energy"] == pytest.approx(200.0) and rows["ramp"]["driven_ok"] == 3
    assert rows["ramp"]["driven_error"] == pytest.approx(60.0 - 200.0)
    text = " ".join(headline_lines(mission_summary(plans), b))
    assert "conv1d saves 35.0 J (17.5 %) against ramp" in text and "cheaper on 2 of 3" in text
    assert "not assessed" in text  # no plan has a path-energy distribution: no probability is made up
    # with the budget fields of joulepath.planning.budget on a plan, the line states P(E <= B)
    from joulepath.planning.result import PlanResult

    e = PlanResult.from_json(plans[0])
    e.within_budget, e.p_within_budget, e.energy_quantile = True, 0.99, 70.0
    b = battery_summary([e], battery_wh=0.025, confidence=0.95)
    assert b["per_model"]["conv1d"]["within_at_p"] == 1 and b["per_model"]["conv1d"]["min_p_within"] == 0.99
    assert "within budget at P = 0.95: conv1d 1/1" in " ".join(headline_lines(mission_summary([e]), b))


def test_report_with_driven_plans(tmp_path):
    plans = _missions()
    files = write_report(tmp_path / "rep", _terrain(), plans, title="driven", missions=["P1", "P2", "P3"])
    assert files["route_png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rep = json.loads(files["json"].read_text())
    assert [(p["model"], p["problem"]) for p in rep["plans"]] == [(p["model"], p["problem"]) for p in plans]
    assert all(p["driven"]["energy"] == pytest.approx(sum(p["driven"]["per_edge"])) for p in rep["plans"])
    page = files["html"].read_text()
    assert 'id="route-energy"' in page and 'id="missions"' in page
    md = files["markdown"].read_text()
    assert "| P3 | 20.0 | 70.0 | 20.0 | 100.0 | +30.0 (+30.0 %) |" in md
    assert "interval" not in page.split('id="route-energy"')[1].split("</script>")[0]  # none without a spread


def test_route_chart_shades_the_predicted_interval():
    from joulepath.evaluation.figures import plotly_route_figure
    from joulepath.planning.result import PlanResult

    e = PlanResult.from_json(_missions()[0])
    e.budget = {"confidence": 0.95, "route_interval_j": [[0.0, 8.0, 17.0], [0.0, 14.0, 27.0]]}
    fig = plotly_route_figure([e], [np.array([20.0, 30.0])], budget_j=100.0)
    band = next(t for t in fig.data if t.name == "conv1d predicted 90 % interval")
    # a closed polygon: the upper bound out, the lower bound back, over the route's 0, 1.375, 2.75 m
    assert list(band.y) == [0.0, 14.0, 27.0, 17.0, 8.0, 0.0]
    assert list(band.x) == pytest.approx([0.0, 1.375, 2.75, 2.75, 1.375, 0.0])
    battery = next(t for t in fig.data if t.name == "conv1d battery")
    assert list(battery.y) == [100.0, 80.0, 50.0]
