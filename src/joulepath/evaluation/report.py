"""Reports of planning runs: Markdown, PNG figures and one self-contained, offline HTML page with a 3D view.

`write_report(out_dir, terrain, plans)` takes a terrain and a list of plans — `PlanResult` objects (with their
`PlanVerification` when verified) or entries of the planner's ``plan.json``, read with `PlanResult.from_json`
(issue 5: ``model``, ``found``, ``poses``, ``primitives``, ``edges`` with ``energy_consumed``/``energy_recovered``
[J], ``predicted_energy``, ``nodes_expanded``, ``node_time_s``, ``total_time_s``; after verification also
``real_energy`` [J] and per edge ``real_energy_consumed`` / ``real_energy_recovered``) — and writes:

- ``report.md``: the headline table and one row per plan;
- ``paths.png``: hillshade with every model's paths, each edge coloured by its energy (real where verified);
- ``energy.png``: bar chart of total predicted and real energy per model;
- ``report.html``: plotly 3D view (terrain surface decimated to ≤ 200 × 200, each path as a 3D line lifted
  `LIFT` above the surface) and the headline numbers; plotly.js is inlined, so the page needs no network.

The figures come from `joulepath.evaluation.figures`.
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.evaluation.figures import plot_energy_bars, plot_paths, plotly_figure
from joulepath.fileio import check_writable_dir, write_text
from joulepath.lattice import Lattice
from joulepath.planning.result import PlanResult
from joulepath.terrain.bundle import Terrain
from joulepath.terrain.heightmap import HeightMap


def as_plan(plan: PlanResult | Mapping[str, Any]) -> PlanResult:
    """``plan`` itself, or the `PlanResult` of a plan.json entry (`PlanResult.from_json`)."""
    return plan if isinstance(plan, PlanResult) else PlanResult.from_json(plan)


def headline_table(plans: Iterable[PlanResult | Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per-model headline numbers over all plans, in the order the models first appear.

    Returns
    -------
    list of dict
        ``model``, ``problems``, ``found``, ``predicted_energy`` and ``real_energy`` [J] (sums over the found
        plans that were verified, else over the found plans), ``error`` = predicted − real [J], ``error_pct``
        [% of |real|], ``edge_mae`` [J] (mean |predicted − real| net energy per edge), ``planning_time_s``
        (sum of total times), ``node_time_s`` (mean per expanded node), ``nodes_expanded`` (sum),
        ``length_m`` (sum of path lengths).
    """
    entries = [as_plan(p) for p in plans]
    rows: dict[str, dict[str, Any]] = {}
    acc: dict[str, dict[str, list[float]]] = {}
    for e in entries:
        r = rows.setdefault(e.model, {"model": e.model, "problems": 0, "found": 0})
        a = acc.setdefault(e.model, {"pred": [], "real": [], "edge_err": [], "time": [], "node": [], "nodes": [],
                                      "len": []})
        r["problems"] += 1
        a["time"].append(e.total_time_s)
        a["nodes"].append(e.nodes_expanded)
        if e.nodes_expanded:
            a["node"].extend([e.node_time_s] * e.nodes_expanded)
        if not e.found:
            continue
        r["found"] += 1
        a["pred"].append(e.predicted_energy)
        a["real"].append(e.real_energy)
        a["len"].append(e.length)
        v = e.verification
        if v is not None and v.energy_net.shape == e.energy_net.shape:
            a["edge_err"].extend(np.abs(e.energy_net - v.energy_net).tolist())
    out = []
    for model, r in rows.items():
        a = acc[model]
        pred, real = np.array(a["pred"]), np.array(a["real"])
        verified = np.isfinite(real)
        if verified.any():
            p_sum, r_sum = float(pred[verified].sum()), float(real[verified].sum())
        else:
            p_sum, r_sum = (float(pred.sum()) if pred.size else math.nan), math.nan
        err = p_sum - r_sum
        r.update(
            predicted_energy=p_sum,
            real_energy=r_sum,
            error=err,
            error_pct=100.0 * err / abs(r_sum) if np.isfinite(r_sum) and r_sum != 0 else math.nan,
            edge_mae=float(np.mean(a["edge_err"])) if a["edge_err"] else math.nan,
            planning_time_s=float(np.sum(a["time"])),
            node_time_s=float(np.mean(a["node"])) if a["node"] else math.nan,
            nodes_expanded=int(np.sum(a["nodes"])),
            length_m=float(np.sum(a["len"])),
        )
        out.append(r)
    return out


HEADLINE_COLUMNS = (
    ("model", "model", "{}"),
    ("found", "found", "{}"),
    ("predicted_energy", "predicted [J]", "{:.1f}"),
    ("real_energy", "real [J]", "{:.1f}"),
    ("error", "error [J]", "{:+.1f}"),
    ("error_pct", "error [%]", "{:+.1f}"),
    ("edge_mae", "edge MAE [J]", "{:.2f}"),
    ("planning_time_s", "planning time [s]", "{:.2f}"),
    ("node_time_s", "node time [s]", "{:.3f}"),
    ("nodes_expanded", "nodes", "{}"),
)
"""(key, header, format) of the headline table's columns."""


def format_cell(row: Mapping[str, Any], key: str, fmt: str) -> str:
    """One headline cell as text ("–" for NaN/None; ``found`` as "found/problems")."""
    v = row.get(key)
    if key == "found":
        return f"{row.get('found', 0)}/{row.get('problems', 0)}"
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return fmt.format(v)


def markdown_table(headline: Sequence[Mapping[str, Any]]) -> str:
    """The headline table as GitHub Markdown."""
    lines = ["| " + " | ".join(h for _, h, _ in HEADLINE_COLUMNS) + " |",
             "|" + "|".join(" --- " for _ in HEADLINE_COLUMNS) + "|"]
    for row in headline:
        lines.append("| " + " | ".join(format_cell(row, k, f) for k, _, f in HEADLINE_COLUMNS) + " |")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------------- html


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:1.5rem auto;max-width:1200px;color:#222}
table{border-collapse:collapse;margin:0.8rem 0;font-size:0.9rem}
th,td{border:1px solid #ccc;padding:0.25rem 0.6rem;text-align:right}
th:first-child,td:first-child{text-align:left}
th{background:#f2f2f2}
.note{color:#555;font-size:0.85rem}
"""


def _html_table(headline: Sequence[Mapping[str, Any]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for _, h, _ in HEADLINE_COLUMNS)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(format_cell(r, k, f))}</td>" for k, _, f in HEADLINE_COLUMNS) + "</tr>"
        for r in headline)
    return f'<table id="headline"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def _html_plans(entries: Sequence[PlanResult]) -> str:
    head = "".join(f"<th>{h}</th>" for h in ("problem", "model", "result", "edges", "length [m]", "predicted [J]",
                                                "real [J]", "nodes", "time [s]"))
    rows = []
    for e in entries:
        result = "found" if e.found else e.reason
        cells = (e.problem or "–", e.model, result, str(len(e.primitives)), f"{e.length:.2f}",
                 _fmt(e.predicted_energy), _fmt(e.real_energy), str(e.nodes_expanded), f"{e.total_time_s:.2f}")
        rows.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in cells) + "</tr>")
    return f'<table id="plans"><thead><tr>{head}</tr></thead><tbody>{"".join(rows)}</tbody></table>'


def _entry_json(e: PlanResult) -> dict[str, Any]:
    """One plan of report.json / the page's data (energies as flat per-edge lists)."""
    d: dict[str, Any] = {
        "model": e.model, "problem": e.problem, "found": e.found,
        "poses": np.round(e.poses, 6).tolist(), "primitives": e.primitives.tolist(),
        "energy_consumed": e.energy_consumed.tolist(), "energy_recovered": e.energy_recovered.tolist(),
        "predicted_energy": _num(e.predicted_energy), "real_energy": _num(e.real_energy),
        "total_time_s": e.total_time_s, "node_time_s": e.node_time_s, "nodes_expanded": e.nodes_expanded,
    }
    if e.verification is not None:
        d["real_energy_consumed"] = e.verification.energy_consumed.tolist()
        d["real_energy_recovered"] = e.verification.energy_recovered.tolist()
    return d


def _num(v: float) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None


def _clean(obj: Any) -> Any:
    """JSON-safe copy: non-finite floats → None, numpy scalars → Python."""
    if isinstance(obj, Mapping):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    return obj


def write_html(path: Path, hm: HeightMap, entries: Sequence[PlanResult], headline: Sequence[Mapping[str, Any]], *,
               title: str, notes: Sequence[str] = (), lattice: Lattice | None = None) -> Path:
    """The self-contained HTML page (plotly.js inlined; no external resources)."""
    fig = plotly_figure(hm, entries, lattice=lattice)
    div = fig.to_html(full_html=False, include_plotlyjs=True, include_mathjax=False, div_id="terrain3d",
                      config={"displaylogo": False, "responsive": True})
    data = json.dumps(_clean({"headline": list(headline), "plans": [_entry_json(e) for e in entries]}))
    data = data.replace("</", "<\\/")
    notes_html = "".join(f'<p class="note">{html.escape(n)}</p>' for n in notes)
    page = (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"
        f"<h1>{html.escape(title)}</h1>"
        "<h2>Headline</h2>"
        f"{_html_table(headline)}"
        '<p class="note">predicted/real: net energy E_c − E_r summed over the found plans [J]; real = the simulator '
        "driving each edge from its nominal start pose; error = predicted − real; edge MAE = mean absolute "
        "per-edge error; planning time = wall time of all queries.</p>"
        f"{notes_html}<h2>Terrain and paths (drag to rotate)</h2>{div}"
        f"<h2>Plans</h2>{_html_plans(entries)}"
        f'<script type="application/json" id="joulepath-data">{data}</script>'
        "</body></html>\n"
    )
    write_text(path, page)
    return path


def write_markdown(path: Path, entries: Sequence[PlanResult], headline: Sequence[Mapping[str, Any]], *, title: str,
                   hm: HeightMap, notes: Sequence[str] = (), figures: Sequence[str] = ()) -> Path:
    """``report.md``: headline table, figures, and one row per plan."""
    xmin, ymin, xmax, ymax = hm.bounds
    lines = [f"# {title}", ""]
    lines += [f"Terrain: {hm.shape[1]} × {hm.shape[0]} cells of {hm.resolution:g} m "
              f"({xmax - xmin:.2f} m × {ymax - ymin:.2f} m).", ""]
    lines += list(notes) + ([""] if notes else [])
    lines += ["## Headline", "", markdown_table(headline), "",
              "predicted/real: net energy E_c − E_r [J] summed over the found plans (real = simulator, each edge from "
              "its nominal start pose); error = predicted − real; edge MAE = mean |predicted − real| per edge.", ""]
    for f in figures:
        lines += [f"![{Path(f).stem}]({f})", ""]
    lines += ["## Plans", "", "| problem | model | found | edges | length [m] | predicted [J] | real [J] | "
              "nodes | time [s] |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for e in entries:
        lines.append(
            f"| {e.problem or '–'} | {e.model} | {'yes' if e.found else e.reason} | "
            f"{len(e.primitives)} | "
            f"{e.length:.2f} | {_fmt(e.predicted_energy)} | {_fmt(e.real_energy)} | {e.nodes_expanded} | "
            f"{e.total_time_s:.2f} |")
    lines.append("")
    write_text(path, "\n".join(lines))
    return path


def _fmt(v: float) -> str:
    return f"{v:.1f}" if math.isfinite(v) else "–"


def write_report(out_dir: str | Path, terrain: Terrain | HeightMap, plans: Sequence[Any],
                 headline: Sequence[Mapping[str, Any]] | None = None, *, title: str = "joulepath report",
                 notes: Sequence[str] = (), lattice: Lattice | None = None) -> dict[str, Path]:
    """Write ``report.md``, ``paths.png``, ``energy.png``, ``report.html`` and ``report.json`` to ``out_dir``.

    Parameters
    ----------
    out_dir : path
        Created if missing.
    terrain : Terrain or HeightMap
    plans : sequence of PlanResult or plan.json entries
    headline : rows as from `headline_table`; computed from ``plans`` when None.
    notes : lines of text added under the title.

    Returns
    -------
    dict
        ``{"markdown", "html", "json", "paths_png", "energy_png"}`` → written paths.
    """
    out = Path(out_dir)
    check_writable_dir(out)
    out.mkdir(parents=True, exist_ok=True)
    hm = terrain.heightmap if isinstance(terrain, Terrain) else terrain
    entries = [as_plan(p) for p in plans]
    head = list(headline) if headline is not None else headline_table(entries)
    files = {
        "paths_png": plot_paths(hm, entries, out / "paths.png", layout="panels", lattice=lattice, title=title),
        "energy_png": plot_energy_bars(head, out / "energy.png"),
    }
    files["markdown"] = write_markdown(out / "report.md", entries, head, title=title, hm=hm, notes=notes,
                                       figures=("paths.png", "energy.png"))
    files["html"] = write_html(out / "report.html", hm, entries, head, title=title, notes=notes, lattice=lattice)
    js = out / "report.json"
    write_text(js, json.dumps(_clean({"title": title, "headline": head, "plans": [_entry_json(e) for e in entries]}),
                              indent=1))
    files["json"] = js
    return files
