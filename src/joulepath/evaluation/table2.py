"""The paper's Table II (planner integration results) from benchmark-planner results, and its Fig. 6.

Input: plan.json-style entries (one per problem and model) with ``problem``, ``model``, ``found``,
``nodes_expanded``, ``node_time_s``, ``total_time_s``, ``edges`` (predicted ``energy_consumed`` /
``energy_recovered`` and, when verified, ``real_energy_consumed`` / ``real_energy_recovered`` / ``real_status``)
and ``predicted_energy`` / ``real_energy`` [J].

The comparison is made on the *common* problems — those every model ran and solved — so totals add up the same
problems for each model. Per-edge MSE, MAE and R² compare predicted and real net energy (E_c − E_r) of every edge
along the chosen paths whose simulation did not fault.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.evaluation.metrics import mae, mse, r2


def _edges(entry: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(predicted net (k,), real net (k,) or NaN, real ok (k,) bool) of one entry."""
    e = entry.get("edges", [])
    pred = np.array([d["energy_consumed"] - d["energy_recovered"] for d in e], dtype=np.float64)
    if e and all("real_energy_consumed" in d for d in e):
        real = np.array([d["real_energy_consumed"] - d["real_energy_recovered"] for d in e], dtype=np.float64)
        ok = np.array([d.get("real_status", "ok") == "ok" for d in e], dtype=bool)
    else:
        real = np.full(len(e), np.nan)
        ok = np.zeros(len(e), dtype=bool)
    return pred, real, ok


def _pooled_edges(entries: Sequence[dict[str, Any]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Predicted net, real net and real-ok of every edge of ``entries``, concatenated."""
    parts = [_edges(e) for e in entries]
    if not parts:
        return np.zeros(0), np.zeros(0), np.zeros(0, dtype=bool)
    return (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]),
            np.concatenate([p[2] for p in parts]).astype(bool))


def table2(entries: Sequence[dict[str, Any]], models: Sequence[str] | None = None) -> dict[str, Any]:
    """Table II as a dict: ``{"models", "n_problems", "n_common", "common", "rows": [per model …]}``.

    Each row: ``model``, ``ran``, ``solved`` (over all problems the model ran), and over the common problems
    ``nodes_expanded`` (total), ``node_time_s`` (expansion time / nodes), ``total_time_s`` (sum of query times),
    ``mse`` [J²], ``mae`` [J], ``r2`` of per-edge net energy, ``edges``, ``faulted_edges``,
    ``predicted_energy`` and ``real_energy`` [J] (sums), ``continuous_energy`` [J] (sum of the continuous drives,
    None unless all were driven), ``real_vs_sim`` (real energy relative to the ``sim`` row, when present) and
    ``real_minus_sim`` [J] (the same as a difference, meaningful when the totals are near zero downhill).

    Models that ran no problem get a row but do not restrict the common set. When the models ran different
    numbers of problems (DynSim on a subset), ``"wider"`` holds the same table for the models that ran the most
    problems, over their (larger) common set.
    """
    models = list(models) if models is not None else list(dict.fromkeys(e["model"] for e in entries))
    by: dict[str, dict[str, dict[str, Any]]] = {}
    for e in entries:
        by.setdefault(e["problem"], {})[e["model"]] = e
    out = _table(by, models)
    ran = {r["model"]: r["ran"] for r in out["rows"]}
    most = max(ran.values(), default=0)
    wide = [m for m in models if ran[m] == most]
    if 0 < len(wide) < len([m for m in models if ran[m] > 0]):
        out["wider"] = _table(by, wide)
    return out


def _table(by: dict[str, dict[str, dict[str, Any]]], models: list[str]) -> dict[str, Any]:
    problems = sorted(by)
    counted = [m for m in models if any(m in by[p] for p in problems)]
    common = [p for p in problems if all(m in by[p] and by[p][m].get("found") for m in counted)]
    rows = []
    for m in models:
        mine = [by[p][m] for p in problems if m in by[p]]
        sel = [by[p][m] for p in common if m in by[p]]
        nodes = sum(int(e.get("nodes_expanded", 0)) for e in sel)
        expand = sum(float(e.get("node_time_s", 0.0)) * int(e.get("nodes_expanded", 0)) for e in sel)
        pred, real, ok = _pooled_edges(sel)
        verified = bool(sel) and all(np.all(np.isfinite(_edges(e)[1])) for e in sel)
        cont = [e.get("continuous") for e in sel]
        row = {
            "model": m,
            "ran": len(mine),
            "solved": sum(bool(e.get("found")) for e in mine),
            "budget_exhausted": sum(e.get("reason") == "budget_exhausted" for e in mine),
            "nodes_expanded": nodes,
            "node_time_s": expand / nodes if nodes else None,
            "total_time_s": sum(float(e.get("total_time_s", 0.0)) for e in sel),
            "edges": int(pred.size),
            "faulted_edges": int(np.sum(~ok)) if verified else None,
            "mse": mse(real[ok], pred[ok]) if verified and ok.any() else None,
            "mae": mae(real[ok], pred[ok]) if verified and ok.any() else None,
            "r2": r2(real[ok], pred[ok]) if verified and ok.sum() > 1 else None,
            "predicted_energy": float(np.sum(pred)) if sel else None,
            "real_energy": float(np.sum(real)) if verified else None,
            "continuous_energy": (float(sum(c["real_energy"] for c in cont))
                                  if sel and all(isinstance(c, dict) and "real_energy" in c for c in cont) else None),
        }
        rows.append(row)
    sim = next((r for r in rows if r["model"] == "sim" and r["real_energy"]), None)
    for r in rows:
        known = sim is not None and r["real_energy"] is not None
        r["real_vs_sim"] = r["real_energy"] / sim["real_energy"] - 1.0 if known else None
        r["real_minus_sim"] = r["real_energy"] - sim["real_energy"] if known else None
    return {"models": models, "compared": counted, "n_problems": len(problems), "n_common": len(common),
            "common": common, "rows": rows}


def _scaled(v: float | None, k: float) -> float | None:
    return None if v is None else v * k


def _cell(v: Any, fmt: str) -> str:
    return "—" if v is None else format(v, fmt)


def table2_markdown(table: dict[str, Any]) -> str:
    """Table II as Markdown (energies in kJ, node time in ms); a second table for ``table["wider"]``."""
    text = _markdown(table)
    if "wider" in table:
        text += "\n" + _markdown(table["wider"])
    return text


def _markdown(table: dict[str, Any]) -> str:
    head = ("| model | solved | nodes expanded | avg node time [ms] | total time [s] | MSE [J²] | MAE [J] | R² "
            "| predicted [kJ] | real [kJ] | real − sim [J] (%) | continuous [kJ] |")
    lines = [
        f"Table II — {table['n_common']} of {table['n_problems']} problems solved by every model "
        f"({', '.join(table.get('compared', table['models']))}); per-edge metrics on predicted vs simulated net "
        "energy along the chosen paths; real = each edge simulated from its nominal start pose, continuous = the "
        "whole path driven in one go.",
        "",
        head,
        "|" + "---|" * 12,
    ]
    for r in table["rows"]:
        cells = [
            r["model"],
            f"{r['solved']}/{r['ran']}",
            str(r["nodes_expanded"]),
            _cell(_scaled(r["node_time_s"], 1e3), ".2f"),
            _cell(r["total_time_s"], ".1f"),
            _cell(r["mse"], ".2f"),
            _cell(r["mae"], ".2f"),
            _cell(r["r2"], ".3f"),
            _cell(_scaled(r["predicted_energy"], 1e-3), ".3f"),
            _cell(_scaled(r["real_energy"], 1e-3), ".3f"),
            "—" if r["real_vs_sim"] is None else f"{r['real_minus_sim']:+.1f} ({100 * r['real_vs_sim']:+.1f} %)",
            _cell(_scaled(r["continuous_energy"], 1e-3), ".3f"),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_table2(table: dict[str, Any], out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``table2.md`` and ``table2.json`` into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md, js = out / "table2.md", out / "table2.json"
    md.write_text(table2_markdown(table))
    js.write_text(json.dumps(table, indent=1) + "\n")
    return md, js


COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")


def plot_solutions(hm: Any, entries: Sequence[dict[str, Any]], path: str | Path, *, title: str = "",
                   samples: int = 12) -> Path:
    """Fig. 6: hillshade of ``hm`` with every entry's path; each edge coloured by its net energy [J] (real when
    verified, else predicted) on one shared scale, the line's outline in the model's colour. Writes a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    from joulepath.evaluation.report import hillshade
    from joulepath.lattice import Lattice

    lattice = Lattice()
    xmin, ymin, xmax, ymax = hm.bounds
    half = 0.5 * hm.resolution
    extent = (xmin - half, xmax + half, ymin - half, ymax + half)
    fig, ax = plt.subplots(figsize=(7.5, 6.5), constrained_layout=True)
    ax.imshow(hillshade(hm), origin="lower", extent=extent, cmap="gray", vmin=0, vmax=1)
    vals = []
    for e in entries:
        pred, real, _ = _edges(e)
        vals.append(real if np.all(np.isfinite(real)) and real.size else pred)
    allv = np.concatenate(vals) if vals else np.zeros(1)
    allv = allv if allv.size else np.zeros(1)
    norm = matplotlib.colors.Normalize(vmin=min(float(allv.min()), 0.0), vmax=max(float(allv.max()), 1e-9))
    mappable = None
    span = []
    for i, (e, v) in enumerate(zip(entries, vals, strict=True)):
        poses = np.asarray(e.get("poses", []), dtype=np.float64).reshape(-1, 3)
        prims = np.asarray(e.get("primitives", []), dtype=np.int64)
        if e.get("start"):
            ax.plot(e["start"][0], e["start"][1], "o", mfc="none", mec="k", ms=8)
        if e.get("goal"):
            ax.plot(e["goal"][0], e["goal"][1], "x", c="k", ms=8, mew=2)
        if not e.get("found") or prims.size == 0:
            continue
        s = np.linspace(0.0, lattice.length, samples)
        arcs = lattice.sample(poses[:-1], prims, s)[..., :2]  # (k, samples, 2)
        segs = np.concatenate([arcs[:, :-1, None, :], arcs[:, 1:, None, :]], axis=2).reshape(-1, 2, 2)
        span.append(arcs.reshape(-1, 2))
        colour = COLOURS[i % len(COLOURS)]
        ax.add_collection(LineCollection(segs, colors=colour, linewidths=6.0, alpha=0.8))
        lc = LineCollection(segs, cmap="plasma", norm=norm, linewidths=2.5)
        lc.set_array(np.repeat(v, samples - 1))
        ax.add_collection(lc)
        mappable = lc
        real = e.get("real_energy")
        label = f"{e['model']}: predicted {e.get('predicted_energy', float('nan')):.1f} J"
        label += f", real {real:.1f} J" if real is not None else ""
        ax.plot([], [], c=colour, lw=5, label=label)
    if span:  # zoom on the paths with a 2 m margin
        pts = np.concatenate(span)
        lo, hi = pts.min(axis=0) - 2.0, pts.max(axis=0) + 2.0
        ax.set_xlim(max(lo[0], extent[0]), min(hi[0], extent[1]))
        ax.set_ylim(max(lo[1], extent[2]), min(hi[1], extent[3]))
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="best", fontsize=8)
    if mappable is not None:
        fig.colorbar(mappable, ax=ax, shrink=0.8, label="net energy per edge [J] (real where verified)")
    if title:
        ax.set_title(title, fontsize=10)
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
