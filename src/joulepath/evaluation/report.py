"""Reports of planning runs: Markdown, PNG figures and one self-contained, offline HTML page with a 3D view.

`write_report(out_dir, terrain, plans)` takes a terrain and a list of plans — `PlanResult` objects (with their
`PlanVerification` when verified) or entries of the planner's ``plan.json``, read with `PlanResult.from_json`
(issue 5: ``model``, ``found``, ``poses``, ``primitives``, ``edges`` with ``energy_consumed``/``energy_recovered``
[J], ``predicted_energy``, ``nodes_expanded``, ``node_time_s``, ``total_time_s``; after verification also
``real_energy`` [J] and per edge ``real_energy_consumed`` / ``real_energy_recovered``) — and writes:

- ``report.md``: the headline sentences (`headline_lines`), the headline table and one row per plan;
- ``paths.png``: hillshade with every model's paths, each edge coloured by its energy (real where verified);
- ``energy.png``: energy per problem and model, side by side (like with like: every bar group is one problem);
- ``route.png`` (only when plans were driven closed-loop): cumulative predicted and driven energy along each
  mission's route, and the battery state along it;
- ``report.html``: plotly 3D view (terrain surface decimated to ≤ 200 × 200, each planned path as a 3D line lifted
  `LIFT` above the surface, each driven path dashed), the energy along the route and the battery state, and the
  headline numbers; plotly.js is inlined, so the page needs no network.

*Driven* records (the closed-loop drive of a whole path, `joulepath.sim.simulator.PathDriveResult.to_json`: status,
energy, energy_consumed, energy_recovered, per_edge, goal_miss_m, cross_track_rms_m, cross_track_max_m,
duration_s) are read with `driven_record` and attached with `set_driven`. Mission comparisons (`mission_summary`)
use only the problems every compared model found and drove to completion, so no total mixes problem sets.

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

from joulepath.evaluation.figures import (
    add_driven_paths,
    plot_paths,
    plot_problem_energy,
    plot_route_energy,
    plotly_figure,
    plotly_route_figure,
)
from joulepath.fileio import check_writable_dir, write_text
from joulepath.lattice import Lattice
from joulepath.planning.result import DRIVEN_KEYS, PlanResult
from joulepath.terrain.bundle import Terrain
from joulepath.terrain.heightmap import HeightMap


def as_plan(plan: PlanResult | Mapping[str, Any]) -> PlanResult:
    """``plan`` itself, or the `PlanResult` of a plan.json entry (`PlanResult.from_json`)."""
    return plan if isinstance(plan, PlanResult) else PlanResult.from_json(plan)




def driven_record(plan: PlanResult) -> dict[str, Any] | None:
    """The plan's *driven* record (keys `DRIVEN_KEYS`), or None when the path was not driven closed-loop.

    Looked up on the verification (``PlanVerification.driven``), then in the plan's ``meta`` / ``stats`` (where
    `set_driven` and a read-back plan.json entry keep it)."""
    v = plan.verification
    rec = getattr(v, "driven", None) if v is not None else None
    if rec is None:
        rec = plan.meta.get("driven") or plan.stats.get("driven")
    return dict(rec) if isinstance(rec, Mapping) else None


def set_driven(plan: PlanResult, record: Mapping[str, Any], path: np.ndarray | None = None) -> None:
    """Attach a driven record (and optionally the driven pivot poses ``path`` (k+1, 3) [m, m, rad]: the start, then
    the pose at every edge's end-line crossing, NaN for edges not reached) to ``plan``."""
    v = plan.verification
    if v is not None and hasattr(v, "driven"):
        v.driven = dict(record)
    else:
        plan.meta["driven"] = dict(record)
    if path is not None:
        plan.meta["driven_path"] = np.round(np.asarray(path, dtype=np.float64), 6).tolist()


def driven_path(plan: PlanResult) -> np.ndarray | None:
    """(k+1, 3) driven pivot poses [m, m, rad] of `set_driven`, or None."""
    p = plan.meta.get("driven_path") or plan.stats.get("driven_path")
    return None if p is None else np.asarray(p, dtype=np.float64).reshape(-1, 3)


def driven_energy(plan: PlanResult) -> float:
    """Net driven energy [J] of a found plan whose closed-loop drive completed; NaN otherwise (a faulted drive is
    never totalled)."""
    rec = driven_record(plan)
    if not plan.found or rec is None or str(rec.get("status")) != "ok":
        return math.nan
    v = rec.get("energy")
    return float(v) if v is not None else math.nan


def headline_table(plans: Iterable[PlanResult | Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per-model headline numbers over all plans, in the order the models first appear.

    Returns
    -------
    list of dict
        ``model``, ``problems``, ``found``, ``predicted_energy`` and ``real_energy`` [J] (sums over the found
        plans that were verified, else over the found plans), ``error`` = predicted − real [J], ``error_pct``
        [% of |real|], ``edge_mae`` [J] (mean |predicted − real| net energy per edge), ``planning_time_s``
        (sum of total times), ``node_time_s`` (mean per expanded node), ``nodes_expanded`` (sum),
        ``length_m`` (sum of path lengths); ``driven`` (found plans driven closed-loop), ``driven_ok`` (of those,
        completed), ``driven_energy`` [J] (sum over the completed drives), ``driven_error`` = predicted − driven
        over those same plans [J] and ``driven_error_pct`` [% of |driven|].
    """
    entries = [as_plan(p) for p in plans]
    rows: dict[str, dict[str, Any]] = {}
    acc: dict[str, dict[str, list[float]]] = {}
    for e in entries:
        r = rows.setdefault(e.model, {"model": e.model, "problems": 0, "found": 0})
        a = acc.setdefault(e.model, {"pred": [], "real": [], "edge_err": [], "time": [], "node": [], "nodes": [],
                                      "len": [], "drv": [], "drv_pred": [], "driven": []})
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
        if driven_record(e) is not None:
            a["driven"].append(1.0)
            d = driven_energy(e)
            if math.isfinite(d):
                a["drv"].append(d)
                a["drv_pred"].append(e.predicted_energy)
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
            driven=len(a["driven"]),
            driven_ok=len(a["drv"]),
        )
        d_sum = float(np.sum(a["drv"])) if a["drv"] else math.nan
        d_err = float(np.sum(a["drv_pred"])) - d_sum if a["drv"] else math.nan
        r.update(driven_energy=d_sum, driven_error=d_err,
                 driven_error_pct=100.0 * d_err / abs(d_sum) if a["drv"] and d_sum != 0 else math.nan)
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
    ("driven_ok", "driven ok", "{}"),
    ("driven_energy", "driven [J]", "{:.1f}"),
    ("driven_error", "pred − driven [J]", "{:+.1f}"),
)
"""(key, header, format) of the headline table's columns."""


def format_cell(row: Mapping[str, Any], key: str, fmt: str) -> str:
    """One headline cell as text ("–" for NaN/None; ``found`` as "found/problems")."""
    v = row.get(key)
    if key == "found":
        return f"{row.get('found', 0)}/{row.get('problems', 0)}"
    if key == "driven_ok":
        return f"{row.get('driven_ok', 0)}/{row.get('driven', 0)}" if row.get("driven") else "–"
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


# --------------------------------------------------------------------------------------------------- missions


def _spread(v: Sequence[float]) -> dict[str, float]:
    a = np.asarray(v, dtype=float)
    if not a.size:
        return {"mean": math.nan, "std": math.nan, "min": math.nan, "max": math.nan}
    return {"mean": float(a.mean()), "std": float(a.std(ddof=1)) if a.size > 1 else 0.0, "min": float(a.min()),
            "max": float(a.max())}


def mission_summary(plans: Iterable[PlanResult | Mapping[str, Any]], candidate: str = "conv1d",
                    baseline: str = "ramp") -> dict[str, Any]:
    """Driven energy per model over the problems *every* model found and drove to completion, and the saving of
    ``candidate`` over ``baseline`` on them.

    When ``candidate`` or ``baseline`` is not among the plans' models, the first two models (in order of
    appearance) are compared instead.

    Returns
    -------
    dict
        ``models`` (in order), ``problems`` (ids compared), ``excluded`` ({id: why}), ``per_problem``
        ({id: {model: {"predicted", "driven", "per_edge", "planning_time_s"}}}), ``per_model`` ({model: totals
        ``predicted``, ``driven`` [J], ``error`` = predicted − driven [J], ``error_pct``, ``planning_time_s``
        (mean per problem), ``driven_spread`` (mean/std/min/max per problem)}), ``candidate``, ``baseline``,
        ``saving_j`` (baseline − candidate driven, summed) and ``saving_pct`` (of the baseline's sum),
        ``saving_pct_spread`` (per-problem % savings: mean/std/min/max), ``wins`` (problems where the candidate
        drove cheaper). NaN where nothing could be compared.
    """
    entries = [as_plan(p) for p in plans]
    models = list(dict.fromkeys(e.model for e in entries))
    if candidate not in models or baseline not in models:
        candidate, baseline = (models + ["", ""])[:2]
    by: dict[str, dict[str, PlanResult]] = {}
    for e in entries:
        by.setdefault(e.problem or "–", {})[e.model] = e
    compared: list[str] = []
    excluded: dict[str, str] = {}
    for pid, row in by.items():
        missing = [m for m in models if m not in row]
        bad = [m for m in models if m in row and not math.isfinite(driven_energy(row[m]))]
        if missing or bad:
            why = [f"{m} not run" for m in missing]
            for m in bad:
                e = row[m]
                rec = driven_record(e)
                why.append(f"{m} {e.reason if not e.found else ('not driven' if rec is None else rec['status'])}")
            excluded[pid] = ", ".join(why)
        else:
            compared.append(pid)
    per_problem = {pid: {m: {"predicted": by[pid][m].predicted_energy, "driven": driven_energy(by[pid][m]),
                             "per_edge": by[pid][m].real_energy, "planning_time_s": by[pid][m].total_time_s}
                         for m in models} for pid in compared}
    per_model: dict[str, dict[str, Any]] = {}
    for m in models:
        drv = [per_problem[p][m]["driven"] for p in compared]
        pred = [per_problem[p][m]["predicted"] for p in compared]
        d_sum, p_sum = (float(np.sum(drv)), float(np.sum(pred))) if compared else (math.nan, math.nan)
        per_model[m] = {"predicted": p_sum, "driven": d_sum, "error": p_sum - d_sum,
                        "error_pct": 100.0 * (p_sum - d_sum) / abs(d_sum) if compared and d_sum else math.nan,
                        "planning_time_s": float(np.mean([per_problem[p][m]["planning_time_s"] for p in compared]))
                        if compared else math.nan,
                        "driven_spread": _spread(drv)}
    out: dict[str, Any] = {"models": models, "problems": compared, "excluded": excluded,
                           "per_problem": per_problem, "per_model": per_model, "candidate": candidate,
                           "baseline": baseline, "saving_j": math.nan, "saving_pct": math.nan,
                           "saving_pct_spread": _spread([]), "wins": 0}
    if compared and candidate and baseline and candidate != baseline:
        c, b = per_model[candidate]["driven"], per_model[baseline]["driven"]
        pct = [100.0 * (per_problem[p][baseline]["driven"] - per_problem[p][candidate]["driven"])
               / per_problem[p][baseline]["driven"] for p in compared]
        out.update(saving_j=b - c, saving_pct=100.0 * (b - c) / b if b else math.nan,
                   saving_pct_spread=_spread(pct),
                   wins=int(sum(per_problem[p][candidate]["driven"] < per_problem[p][baseline]["driven"]
                                for p in compared)))
    return out


def battery_summary(plans: Iterable[PlanResult | Mapping[str, Any]], battery_wh: float,
                    confidence: float | None = None) -> dict[str, Any]:
    """Whether each found plan stays within a battery budget of ``battery_wh`` [Wh] per mission: at confidence
    ``confidence`` from its path-energy distribution (the plan's ``within_budget`` / ``p_within_budget`` /
    ``energy_quantile``, `joulepath.planning.budget`, set by the demo's `plan_budget`), and as measured (its driven
    energy against the budget).

    Returns
    -------
    dict
        ``battery_wh``, ``budget_j`` (= 3600·Wh), ``confidence``, ``method``, ``per_plan`` (list of {model, problem,
        driven_energy [J], within_budget_driven (bool, or None when not driven to completion), remaining_j,
        within_budget (at P; None when the plan has no budget fields), p_within_budget, energy_quantile [J]}),
        ``per_model`` ({model: {"within", "of" (driven), "max_used_pct", "within_at_p", "of_at_p",
        "min_p_within", "max_quantile_j"}}).
    """
    budget = 3600.0 * float(battery_wh)
    rows = []
    per_model: dict[str, dict[str, Any]] = {}
    for e in (as_plan(p) for p in plans):
        if not e.found:
            continue
        d = driven_energy(e)
        ok = bool(d <= budget) if math.isfinite(d) else None
        rows.append({"model": e.model, "problem": e.problem, "driven_energy": d, "within_budget_driven": ok,
                     "remaining_j": budget - d if math.isfinite(d) else math.nan,
                     "within_budget": e.within_budget, "p_within_budget": e.p_within_budget,
                     "energy_quantile": e.energy_quantile})
        pm = per_model.setdefault(e.model, {"within": 0, "of": 0, "max_used_pct": math.nan, "within_at_p": 0,
                                            "of_at_p": 0, "min_p_within": math.nan, "max_quantile_j": math.nan})
        if ok is not None:
            pm["of"] += 1
            pm["within"] += int(ok)
            used = 100.0 * d / budget if budget > 0 else math.nan
            pm["max_used_pct"] = used if not math.isfinite(pm["max_used_pct"]) else max(pm["max_used_pct"], used)
        if e.within_budget is not None:
            pm["of_at_p"] += 1
            pm["within_at_p"] += int(e.within_budget)
            pw = float(e.p_within_budget)
            pm["min_p_within"] = pw if not math.isfinite(pm["min_p_within"]) else min(pm["min_p_within"], pw)
            q = float(e.energy_quantile)
            pm["max_quantile_j"] = q if not math.isfinite(pm["max_quantile_j"]) else max(pm["max_quantile_j"], q)
    return {"battery_wh": float(battery_wh), "budget_j": budget, "confidence": confidence,
            "method": "within budget at P: the planned path's energy distribution (model spread, edge correlation, "
                      "measured closed-loop overhead; joulepath.planning.budget) gives P(E <= budget) >= P; "
                      "driven: the closed-loop simulated energy against the budget",
            "per_plan": rows, "per_model": per_model}


def headline_lines(summary: Mapping[str, Any] | None, battery: Mapping[str, Any] | None = None) -> list[str]:
    """The headline as sentences: driven energy per model on the same problems, the saving, predicted vs driven,
    planning time, the battery line."""
    if not summary or not summary.get("models"):
        return []
    n = len(summary["problems"])
    lines = []
    pm = summary["per_model"]
    if n:
        parts = []
        for m in summary["models"]:
            r = pm[m]
            sp = r["driven_spread"]
            spread = f" (per mission {sp['mean']:.0f} ± {sp['std']:.0f} J)" if n > 1 else ""
            parts.append(f"{m} {r['driven']:.1f} J{spread}")
        lines.append(f"Driven energy over the same {n} mission(s): " + ", ".join(parts) + ".")
        c, b = summary["candidate"], summary["baseline"]
        if c and b and math.isfinite(summary["saving_j"]):
            sp = summary["saving_pct_spread"]
            spread = (f"; per mission {sp['mean']:+.1f} ± {sp['std']:.1f} % (min {sp['min']:+.1f}, max "
                      f"{sp['max']:+.1f}), {c} cheaper on {summary['wins']} of {n}") if n > 1 else ""
            verb = "saves" if summary["saving_j"] > 0 else "costs"
            lines.append(f"{c} {verb} {abs(summary['saving_j']):.1f} J ({abs(summary['saving_pct']):.1f} %) "
                         f"against {b}{spread}.")
        lines.append("Predicted − driven: " + ", ".join(
            f"{m} {pm[m]['error']:+.1f} J ({pm[m]['error_pct']:+.1f} %)" for m in summary["models"])
            + "; planning time per mission: " + ", ".join(
            f"{m} {pm[m]['planning_time_s']:.2f} s" for m in summary["models"]) + ".")
    else:
        lines.append("No mission was found and driven to completion by every model: nothing to compare.")
    for pid, why in summary.get("excluded", {}).items():
        lines.append(f"{pid} left out of the comparison: {why}.")
    if battery:
        per = battery["per_model"]
        p = battery.get("confidence")
        at_p = [f"{m} {r['within_at_p']}/{r['of_at_p']} ({100 * p:g} % quantile ≤ {r['max_quantile_j']:.0f} J, "
                f"P(E ≤ B) ≥ {r['min_p_within']:.3f})" for m, r in per.items() if r.get("of_at_p")] if p else []
        drv = [f"{m} {r['within']}/{r['of']} (at most {r['max_used_pct']:.0f} % used)" for m, r in per.items()]
        text = f"Battery {battery['battery_wh']:g} Wh ({battery['budget_j']:.0f} J) per mission: "
        if p is not None and at_p:
            text += f"within budget at P = {p:g}: {', '.join(at_p)}; "
        else:
            text += "within budget at a stated confidence: not assessed (no model spread); "
        lines.append(text + f"within budget as driven: {', '.join(drv)}.")
    return lines


def mission_table(summary: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    """(header, rows) of the per-mission comparison: predicted and driven energy per model, and the saving."""
    models = list(summary.get("models", []))
    c, b = summary.get("candidate"), summary.get("baseline")
    head = ["problem"] + [f"{m} {k} [J]" for m in models for k in ("predicted", "driven")]
    if c and b and c != b:
        head.append(f"{c} saving [J, %]")
    rows = []
    for pid in summary.get("problems", []):
        r = summary["per_problem"][pid]
        cells = [pid] + [_fmt(r[m][k]) for m in models for k in ("predicted", "driven")]
        if c and b and c != b:
            sv = r[b]["driven"] - r[c]["driven"]
            cells.append(f"{sv:+.1f} ({100.0 * sv / r[b]['driven']:+.1f} %)")
        rows.append(cells)
    return head, rows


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
    if e.within_budget is not None:
        d.update(energy_quantile=_num(e.energy_quantile), p_within_budget=_num(e.p_within_budget),
                 within_budget=bool(e.within_budget), budget=e.budget)
    rec = driven_record(e)
    if rec is not None:
        d["driven"] = {k: rec.get(k) for k in DRIVEN_KEYS}
        path = driven_path(e)
        if path is not None:
            d["driven_path"] = np.round(path, 6).tolist()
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


def _html_rows(head: Sequence[str], rows: Sequence[Sequence[str]], table_id: str) -> str:
    h = "".join(f"<th>{html.escape(c)}</th>" for c in head)
    b = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f'<table id="{table_id}"><thead><tr>{h}</tr></thead><tbody>{b}</tbody></table>'


def _route_problem(entries: Sequence[PlanResult], missions: Sequence[str] | None) -> str | None:
    """The problem whose route the energy chart shows: the first mission driven by some model, else the first."""
    ids = list(missions) if missions else list(dict.fromkeys(e.problem for e in entries))
    for pid in ids:
        if any(e.problem == pid and driven_record(e) is not None for e in entries):
            return pid
    return ids[0] if ids else None


def write_html(path: Path, hm: HeightMap, entries: Sequence[PlanResult], headline: Sequence[Mapping[str, Any]], *,
               title: str, notes: Sequence[str] = (), lattice: Lattice | None = None,
               summary: Mapping[str, Any] | None = None, battery: Mapping[str, Any] | None = None,
               missions: Sequence[str] | None = None) -> Path:
    """The self-contained HTML page (plotly.js inlined; no external resources): headline sentences and tables,
    the 3D view (``#terrain3d``: planned paths solid, driven paths dashed), the energy along one route with the
    battery state (``#route-energy``), the plans."""
    fig = add_driven_paths(plotly_figure(hm, entries, lattice=lattice), hm, entries,
                           [driven_path(e) for e in entries])
    div = fig.to_html(full_html=False, include_plotlyjs=True, include_mathjax=False, div_id="terrain3d",
                      config={"displaylogo": False, "responsive": True})
    pid = _route_problem(entries, missions)
    on_route = [e for e in entries if e.problem == pid and e.found and len(e.primitives)]
    budget = battery["budget_j"] if battery else None
    route_html = ""
    if on_route:
        rfig = plotly_route_figure(on_route, [_per_edge_driven(e) for e in on_route], budget_j=budget,
                                   lattice=lattice, title=f"{pid or 'route'}: energy along the route")
        route_html = rfig.to_html(full_html=False, include_plotlyjs=False, include_mathjax=False,
                                  div_id="route-energy", config={"displaylogo": False, "responsive": True})
    data = json.dumps(_clean({"headline": list(headline), "summary": summary, "battery": battery,
                              "plans": [_entry_json(e) for e in entries]}))
    data = data.replace("</", "<\\/")
    notes_html = "".join(f'<p class="note">{html.escape(n)}</p>' for n in notes)
    lines_html = "".join(f"<p><b>{html.escape(n)}</b></p>" for n in headline_lines(summary, battery))
    mission_html = ""
    if summary and summary.get("problems"):
        mission_html = "<h2>Missions (like with like)</h2>" + _html_rows(*mission_table(summary), "missions")
    others = [e for e in entries if missions and e.problem not in missions]
    leg_html = ""
    if others:
        leg_html = ("<h2>Short leg (every model, DynSim included)</h2>"
                    + _html_table(headline_table(others)).replace('id="headline"', 'id="leg"'))
    page = (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"
        f"<h1>{html.escape(title)}</h1>"
        f"{lines_html}<h2>Headline</h2>"
        f"{_html_table(headline)}"
        '<p class="note">predicted/real: net energy E_c − E_r summed over the found plans [J]; real = the simulator '
        "driving each edge from its nominal start pose (per-edge); driven = the whole path in one closed-loop drive, "
        "steering motor included (what the battery pays), summed over completed drives; error = predicted − real; "
        "edge MAE = mean absolute per-edge error; planning time = wall time of all queries.</p>"
        f"{mission_html}{leg_html}"
        f"{notes_html}<h2>Terrain and paths (drag to rotate; dashed: driven)</h2>{div}"
        + (f"<h2>Energy along the route and battery state</h2>{route_html}"
           '<p class="note">Predicted: the planning model\'s cumulative edge energies; driven: the closed-loop '
           "drive's "
           "(per-edge real where the path was not driven). Shaded: the predicted central interval at the report's "
           "confidence (joulepath.planning.budget: bias-corrected mean, fitted spread, closed-loop overhead), "
           "for models with a fitted spread. Battery: budget minus the driven energy so far.</p>" if route_html else "")
        + f"<h2>Plans</h2>{_html_plans(entries)}"
        f'<script type="application/json" id="joulepath-data">{data}</script>'
        "</body></html>\n"
    )
    write_text(path, page)
    return path


def _per_edge_driven(e: PlanResult) -> np.ndarray | None:
    """(k,) driven net energy per edge [J] of a completed drive, else None."""
    rec = driven_record(e)
    if rec is None or str(rec.get("status")) != "ok":
        return None
    v = np.asarray(rec.get("per_edge") or [], dtype=float)
    return v if v.shape == (len(e.primitives),) else None


def write_markdown(path: Path, entries: Sequence[PlanResult], headline: Sequence[Mapping[str, Any]], *, title: str,
                   hm: HeightMap, notes: Sequence[str] = (), figures: Sequence[str] = (),
                   summary: Mapping[str, Any] | None = None, battery: Mapping[str, Any] | None = None,
                   missions: Sequence[str] | None = None) -> Path:
    """``report.md``: headline sentences and table, the per-mission comparison, figures, one row per plan."""
    xmin, ymin, xmax, ymax = hm.bounds
    lines = [f"# {title}", ""]
    lines += [f"Terrain: {hm.shape[1]} × {hm.shape[0]} cells of {hm.resolution:g} m "
              f"({xmax - xmin:.2f} m × {ymax - ymin:.2f} m).", ""]
    lines += list(notes) + ([""] if notes else [])
    hl = headline_lines(summary, battery)
    lines += ["## Headline", ""] + [f"**{t}**" for t in hl] + ([""] if hl else [])
    lines += [markdown_table(headline), "",
              "predicted/real: net energy E_c − E_r [J] summed over the found plans (real = simulator, each edge from "
              "its nominal start pose); driven = whole path in one closed-loop drive, steering included, summed "
              "over completed drives; error = predicted − real; edge MAE = mean |predicted − real| per edge.", ""]
    if summary and summary.get("problems"):
        head, rows = mission_table(summary)
        lines += ["## Missions (like with like)", "", "| " + " | ".join(head) + " |",
                  "|" + "|".join(" --- " for _ in head) + "|"] + ["| " + " | ".join(r) + " |" for r in rows] + [""]
    others = [e for e in entries if missions and e.problem not in missions]
    if others:
        lines += ["## Short leg (every model, DynSim included)", "", markdown_table(headline_table(others)), ""]
    for f in figures:
        lines += [f"![{Path(f).stem}]({f})", ""]
    lines += ["## Plans", "", "| problem | model | found | edges | length [m] | predicted [J] | real [J] | "
              "driven [J] | nodes | time [s] |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for e in entries:
        rec = driven_record(e)
        drv = "–" if rec is None else (_fmt(float(rec["energy"])) if rec.get("status") == "ok" else rec["status"])
        lines.append(
            f"| {e.problem or '–'} | {e.model} | {'yes' if e.found else e.reason} | "
            f"{len(e.primitives)} | "
            f"{e.length:.2f} | {_fmt(e.predicted_energy)} | {_fmt(e.real_energy)} | {drv} | {e.nodes_expanded} | "
            f"{e.total_time_s:.2f} |")
    lines.append("")
    write_text(path, "\n".join(lines))
    return path


def _fmt(v: float) -> str:
    return f"{v:.1f}" if math.isfinite(v) else "–"


def write_report(out_dir: str | Path, terrain: Terrain | HeightMap, plans: Sequence[Any],
                 headline: Sequence[Mapping[str, Any]] | None = None, *, title: str = "joulepath report",
                 notes: Sequence[str] = (), lattice: Lattice | None = None,
                 summary: Mapping[str, Any] | None = None, battery: Mapping[str, Any] | None = None,
                 missions: Sequence[str] | None = None) -> dict[str, Path]:
    """Write ``report.md``, ``paths.png``, ``energy.png``, (``route.png``), ``report.html`` and ``report.json``.

    Parameters
    ----------
    out_dir : path
        Created if missing.
    terrain : Terrain or HeightMap
    plans : sequence of PlanResult or plan.json entries
    headline : rows as from `headline_table`; computed from ``plans`` (the ``missions`` among them) when None.
    notes : lines of text added under the title.
    summary, battery : `mission_summary` / `battery_summary` results; the summary is computed from the missions
        when None, the battery line is left out when None.
    missions : problem ids of the missions (the rest, e.g. DynSim's short leg, is tabled apart); None: all.

    Returns
    -------
    dict
        ``{"markdown", "html", "json", "paths_png", "energy_png"}`` (and ``"route_png"`` when some plan was
        driven closed-loop) → written paths.
    """
    out = Path(out_dir)
    check_writable_dir(out)
    out.mkdir(parents=True, exist_ok=True)
    hm = terrain.heightmap if isinstance(terrain, Terrain) else terrain
    entries = [as_plan(p) for p in plans]
    mission_entries = [e for e in entries if not missions or e.problem in missions]
    head = list(headline) if headline is not None else headline_table(mission_entries)
    summary = summary if summary is not None else mission_summary(mission_entries)
    files = {
        "paths_png": plot_paths(hm, entries, out / "paths.png", layout="panels", lattice=lattice, title=title),
        "energy_png": plot_problem_energy(entries, [driven_energy(e) for e in entries], out / "energy.png"),
    }
    figures = ["paths.png", "energy.png"]
    driven = [e for e in mission_entries if _per_edge_driven(e) is not None]
    if driven:
        ids = list(dict.fromkeys(e.problem for e in driven))[:4]
        shown = [e for e in driven if e.problem in ids]
        files["route_png"] = plot_route_energy(shown, [_per_edge_driven(e) for e in shown], out / "route.png",
                                               budget_j=battery["budget_j"] if battery else None, lattice=lattice)
        figures.append("route.png")
    files["markdown"] = write_markdown(out / "report.md", entries, head, title=title, hm=hm, notes=notes,
                                       figures=figures, summary=summary, battery=battery, missions=missions)
    files["html"] = write_html(out / "report.html", hm, entries, head, title=title, notes=notes, lattice=lattice,
                               summary=summary, battery=battery, missions=missions)
    js = out / "report.json"
    write_text(js, json.dumps(_clean({"title": title, "headline": head, "summary": summary, "battery": battery,
                                      "plans": [_entry_json(e) for e in entries]}), indent=1))
    files["json"] = js
    return files
