"""Table II aggregation on hand-made entries (numbers checked by hand)."""

from __future__ import annotations

import pytest

from joulepath.evaluation.table2 import table2, table2_markdown


def entry(problem, model, pred, real, nodes=10, node_time=0.002, total=0.05, found=True):
    edges = [{"energy_consumed": p, "energy_recovered": 0.0, "real_energy_consumed": r, "real_energy_recovered": 0.0,
              "real_status": "ok"} for p, r in zip(pred, real, strict=True)]
    return {"problem": problem, "model": model, "found": found, "edges": edges, "nodes_expanded": nodes,
            "node_time_s": node_time, "total_time_s": total, "reason": "found" if found else "no_path"}


def test_table2_pools_edges_of_common_problems():
    entries = [
        entry("p000", "conv1d", [10.0, 20.0], [12.0, 18.0], nodes=10, node_time=0.001),
        entry("p000", "sim", [11.0, 19.0], [11.0, 19.0], nodes=4, node_time=2.0, total=8.0),
        entry("p001", "conv1d", [5.0], [7.0], nodes=30, node_time=0.003),
        entry("p001", "sim", [], [], found=False),  # not common: excluded from the totals
    ]
    t = table2(entries, ["conv1d", "sim"])
    assert t["n_problems"] == 2 and t["common"] == ["p000"]
    conv, sim = t["rows"]
    assert (conv["ran"], conv["solved"], sim["solved"]) == (2, 2, 1)
    assert conv["nodes_expanded"] == 10 and conv["node_time_s"] == pytest.approx(0.001)
    assert conv["mse"] == pytest.approx(4.0) and conv["mae"] == pytest.approx(2.0)
    # R² = 1 − SS_res/SS_tot = 1 − 8 / ((12−15)² + (18−15)²) = 1 − 8/18.
    assert conv["r2"] == pytest.approx(1 - 8 / 18)
    assert conv["predicted_energy"] == 30.0 and conv["real_energy"] == 30.0
    assert sim["mse"] == 0.0 and sim["r2"] == 1.0 and sim["total_time_s"] == 8.0
    assert conv["real_vs_sim"] == pytest.approx(0.0)
    md = table2_markdown(t)
    assert "| conv1d | 2/2 | 10 | 1.00 |" in md and md.count("\n| ") == 3


def test_sim_on_a_subset_gets_a_wider_table_without_it():
    entries = [
        entry("p000", "conv1d", [10.0], [11.0]), entry("p000", "ramp", [8.0], [12.0]),
        entry("p000", "sim", [10.5], [10.5]),
        entry("p001", "conv1d", [20.0], [21.0]), entry("p001", "ramp", [15.0], [25.0]),
    ]
    t = table2(entries, ["conv1d", "ramp", "sim"])
    assert t["common"] == ["p000"] and t["rows"][1]["real_vs_sim"] == pytest.approx(12.0 / 10.5 - 1)
    w = t["wider"]
    assert w["compared"] == ["conv1d", "ramp"] and w["common"] == ["p000", "p001"]
    assert w["rows"][0]["real_energy"] == 32.0 and w["rows"][1]["real_energy"] == 37.0
    assert table2_markdown(t).count("Table II") == 2


def test_a_model_that_ran_nothing_does_not_empty_the_table():
    entries = [entry("p000", "conv1d", [10.0], [11.0]), entry("p000", "ramp", [8.0], [12.0])]
    t = table2(entries, ["conv1d", "ramp", "sim"])
    assert t["n_common"] == 1 and t["rows"][2]["ran"] == 0 and "wider" not in t
