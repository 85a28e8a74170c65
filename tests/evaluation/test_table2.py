"""Table II aggregation on hand-made entries (numbers checked by hand)."""

from __future__ import annotations

import json

import pytest

from joulepath.evaluation.table2 import Table2, table2
from joulepath.planning.result import PlanResult


def entry(problem, model, pred, real, nodes=10, node_time=0.002, total=0.05, found=True):
    edges = [{"energy_consumed": p, "energy_recovered": 0.0, "real_energy_consumed": r, "real_energy_recovered": 0.0,
              "real_status": "ok"} for p, r in zip(pred, real, strict=True)]
    return PlanResult.from_json({"problem": problem, "model": model, "found": found, "edges": edges,
                                 "nodes_expanded": nodes, "node_time_s": node_time, "total_time_s": total,
                                 "reason": "found" if found else "no_path"})


def test_table2_pools_edges_of_common_problems():
    entries = [
        entry("p000", "conv1d", [10.0, 20.0], [12.0, 18.0], nodes=10, node_time=0.001),
        entry("p000", "sim", [11.0, 19.0], [11.0, 19.0], nodes=4, node_time=2.0, total=8.0),
        entry("p001", "conv1d", [5.0], [7.0], nodes=30, node_time=0.003),
        entry("p001", "sim", [], [], found=False),  # not common: excluded from the totals
    ]
    t = table2(entries, ["conv1d", "sim"])
    assert t.n_problems == 2 and t.common == ["p000"]
    conv, sim = t.rows
    assert (conv["ran"], conv["solved"], sim["solved"]) == (2, 2, 1)
    assert conv["nodes_expanded"] == 10 and conv["node_time_s"] == pytest.approx(0.001)
    assert conv["mse"] == pytest.approx(4.0) and conv["mae"] == pytest.approx(2.0)
    # R² = 1 − SS_res/SS_tot = 1 − 8 / ((12−15)² + (18−15)²) = 1 − 8/18.
    assert conv["r2"] == pytest.approx(1 - 8 / 18)
    assert conv["predicted_energy"] == 30.0 and conv["real_energy"] == 30.0
    assert sim["mse"] == 0.0 and sim["r2"] == 1.0 and sim["total_time_s"] == 8.0
    assert conv["real_vs_sim"] == pytest.approx(0.0)
    md = t.to_markdown()
    assert "| conv1d | 2/2 | 10 | 1.00 |" in md and md.count("\n| ") == 3
    # the JSON document reads back into the same table
    assert Table2.from_json(t.to_json()) == t


def test_sim_on_a_subset_gets_a_wider_table_without_it():
    entries = [
        entry("p000", "conv1d", [10.0], [11.0]), entry("p000", "ramp", [8.0], [12.0]),
        entry("p000", "sim", [10.5], [10.5]),
        entry("p001", "conv1d", [20.0], [21.0]), entry("p001", "ramp", [15.0], [25.0]),
    ]
    t = table2(entries, ["conv1d", "ramp", "sim"])
    assert t.common == ["p000"] and t.rows[1]["real_vs_sim"] == pytest.approx(12.0 / 10.5 - 1)
    w = t.wider
    assert w.compared == ["conv1d", "ramp"] and w.common == ["p000", "p001"]
    assert w.rows[0]["real_energy"] == 32.0 and w.rows[1]["real_energy"] == 37.0
    assert t.to_markdown().count("Table II") == 2
    assert t.to_json()["wider"]["common"] == ["p000", "p001"]


def test_a_model_that_ran_nothing_does_not_empty_the_table():
    entries = [entry("p000", "conv1d", [10.0], [11.0]), entry("p000", "ramp", [8.0], [12.0])]
    t = table2(entries, ["conv1d", "ramp", "sim"])
    assert t.n_common == 1 and t.rows[2]["ran"] == 0 and t.wider is None and "wider" not in t.to_json()


def driven_entry(problem, model, pred, real, driven, status="ok"):
    """``entry`` with a closed-loop drive of the whole path: ``driven`` J per edge (up to a fault for ``status``
    other than "ok": the per-edge energies as `Simulator.drive_path` leaves them, 0 J past the fault)."""
    d = entry(problem, model, pred, real).to_json()
    d["driven"] = {"status": status, "energy": float(sum(driven)), "energy_consumed": float(sum(driven)),
                   "energy_recovered": 0.0, "per_edge": list(driven), "goal_miss_m": 0.1, "cross_track_rms_m": 0.02,
                   "cross_track_max_m": 0.05, "duration_s": 6.9 * len(driven)}
    return PlanResult.from_json(d)


def test_driven_totals_leave_out_problems_with_a_faulted_drive():
    entries = [
        driven_entry("p000", "conv1d", [10.0, 20.0], [12.0, 18.0], [14.0, 22.0]),
        driven_entry("p000", "ramp", [5.0, 5.0], [15.0, 20.0], [18.0, 24.0]),
        driven_entry("p001", "conv1d", [30.0], [33.0], [36.0]),
        # ramp's drive faulted half-way: 4 J up to the fault; were it summed, ramp would look cheapest
        driven_entry("p001", "ramp", [9.0, 9.0], [30.0, 31.0], [4.0, 0.0], status="off_path"),
        driven_entry("p002", "conv1d", [8.0], [9.0], [10.0]),
        driven_entry("p002", "ramp", [2.0], [11.0], [12.0]),
    ]
    t = table2(entries, ["conv1d", "ramp"])
    assert t.n_common == 3 and t.driven == ["p000", "p002"]
    conv, ramp = t.rows
    # driven totals over p000 and p002 only, for both models
    assert conv["driven_energy"] == 46.0 and ramp["driven_energy"] == 54.0
    assert conv["driven_predicted_energy"] == 38.0 and ramp["driven_predicted_energy"] == 12.0
    assert conv["driven_real_energy"] == 39.0 and ramp["driven_real_energy"] == 46.0
    assert conv["predicted_vs_driven"] == pytest.approx(38 / 46 - 1) and ramp["predicted_vs_driven"] == pytest.approx(
        12 / 54 - 1)
    # the per-edge columns still cover all three common problems
    assert conv["real_energy"] == 72.0 and ramp["real_energy"] == 107.0
    assert (conv["driven_ok"], conv["driven_faulted"]) == (3, 0)
    assert (ramp["driven_ok"], ramp["driven_faulted"], ramp["driven_faults"]) == (2, 1, {"off_path": 1})
    md = t.to_markdown()
    assert "| 0.054 | -77.8 % | 2 ok / 1 faulted |" in md and "2 of 3 problems" in md
    assert Table2.from_json(t.to_json()) == t


def test_no_driven_total_unless_every_model_drove_the_problem():
    entries = [driven_entry("p000", "conv1d", [10.0], [12.0], [14.0]), entry("p000", "ramp", [5.0], [15.0])]
    t = table2(entries, ["conv1d", "ramp"])
    assert t.driven == [] and all(r["driven_energy"] is None for r in t.rows)
    assert (t.rows[0]["driven_ok"], t.rows[1]["driven_ok"], t.rows[1]["driven_faulted"]) == (1, 0, 0)
    assert "| — | — | — |" in t.to_markdown()
    # old table2.json documents (no driven list) still read
    old = t.to_json()
    del old["driven"]
    assert Table2.from_json(old).driven == []


# --------------------------------------------------------------------------------------------------- run_table2


def test_run_table2_is_quiet_reports_progress_and_resumes(ramp_bench, tmp_path, capsys):
    from joulepath.evaluation.table2 import run_table2

    terrain, model, constants = ramp_bench
    calls = []
    kw = {"problems": 2, "seed": 3, "min_distance": 3.0, "max_distance": 4.0, "heuristic_constants": constants,
          "verify": False, "progress": lambda *a: calls.append(a)}
    t = run_table2([terrain], {"a": model, "b": model}, tmp_path, **kw)
    assert capsys.readouterr() == ("", "")  # a library call prints nothing
    assert calls[0] == (0, 0, "drawing problems") and calls[-1] == (4, 4, "")
    assert [c[2] for c in calls[1:-1]] == ["p000 a", "p000 b", "p001 a", "p001 b"]
    assert t.n_common == 2 and [r["model"] for r in t.rows] == ["a", "b"]
    assert set(t.files) == {"markdown", "json", "fig6"} and all(f.is_file() for f in t.files.values())
    # every result file is a plan.json entry that reads back into the same record
    plans = [PlanResult.from_json(json.loads(f.read_text())) for f in sorted((tmp_path / "results").glob("*.json"))]
    assert [(p.problem, p.model) for p in plans] == [("p000", "a"), ("p000", "b"), ("p001", "a"), ("p001", "b")]
    for p in plans:
        assert p.found and p.meta["settings"]["cell"] == 0.5 and 3.0 <= p.meta["distance"] <= 4.0
    # the same model on the same problems: the same paths and the same energies
    assert t.rows[0]["predicted_energy"] == t.rows[1]["predicted_energy"]
    assert t.rows[0]["predicted_energy"] == pytest.approx(sum(p.predicted_energy for p in plans if p.model == "a"))
    assert t.rows[0]["nodes_expanded"] == sum(p.nodes_expanded for p in plans if p.model == "a")
    # resuming runs nothing and rebuilds the same table
    calls.clear()
    again = run_table2([terrain], {"a": model, "b": model}, tmp_path, resume=True, **kw)
    assert calls == [(4, 4, "")] and again == t
    assert json.loads((tmp_path / "table2.json").read_text()) == t.to_json()


def test_run_table2_with_transitions_prices_curvature_changes_and_records_the_setting(ramp_bench, tmp_path):
    """``transitions=True`` (benchmark-planner's default) plans with `TransitionModel`: each path's predicted
    energy is the bare model's edges plus its transition energy (≥ 0), the setting is in settings.json, and a resume
    without it is refused, naming it."""
    from joulepath.errors import JoulepathError
    from joulepath.evaluation.table2 import run_table2

    terrain, model, constants = ramp_bench
    kw = {"problems": 2, "seed": 3, "min_distance": 3.0, "max_distance": 4.0, "heuristic_constants": constants,
          "verify": False}
    run_table2([terrain], {"a": model}, tmp_path, transitions=True, **kw)
    assert json.loads((tmp_path / "settings.json").read_text())["transitions"] is True
    plans = [PlanResult.from_json(json.loads(f.read_text())) for f in sorted((tmp_path / "results").glob("*.json"))]
    assert len(plans) == 2 and all(p.found and p.stats["transition_aware"] for p in plans)
    for p in plans:
        assert p.stats["transition_energy_j"] >= 0.0
        edges = sum(e["energy_consumed"] - e["energy_recovered"] for e in p.to_json()["edges"])
        assert p.predicted_energy == pytest.approx(edges)
    with pytest.raises(JoulepathError, match="transitions"):
        run_table2([terrain], {"a": model}, tmp_path, resume=True, **kw)
