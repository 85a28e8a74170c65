"""Reports of planning runs: Markdown, PNG figures and one self-contained, offline HTML page with a 3D view.

`write_report(out_dir, terrain, plans)` takes a terrain and a list of plans — `PlanResult` objects or entries of
the planner's ``plan.json`` (issue 5: ``model``, ``found``, ``poses``, ``primitives``, ``edges`` with
``energy_consumed``/``energy_recovered`` [J], ``predicted_energy``, ``nodes_expanded``, ``node_time_s``,
``total_time_s``; after verification also ``real_energy`` [J] and per edge ``real_energy_consumed`` /
``real_energy_recovered``) — and writes:

- ``report.md``: the headline table and one row per plan;
- ``paths.png``: hillshade with every model's paths, each edge coloured by its energy (real where verified);
- ``energy.png``: bar chart of total predicted and real energy per model;
- ``report.html``: plotly 3D view (terrain surface decimated to ≤ 200 × 200, each path as a 3D line lifted
  `LIFT` above the surface) and the headline numbers; plotly.js is inlined, so the page needs no network.
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.lattice import Lattice
from joulepath.terrain.bundle import Terrain
from joulepath.terrain.heightmap import HeightMap

MAX_SURFACE = 200
"""Most rows and columns of the terrain surface drawn in the HTML view (the map is decimated by striding)."""

LIFT = 0.05
"""Height [m] the 3D path lines are drawn above the terrain surface so they are not hidden by it."""

SAMPLES_PER_EDGE = 12
"""Points per primitive arc in the drawn paths (the arcs are sampled, not just their end poses joined)."""

MODEL_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf")


@dataclass
class PlanEntry:
    """One plan, normalised from a `PlanResult` or a plan.json entry.

    Attributes
    ----------
    model : str
    found : bool
    poses : (k+1, 3) float
    primitives : (k,) int
    energy_consumed, energy_recovered : (k,) float
        Predicted E_c, E_r per edge [J].
    real_consumed, real_recovered : (k,) float or None
        Simulator E_c, E_r per edge [J] when verified.
    total_time_s, node_time_s : float
    nodes_expanded : int
    problem : str
        Label of the start–goal problem (plans with the same label are the same problem).
    start, goal : (3,), (2,) float or None
    """

    model: str
    found: bool
    poses: np.ndarray
    primitives: np.ndarray
    energy_consumed: np.ndarray
    energy_recovered: np.ndarray
    real_consumed: np.ndarray | None = None
    real_recovered: np.ndarray | None = None
    real_energy_total: float | None = None
    total_time_s: float = 0.0
    node_time_s: float = 0.0
    nodes_expanded: int = 0
    problem: str = ""
    start: np.ndarray | None = None
    goal: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def predicted_net(self) -> np.ndarray:
        """(k,) predicted net energy per edge [J]."""
        return self.energy_consumed - self.energy_recovered

    @property
    def real_net(self) -> np.ndarray | None:
        """(k,) simulator net energy per edge [J], or None when not verified."""
        if self.real_consumed is None or self.real_recovered is None:
            return None
        return self.real_consumed - self.real_recovered

    @property
    def predicted_energy(self) -> float:
        """Total predicted net energy [J] (NaN when not found)."""
        return float(np.sum(self.predicted_net)) if self.found else math.nan

    @property
    def real_energy(self) -> float:
        """Total real (simulator) net energy [J]: sum of the verified edges, NaN when not verified/found."""
        if not self.found:
            return math.nan
        rn = self.real_net
        if rn is not None:
            return float(np.sum(rn))
        return math.nan if self.real_energy_total is None else float(self.real_energy_total)

    @property
    def length(self) -> float:
        """Path length [m] along the chords of the poses."""
        if len(self.poses) < 2:
            return 0.0
        return float(np.sum(np.hypot(*np.diff(self.poses[:, :2], axis=0).T)))


def plan_entry(plan: Any, problem: str = "") -> PlanEntry:
    """A `PlanEntry` from a `PlanResult` (or anything with its attributes) or a plan.json dict."""
    if not isinstance(plan, Mapping):
        d = plan.to_dict() if hasattr(plan, "to_dict") else dict(vars(plan))
        if hasattr(plan, "poses"):  # full precision (to_dict rounds to 1 µm; the simulator check needs the exact pose)
            d["poses"] = np.asarray(plan.poses, dtype=np.float64)
        for key in ("real_energy_consumed", "real_energy_recovered", "problem"):
            if hasattr(plan, key) and key not in d:
                d[key] = getattr(plan, key)
        plan = d
    poses = np.asarray(plan.get("poses", []), dtype=np.float64).reshape(-1, 3)
    prims = np.asarray(plan.get("primitives", []), dtype=np.int64).reshape(-1)
    edges = list(plan.get("edges", []))
    ec = np.array([e["energy_consumed"] for e in edges], dtype=np.float64)
    er = np.array([e["energy_recovered"] for e in edges], dtype=np.float64)
    rc = rr = None
    if edges and all("real_energy_consumed" in e for e in edges):
        rc = np.array([e["real_energy_consumed"] for e in edges], dtype=np.float64)
        rr = np.array([e["real_energy_recovered"] for e in edges], dtype=np.float64)
    elif "real_energy_consumed" in plan and plan["real_energy_consumed"] is not None:
        rc = np.asarray(plan["real_energy_consumed"], dtype=np.float64).reshape(-1)
        rr = np.asarray(plan["real_energy_recovered"], dtype=np.float64).reshape(-1)
    real_total = plan.get("real_energy")
    known = {"model", "found", "poses", "primitives", "edges", "total_time_s", "node_time_s", "nodes_expanded",
             "problem", "start", "goal", "real_energy", "real_energy_consumed", "real_energy_recovered"}
    return PlanEntry(
        model=str(plan.get("model", "model")),
        found=bool(plan.get("found", len(prims) > 0)),
        poses=poses,
        primitives=prims,
        energy_consumed=ec,
        energy_recovered=er,
        real_consumed=rc,
        real_recovered=rr,
        real_energy_total=None if real_total is None else float(real_total),
        total_time_s=float(plan.get("total_time_s", 0.0) or 0.0),
        node_time_s=float(plan.get("node_time_s", 0.0) or 0.0),
        nodes_expanded=int(plan.get("nodes_expanded", 0) or 0),
        problem=str(plan.get("problem", problem) or problem),
        start=None if plan.get("start") is None else np.asarray(plan["start"], dtype=np.float64),
        goal=None if plan.get("goal") is None else np.asarray(plan["goal"], dtype=np.float64),
        extra={k: v for k, v in plan.items() if k not in known and _jsonable(v)},
    )


def _jsonable(v: Any) -> bool:
    return isinstance(v, str | int | float | bool) or v is None


def headline_table(plans: Iterable[PlanEntry | Any]) -> list[dict[str, Any]]:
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
    entries = [p if isinstance(p, PlanEntry) else plan_entry(p) for p in plans]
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
        rn = e.real_net
        if rn is not None and rn.shape == e.predicted_net.shape:
            a["edge_err"].extend(np.abs(e.predicted_net - rn).tolist())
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


# --------------------------------------------------------------------------------------------------- geometry


def hillshade(hm: HeightMap, azimuth_deg: float = 315.0, altitude_deg: float = 45.0) -> np.ndarray:
    """(ny, nx) float in [0, 1]: Lambertian shading of the map lit from ``azimuth`` (clockwise from north = +y)
    and ``altitude`` above the horizon; no-data cells are NaN."""
    z = hm.filled("nearest").z if np.isnan(hm.z).any() and np.isfinite(hm.z).any() else hm.z
    gy, gx = np.gradient(z, hm.resolution)
    az = math.radians(azimuth_deg)
    alt = math.radians(altitude_deg)
    light = np.array([math.sin(az) * math.cos(alt), math.cos(az) * math.cos(alt), math.sin(alt)])
    norm = np.sqrt(gx**2 + gy**2 + 1.0)
    shade = (-gx * light[0] - gy * light[1] + light[2]) / norm
    shade = np.clip(shade, 0.0, 1.0)
    return np.where(np.isnan(hm.z), np.nan, shade)


def path_curve(entry: PlanEntry, lattice: Lattice | None = None, samples: int = SAMPLES_PER_EDGE) -> np.ndarray:
    """(m, 2) x, y [m] of the drawn path: each edge's arc sampled at ``samples`` points from its start pose.

    Edge i of ``m = k * samples + 1`` points spans rows ``i*samples … (i+1)*samples``. The planner's lattice
    mode snaps edge ends to cell centres, so the last sample of an arc may differ by up to half a cell from the
    next pose; the drawn curve uses the arcs (what the rover drives) and ends on the final pose.
    """
    lat = lattice or Lattice()
    k = len(entry.primitives)
    if k == 0 or len(entry.poses) < k + 1:
        return entry.poses[:, :2].copy()
    s = np.linspace(0.0, lat.length, samples, endpoint=False)
    arcs = lat.sample(entry.poses[:k], entry.primitives, s)[:, :, :2].reshape(-1, 2)
    return np.vstack([arcs, entry.poses[k, :2]])


def edge_colour_values(entry: PlanEntry) -> tuple[np.ndarray, str]:
    """(k,) net energy per edge [J] used to colour a path (real where verified, else predicted), and which."""
    rn = entry.real_net
    if rn is not None and rn.shape == entry.predicted_net.shape:
        return rn, "real"
    return entry.predicted_net, "predicted"


def decimate(hm: HeightMap, max_cells: int = MAX_SURFACE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x (nx',), y (ny',), z (ny', nx')) of the map strided so that nx', ny' ≤ ``max_cells`` (last row and column
    kept, so the drawn surface spans the whole map)."""
    ny, nx = hm.shape

    def idx(n: int) -> np.ndarray:
        if n <= max_cells:
            return np.arange(n)
        return np.unique(np.round(np.linspace(0, n - 1, max_cells)).astype(np.int64))

    iy, ix = idx(ny), idx(nx)
    return hm.x[ix], hm.y[iy], hm.z[np.ix_(iy, ix)]


# --------------------------------------------------------------------------------------------------- figures


def _model_colours(entries: Sequence[PlanEntry]) -> dict[str, str]:
    models = list(dict.fromkeys(e.model for e in entries))
    return {m: MODEL_COLOURS[i % len(MODEL_COLOURS)] for i, m in enumerate(models)}


def plot_paths(hm: HeightMap, entries: Sequence[PlanEntry], path: Path, *, lattice: Lattice | None = None,
               title: str = "") -> Path:
    """Hillshade with one panel per model; each path's edges coloured by net energy per edge [J] (one shared
    colour scale), start ○ and goal ×. Writes a PNG to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    models = list(dict.fromkeys(e.model for e in entries)) or ["(no plans)"]
    vals = [edge_colour_values(e)[0] for e in entries if e.found and len(e.primitives)]
    allv = np.concatenate(vals) if vals else np.zeros(1)
    vmax = float(np.nanmax(np.abs(allv))) or 1.0
    lo = float(np.nanmin(allv))
    norm = matplotlib.colors.Normalize(vmin=min(lo, 0.0) if lo < 0 else 0.0, vmax=vmax)
    ncol = len(models)
    xmin, ymin, xmax, ymax = hm.bounds
    aspect = (ymax - ymin) / max(xmax - xmin, 1e-9)
    fig, axes = plt.subplots(1, ncol, figsize=(4.6 * ncol + 0.8, 4.6 * aspect + 0.9), squeeze=False,
                             constrained_layout=True)
    shade = hillshade(hm)
    half = 0.5 * hm.resolution
    extent = (xmin - half, xmax + half, ymin - half, ymax + half)
    mappable = None
    for ax, model in zip(axes[0], models, strict=True):
        ax.imshow(shade, origin="lower", extent=extent, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        finite = np.isfinite(hm.z)
        if finite.sum() > 4 and np.ptp(hm.z[finite]) > 0:
            ax.contour(hm.x, hm.y, hm.z, levels=10, colors="k", linewidths=0.3, alpha=0.35)
        what = "predicted"
        for e in entries:
            if e.model != model:
                continue
            if e.start is not None:
                ax.plot(e.start[0], e.start[1], "o", mfc="none", mec="k", ms=7)
            if e.goal is not None:
                ax.plot(e.goal[0], e.goal[1], "x", c="k", ms=7, mew=2)
            if not e.found or not len(e.primitives):
                continue
            curve = path_curve(e, lattice)
            v, what = edge_colour_values(e)
            k = len(e.primitives)
            per = (len(curve) - 1) // k
            segs = np.stack([curve[:-1], curve[1:]], axis=1)
            lc = LineCollection(segs, cmap="plasma", norm=norm, linewidths=3.0)
            lc.set_array(np.repeat(v, per)[: len(segs)] if per else np.full(len(segs), v.mean()))
            ax.add_collection(lc)
            mappable = lc
        ax.set_title(f"{model} (edge colour: {what} net energy)", fontsize=9)
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    if mappable is not None:
        fig.colorbar(mappable, ax=list(axes[0]), shrink=0.85, label="net energy per edge [J]")
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_energy_bars(headline: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Bar chart of total predicted and real (simulator) net energy [J] per model. Writes a PNG to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    models = [str(r["model"]) for r in headline]
    pred = np.array([r.get("predicted_energy", math.nan) for r in headline], dtype=float)
    real = np.array([r.get("real_energy", math.nan) for r in headline], dtype=float)
    x = np.arange(len(models))
    fig, ax = plt.subplots(figsize=(max(4.0, 1.6 * len(models) + 2), 3.6), constrained_layout=True)
    w = 0.38
    ax.bar(x - w / 2, np.nan_to_num(pred), w, label="predicted", color="#4c72b0")
    ax.bar(x + w / 2, np.nan_to_num(real), w, label="real (simulator)", color="#dd8452")
    for xi, p, r in zip(x, pred, real, strict=True):
        for dx, v in ((-w / 2, p), (w / 2, r)):
            ax.text(xi + dx, np.nan_to_num(v), "–" if not np.isfinite(v) else f"{v:.0f}", ha="center",
                    va="bottom", fontsize=8)
    ax.set_xticks(x, models)
    ax.set_ylabel("net energy over all problems [J]")
    ax.axhline(0, color="k", lw=0.6)
    ax.legend(fontsize=8)
    ax.set_title("Energy per model")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------------------------------- html


def plotly_figure(hm: HeightMap, entries: Sequence[PlanEntry], *, lattice: Lattice | None = None,
                  max_cells: int = MAX_SURFACE, lift: float = LIFT) -> Any:
    """The plotly 3D figure: the terrain surface (decimated) and each plan's path as a 3D line ``lift`` [m]
    above the surface, one legend group per model. Coordinates are plain lists (rounded to 0.1 mm) so the
    page's JSON holds every path's numbers as text."""
    import plotly.graph_objects as go

    x, y, z = decimate(hm, max_cells)
    zl = np.where(np.isfinite(z), np.round(z, 4), None).tolist()
    fig = go.Figure()
    fig.add_trace(go.Surface(x=np.round(x, 4).tolist(), y=np.round(y, 4).tolist(), z=zl, colorscale="Earth",
                             showscale=False, name="terrain", hoverinfo="x+y+z", opacity=1.0))
    colours = _model_colours(entries)
    shown: set[str] = set()
    for e in entries:
        if not e.found or not len(e.primitives):
            continue
        curve = path_curve(e, lattice)
        zc = hm.height(curve[:, 0], curve[:, 1]) + lift
        v, what = edge_colour_values(e)
        per = max((len(curve) - 1) // len(e.primitives), 1)
        text = [f"edge {min(i // per, len(v) - 1)}: {what} {v[min(i // per, len(v) - 1)]:.1f} J"
                for i in range(len(curve))]
        fig.add_trace(go.Scatter3d(
            x=np.round(curve[:, 0], 4).tolist(), y=np.round(curve[:, 1], 4).tolist(),
            z=np.where(np.isfinite(zc), np.round(zc, 4), None).tolist(), mode="lines",
            line={"color": colours[e.model], "width": 6}, name=e.model, legendgroup=e.model,
            showlegend=e.model not in shown, text=text, hoverinfo="text+name"))
        shown.add(e.model)
    xmin, ymin, xmax, ymax = hm.bounds
    finite = z[np.isfinite(z)]
    zr = float(np.ptp(finite)) if finite.size else 1.0
    span = max(xmax - xmin, ymax - ymin, 1e-9)
    fig.update_layout(
        scene={"xaxis_title": "x [m]", "yaxis_title": "y [m]", "zaxis_title": "z [m]", "aspectmode": "manual",
               "aspectratio": {"x": (xmax - xmin) / span, "y": (ymax - ymin) / span,
                               "z": max(zr / span, 0.08) * 1.0},
               "camera": {"eye": {"x": -0.95, "y": -1.25, "z": 0.75}}},
        margin={"l": 0, "r": 0, "t": 30, "b": 0}, height=620, legend={"x": 0.01, "y": 0.99},
    )
    return fig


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


def _html_plans(entries: Sequence[PlanEntry]) -> str:
    head = "".join(f"<th>{h}</th>" for h in ("problem", "model", "result", "edges", "length [m]", "predicted [J]",
                                                "real [J]", "nodes", "time [s]"))
    rows = []
    for e in entries:
        result = "found" if e.found else str(e.extra.get("reason", "not found"))
        cells = (e.problem or "–", e.model, result, str(len(e.primitives)), f"{e.length:.2f}",
                 _fmt(e.predicted_energy), _fmt(e.real_energy), str(e.nodes_expanded), f"{e.total_time_s:.2f}")
        rows.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in cells) + "</tr>")
    return f'<table id="plans"><thead><tr>{head}</tr></thead><tbody>{"".join(rows)}</tbody></table>'


def _entry_json(e: PlanEntry) -> dict[str, Any]:
    d: dict[str, Any] = {
        "model": e.model, "problem": e.problem, "found": e.found,
        "poses": np.round(e.poses, 6).tolist(), "primitives": e.primitives.tolist(),
        "energy_consumed": e.energy_consumed.tolist(), "energy_recovered": e.energy_recovered.tolist(),
        "predicted_energy": _num(e.predicted_energy), "real_energy": _num(e.real_energy),
        "total_time_s": e.total_time_s, "node_time_s": e.node_time_s, "nodes_expanded": e.nodes_expanded,
    }
    if e.real_consumed is not None and e.real_recovered is not None:
        d["real_energy_consumed"] = e.real_consumed.tolist()
        d["real_energy_recovered"] = e.real_recovered.tolist()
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


def write_html(path: Path, hm: HeightMap, entries: Sequence[PlanEntry], headline: Sequence[Mapping[str, Any]], *,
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
    path.write_text(page, encoding="utf-8")
    return path


def write_markdown(path: Path, entries: Sequence[PlanEntry], headline: Sequence[Mapping[str, Any]], *, title: str,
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
            f"| {e.problem or '–'} | {e.model} | {'yes' if e.found else e.extra.get('reason', 'no')} | "
            f"{len(e.primitives)} | "
            f"{e.length:.2f} | {_fmt(e.predicted_energy)} | {_fmt(e.real_energy)} | {e.nodes_expanded} | "
            f"{e.total_time_s:.2f} |")
    lines.append("")
    path.write_text("\n".join(lines), encoding="utf-8")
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
    plans : sequence of PlanResult, PlanEntry or plan.json dicts
    headline : rows as from `headline_table`; computed from ``plans`` when None.
    notes : lines of text added under the title.

    Returns
    -------
    dict
        ``{"markdown", "html", "json", "paths_png", "energy_png"}`` → written paths.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    hm = terrain.heightmap if isinstance(terrain, Terrain) else terrain
    entries = [p if isinstance(p, PlanEntry) else plan_entry(p) for p in plans]
    head = list(headline) if headline is not None else headline_table(entries)
    files = {
        "paths_png": plot_paths(hm, entries, out / "paths.png", lattice=lattice, title=title),
        "energy_png": plot_energy_bars(head, out / "energy.png"),
    }
    files["markdown"] = write_markdown(out / "report.md", entries, head, title=title, hm=hm, notes=notes,
                                       figures=("paths.png", "energy.png"))
    files["html"] = write_html(out / "report.html", hm, entries, head, title=title, notes=notes, lattice=lattice)
    js = out / "report.json"
    js.write_text(json.dumps(_clean({"title": title, "headline": head, "plans": [_entry_json(e) for e in entries]}),
                             indent=1), encoding="utf-8")
    files["json"] = js
    return files
