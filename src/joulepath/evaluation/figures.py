"""Every figure joulepath draws of terrains and plans: one hillshade, one model colour table, one path plot.

- `hillshade`: Lambertian shading of a height map (optionally contrast-stretched, as matplotlib's
  ``LightSource.hillshade`` does).
- `MODEL_COLOURS` / `model_colours`: the colour of each model, in the order the models first appear.
- `plot_paths`: plans drawn on the hillshade, each edge coloured by its net energy [J] (real where verified,
  else predicted): ``layout="panels"`` (one panel per model, the report's ``paths.png``) or ``"overlay"`` (all
  models in one zoomed panel with their outline colour, the paper's Fig. 6 and ``plan --plot``).
- `plot_problem_energy`: predicted and measured energy per model, grouped by problem (the report's ``energy.png``).
- `plotly_figure`: the report's 3D view (terrain surface and paths).
- `plot_terrain`: a terrain's hillshade with its slope overlaid (``joulepath terrain show``).

Plans are `joulepath.planning.result.PlanResult` objects. Only this package and ``cli`` plot.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.fileio import atomic_path, check_writable_dir
from joulepath.lattice import Lattice
from joulepath.planning.result import PlanResult
from joulepath.terrain.heightmap import HeightMap

MAX_SURFACE = 200
"""Most rows and columns of the terrain surface drawn in the HTML view (the map is decimated by striding)."""

LIFT = 0.05
"""Height [m] the 3D path lines are drawn above the terrain surface so they are not hidden by it."""

SAMPLES_PER_EDGE = 12
"""Points per primitive arc in the drawn paths (the arcs are sampled, not just their end poses joined)."""

MODEL_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf")
"""Colour of the i-th model (cycled)."""

TERRAIN_SHOW_AZIMUTH = 225.0
"""Light azimuth [deg clockwise from +y] of `plot_terrain`: what ``LightSource(azdeg=315)`` gave on maps drawn
with ``origin="lower"`` (matplotlib assumes row 0 at the top, so its north-west light lands in the south-west)."""

LAYOUTS = ("panels", "overlay")


# --------------------------------------------------------------------------------------------------- geometry


def model_colours(models: Sequence[str]) -> dict[str, str]:
    """{model: colour} for the distinct ``models`` in the order they first appear."""
    names = list(dict.fromkeys(models))
    return {m: MODEL_COLOURS[i % len(MODEL_COLOURS)] for i, m in enumerate(names)}


def hillshade(hm: HeightMap, azimuth_deg: float = 315.0, altitude_deg: float = 45.0, *,
              stretch: bool = False) -> np.ndarray:
    """(ny, nx) float in [0, 1]: Lambertian shading of the map lit from ``azimuth`` (clockwise from north = +y)
    and ``altitude`` above the horizon; no-data cells are NaN (shaded after a nearest fill).

    ``stretch=False`` clips the cosine to [0, 1] (a flat map lit at 45° is sin 45°); ``stretch=True`` rescales
    its range over the map to [0, 1] instead (matplotlib's ``LightSource.hillshade``: more contrast on gentle
    terrain, a flat map keeps its value).
    """
    z = hm.filled("nearest").z if np.isnan(hm.z).any() and np.isfinite(hm.z).any() else hm.z
    gy, gx = np.gradient(z, hm.resolution)
    az = math.radians(azimuth_deg)
    alt = math.radians(altitude_deg)
    light = np.array([math.sin(az) * math.cos(alt), math.cos(az) * math.cos(alt), math.sin(alt)])
    norm = np.sqrt(gx**2 + gy**2 + 1.0)
    shade = (-gx * light[0] - gy * light[1] + light[2]) / norm
    if stretch:
        lo, hi = float(np.min(shade)), float(np.max(shade))
        if hi - lo > 1e-6:
            shade = (shade - lo) / (hi - lo)
    shade = np.clip(shade, 0.0, 1.0)
    return np.where(np.isnan(hm.z), np.nan, shade)


def _extent(hm: HeightMap) -> tuple[float, float, float, float]:
    """imshow extent (left, right, bottom, top) [m] of the map's cells (cell centres on the grid nodes)."""
    xmin, ymin, xmax, ymax = hm.bounds
    half = 0.5 * hm.resolution
    return (xmin - half, xmax + half, ymin - half, ymax + half)


def path_curve(plan: PlanResult, lattice: Lattice | None = None, samples: int = SAMPLES_PER_EDGE) -> np.ndarray:
    """(m, 2) x, y [m] of the drawn path: each edge's arc sampled at ``samples`` points from its start pose.

    Edge i of ``m = k * samples + 1`` points spans rows ``i*samples … (i+1)*samples``. The planner's lattice
    mode snaps edge ends to cell centres, so the last sample of an arc may differ by up to half a cell from the
    next pose; the drawn curve uses the arcs (what the rover drives) and ends on the final pose.
    """
    lat = lattice or Lattice()
    k = len(plan.primitives)
    if k == 0 or len(plan.poses) < k + 1:
        return plan.poses[:, :2].copy()
    s = np.linspace(0.0, lat.length, samples, endpoint=False)
    arcs = lat.sample(plan.poses[:k], plan.primitives, s)[:, :, :2].reshape(-1, 2)
    return np.vstack([arcs, plan.poses[k, :2]])


def edge_colour_values(plan: PlanResult) -> tuple[np.ndarray, str]:
    """(k,) net energy per edge [J] used to colour a path (real where verified, else predicted), and which."""
    v = plan.verification
    if v is not None and v.energy_net.shape == plan.energy_net.shape:
        return v.energy_net, "real"
    return plan.energy_net, "predicted"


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


def _finite(v: np.ndarray | None) -> bool:
    return v is not None and bool(np.all(np.isfinite(v)))


# --------------------------------------------------------------------------------------------------- PNG figures


def savefig(fig: Any, path: str | Path, **kwargs: Any) -> Path:
    """Write the matplotlib figure ``fig`` to ``path`` atomically (`joulepath.fileio.atomic_path`) and close it:
    drawn into a temporary file beside it with an explicit ``format=`` (the file's suffix, default PNG), then
    renamed, so a failed or killed draw leaves the previous figure untouched. Missing parent directories are
    created; an unwritable ``path`` is an `OutputError`. ``fig`` is closed whatever happens. ``kwargs`` go to
    ``Figure.savefig`` (``dpi``…). Returns ``path``."""
    path = Path(path)
    try:
        check_writable_dir(path.parent)
        path.parent.mkdir(parents=True, exist_ok=True)
        fmt = path.suffix.lower().lstrip(".") or "png"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=fmt, **kwargs)
    finally:
        _pyplot().close(fig)
    return path


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_paths(hm: HeightMap, plans: Sequence[PlanResult], path: str | Path, *, layout: str = "panels",
               title: str = "", lattice: Lattice | None = None) -> Path:
    """Draw ``plans`` on the hillshade of ``hm``, each edge coloured by its net energy [J] on one shared scale
    (real where verified, else predicted), start ○ and goal ×; writes a PNG to ``path``.

    ``layout="panels"``: one panel per model over the whole map, with height contours (the report).
    ``layout="overlay"``: every plan in one panel zoomed on the paths (2 m margin), each line outlined in its
    model's colour and labelled with its predicted and real totals (Fig. 6, ``plan --plot``).
    """
    if layout not in LAYOUTS:
        raise ValueError(f"layout {layout!r}: choose one of {', '.join(LAYOUTS)}")
    plt = _pyplot()
    fig = _overlay(plt, hm, plans, title, lattice) if layout == "overlay" else _panels(plt, hm, plans, title, lattice)
    return savefig(fig, path, dpi=110)


def _panels(plt: Any, hm: HeightMap, plans: Sequence[PlanResult], title: str, lattice: Lattice | None) -> Any:
    import matplotlib
    from matplotlib.collections import LineCollection

    models = list(dict.fromkeys(e.model for e in plans)) or ["(no plans)"]
    vals = [edge_colour_values(e)[0] for e in plans if e.found and len(e.primitives)]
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
    extent = _extent(hm)
    mappable = None
    for ax, model in zip(axes[0], models, strict=True):
        ax.imshow(shade, origin="lower", extent=extent, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        finite = np.isfinite(hm.z)
        if finite.sum() > 4 and np.ptp(hm.z[finite]) > 0:
            ax.contour(hm.x, hm.y, hm.z, levels=10, colors="k", linewidths=0.3, alpha=0.35)
        what = "predicted"
        for e in plans:
            if e.model != model:
                continue
            _markers(ax, e, ms=7)
            if not e.found or not len(e.primitives):
                continue
            curve = path_curve(e, lattice)
            v, what = edge_colour_values(e)
            per = (len(curve) - 1) // len(e.primitives)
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
    return fig


def _overlay(plt: Any, hm: HeightMap, plans: Sequence[PlanResult], title: str, lattice: Lattice | None,
             samples: int = SAMPLES_PER_EDGE) -> Any:
    import matplotlib
    from matplotlib.collections import LineCollection

    lat = lattice or Lattice()
    extent = _extent(hm)
    fig, ax = plt.subplots(figsize=(7.5, 6.5), constrained_layout=True)
    ax.imshow(hillshade(hm), origin="lower", extent=extent, cmap="gray", vmin=0, vmax=1)
    vals = [edge_colour_values(e)[0] for e in plans]
    allv = np.concatenate(vals) if vals else np.zeros(1)
    allv = allv if allv.size else np.zeros(1)
    norm = matplotlib.colors.Normalize(vmin=min(float(allv.min()), 0.0), vmax=max(float(allv.max()), 1e-9))
    mappable = None
    span = []
    for i, (e, v) in enumerate(zip(plans, vals, strict=True)):
        _markers(ax, e, ms=8)
        if not e.found or len(e.primitives) == 0:
            continue
        s = np.linspace(0.0, lat.length, samples)
        arcs = lat.sample(e.poses[:-1], e.primitives, s)[..., :2]  # (k, samples, 2)
        segs = np.concatenate([arcs[:, :-1, None, :], arcs[:, 1:, None, :]], axis=2).reshape(-1, 2, 2)
        span.append(arcs.reshape(-1, 2))
        colour = MODEL_COLOURS[i % len(MODEL_COLOURS)]  # one colour per plan, in order
        ax.add_collection(LineCollection(segs, colors=colour, linewidths=6.0, alpha=0.8))
        lc = LineCollection(segs, cmap="plasma", norm=norm, linewidths=2.5)
        lc.set_array(np.repeat(v, samples - 1))
        ax.add_collection(lc)
        mappable = lc
        label = f"{e.model}: predicted {e.predicted_energy:.1f} J"
        label += f", real {e.real_energy:.1f} J" if e.verification is not None else ""
        ax.plot([], [], c=colour, lw=5, label=label)
    if span:
        _zoom(ax, span, extent)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="best", fontsize=8)
    if mappable is not None:
        fig.colorbar(mappable, ax=ax, shrink=0.8, label="net energy per edge [J] (real where verified)")
    if title:
        ax.set_title(title, fontsize=10)
    return fig


def _markers(ax: Any, plan: PlanResult, ms: float) -> None:
    """Start ○ and goal × of a plan (where known)."""
    if _finite(plan.start) and len(plan.start):
        ax.plot(plan.start[0], plan.start[1], "o", mfc="none", mec="k", ms=ms)
    if _finite(plan.goal) and len(plan.goal):
        ax.plot(plan.goal[0], plan.goal[1], "x", c="k", ms=ms, mew=2)


def plot_terrain(hm: HeightMap, path: str | Path, title: str = "") -> Path:
    """Hillshade of ``hm`` (contrast-stretched) with its slope [deg] overlaid and a colour bar; writes a PNG."""
    plt = _pyplot()
    nodata = np.isnan(hm.z)
    shade = hillshade(hm, TERRAIN_SHOW_AZIMUTH, 45.0, stretch=True)
    slope = np.degrees(hm.slope())
    extent = _extent(hm)
    fig, ax = plt.subplots(figsize=(6.4, 5.4), dpi=110)
    # origin="lower": row 0 (smallest y) at the bottom, matching the map's rows = +y convention.
    ax.imshow(shade, cmap="gray", origin="lower", extent=extent, vmin=0, vmax=1)
    im = ax.imshow(np.where(nodata, np.nan, slope), cmap="turbo", origin="lower", extent=extent, alpha=0.45,
                   vmin=0, vmax=max(30.0, float(np.nanpercentile(slope, 99))))
    fig.colorbar(im, ax=ax, label="slope [°]", shrink=0.85)
    ax.ticklabel_format(useOffset=False, style="plain")  # UTM coordinates in full
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return savefig(fig, path)


# --------------------------------------------------------------------------------------------------- 3D (HTML)


def plotly_figure(hm: HeightMap, plans: Sequence[PlanResult], *, lattice: Lattice | None = None,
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
    colours = model_colours([e.model for e in plans])
    shown: set[str] = set()
    for e in plans:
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


# --------------------------------------------------------------------------------------------------- missions


def plot_mission(hm: HeightMap, mission: Any, path: str | Path, *, title: str = "",
                 lattice: Lattice | None = None) -> Path:
    """A receding-horizon mission (`joulepath.planning.mission.Mission`) as a PNG written to ``path``.

    Left: the hillshade zoomed on the route (2 m margin), every plan's arcs (the first one solid, re-plans thinner;
    the edges not driven dashed), the pivot's achieved pose at each edge end (● with its heading, ✕ where a drive
    faulted; the simulator reports no denser trace), start ○ and goal × with its tolerance circle. Right:
    cumulative predicted and measured net energy [J] along the route against arc length driven [m].
    """
    plt = _pyplot()
    lat = lattice or Lattice()
    fig, (ax, ax_e) = plt.subplots(1, 2, figsize=(12.5, 5.6), constrained_layout=True,
                                   gridspec_kw={"width_ratios": [1.15, 1.0]})
    extent = _extent(hm)
    ax.imshow(hillshade(hm), origin="lower", extent=extent, cmap="gray", vmin=0, vmax=1)
    s = np.linspace(0.0, lat.length, SAMPLES_PER_EDGE)
    span = [np.asarray(mission.driven_path)[:, :2]]
    driven_per_plan = [sum(e.plan == i for e in mission.edges) for i in range(len(mission.plans))]
    for i, plan in enumerate(mission.plans):
        if not plan.found or len(plan.primitives) == 0:
            continue
        arcs = lat.sample(plan.poses[:-1], plan.primitives, s)[..., :2]  # (k, samples, 2)
        span.append(arcs.reshape(-1, 2))
        colour = MODEL_COLOURS[i % len(MODEL_COLOURS)]
        n = driven_per_plan[i]
        lw = 2.6 if i == 0 else 1.6
        for j, arc in enumerate(arcs):
            ax.plot(arc[:, 0], arc[:, 1], c=colour, lw=lw, ls="-" if j < n else "--", alpha=0.9 if j < n else 0.55,
                    label=(f"plan {i} ({len(plan.primitives)} edges, {n} driven)" if j == 0 else None))
    route = np.asarray(mission.driven_path)
    ok = np.array([e.status == "ok" for e in mission.edges], dtype=bool)
    ends = route[1:][ok]
    ax.plot(ends[:, 0], ends[:, 1], "o", c="k", ms=4, label="driven: pivot pose at each edge end")
    ax.quiver(ends[:, 0], ends[:, 1], np.cos(ends[:, 2]), np.sin(ends[:, 2]), angles="xy", scale_units="xy",
              scale=2.5, width=0.004, color="k")
    if (~ok).any():
        ax.plot(route[1:][~ok, 0], route[1:][~ok, 1], "X", c="#d62728", ms=10, label=f"fault: {mission.fault}")
    ax.plot(mission.start[0], mission.start[1], "o", mfc="none", mec="k", ms=9)
    ax.plot(mission.goal[0], mission.goal[1], "x", c="k", ms=9, mew=2)
    ax.add_patch(plt.Circle(tuple(mission.goal), mission.tolerance, fill=False, ls=":", color="k"))
    _zoom(ax, span, extent)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="best", fontsize=7)
    ax.set_title("planned vs driven", fontsize=10)
    dist = lat.length * np.arange(len(mission.edges) + 1)
    pred = np.concatenate([[0.0], np.cumsum([e.predicted_energy for e in mission.edges])])
    meas = np.concatenate([[0.0], np.cumsum([e.measured_energy for e in mission.edges])])
    ax_e.plot(dist, pred, "-o", ms=3, c="#4c72b0", label=f"predicted ({mission.model})")
    ax_e.plot(dist, meas, "-o", ms=3, c="#dd8452", label="measured (closed-loop drive, wheels + steering)")
    if (~ok).any():
        ax_e.plot(dist[1:][~ok], meas[1:][~ok], "X", c="#d62728", ms=10, label="faulted edge (energy to the fault)")
    for i in range(1, len(mission.plans)):
        at = sum(driven_per_plan[:i])
        ax_e.axvline(lat.length * at, c="0.6", lw=0.8, ls=":")
    ax_e.axhline(0.0, c="k", lw=0.6)
    ax_e.set_xlabel("arc length driven [m] (dotted: re-plans)")
    ax_e.set_ylabel("cumulative net energy [J]")
    ax_e.legend(loc="best", fontsize=8)
    ax_e.set_title("energy along the route", fontsize=10)
    if title:
        fig.suptitle(title, fontsize=11)
    return savefig(fig, path, dpi=110)


def _zoom(ax: Any, span: list[np.ndarray], extent: Sequence[float], margin: float = 2.0) -> None:
    """Limit ``ax`` to the points of ``span`` ((n_i, 2) arrays [m]) plus ``margin`` [m], within the map ``extent``
    (x0, x1, y0, y1)."""
    pts = np.concatenate(span)
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    ax.set_xlim(max(lo[0], extent[0]), min(hi[0], extent[1]))
    ax.set_ylim(max(lo[1], extent[2]), min(hi[1], extent[3]))


def add_driven_paths(fig: Any, hm: HeightMap, plans: Sequence[PlanResult], driven: Sequence[np.ndarray | None], *,
                     lift: float = LIFT) -> Any:
    """Add to the 3D figure of `plotly_figure` each plan's *driven* path: the pivot poses (k+1, 3) of its
    closed-loop drive (start, then every edge end crossed; NaN rows, edges not reached, are dropped), a dashed
    line in the model's colour ``lift`` [m] above the surface, legend entry "<model> driven". Returns ``fig``."""
    import plotly.graph_objects as go

    colours = model_colours([e.model for e in plans])
    shown: set[str] = set()
    for e, path in zip(plans, driven, strict=True):
        if path is None or not len(path):
            continue
        xy = path[np.all(np.isfinite(path[:, :2]), axis=1), :2]
        if len(xy) < 2:
            continue
        z = hm.height(xy[:, 0], xy[:, 1]) + lift
        fig.add_trace(go.Scatter3d(
            x=np.round(xy[:, 0], 4).tolist(), y=np.round(xy[:, 1], 4).tolist(),
            z=np.where(np.isfinite(z), np.round(z, 4), None).tolist(), mode="lines",
            line={"color": colours[e.model], "width": 4, "dash": "dash"}, name=f"{e.model} driven",
            legendgroup=f"{e.model} driven", showlegend=e.model not in shown, hoverinfo="name"))
        shown.add(e.model)
    return fig


def route_series(plan: PlanResult, driven_per_edge: np.ndarray | None,
                 lattice: Lattice | None = None) -> dict[str, np.ndarray]:
    """Cumulative energies along a plan's route, each (k+1,) from 0 at the start: ``s`` distance along the route
    [m] (k arcs of the lattice length), ``predicted`` (the model's net edge energies), ``driven`` (the closed-loop
    drive's per-edge net energies; per-edge real where ``driven_per_edge`` is None and the plan was verified,
    else NaN) [J], and ``what`` (0-d str array: "driven", "per-edge" or "none")."""
    lat = lattice or Lattice()
    k = len(plan.primitives)
    s = np.arange(k + 1) * lat.length
    pred = np.concatenate([[0.0], np.cumsum(plan.energy_net)])
    if driven_per_edge is not None and len(driven_per_edge) == k:
        drv, what = np.concatenate([[0.0], np.cumsum(driven_per_edge)]), "driven"
    elif plan.verification is not None and plan.verification.energy_net.shape == (k,):
        drv, what = np.concatenate([[0.0], np.cumsum(plan.verification.energy_net)]), "per-edge"
    else:
        drv, what = np.full(k + 1, np.nan), "none"
    return {"s": s, "predicted": pred, "driven": drv, "what": np.array(what)}


def plot_problem_energy(plans: Sequence[PlanResult], driven: Sequence[float], path: str | Path) -> Path:
    """Bars of each plan's energy [J], grouped by problem (one group per problem, one bar pair per model: the
    predicted and the measured energy, driven where the plan was driven to completion, else per-edge real), so
    every comparison in the figure is between models on the same problem. Writes a PNG to ``path``."""
    plt = _pyplot()
    found = [(e, d) for e, d in zip(plans, driven, strict=True) if e.found]
    problems = list(dict.fromkeys(e.problem or "–" for e, _ in found)) or ["(no plans)"]
    models = list(dict.fromkeys(e.model for e, _ in found))
    colours = model_colours(models)
    fig, ax = plt.subplots(figsize=(max(4.5, 1.2 * len(problems) * max(len(models), 1) + 2), 3.8),
                           constrained_layout=True)
    w = 0.8 / max(len(models), 1)
    for j, m in enumerate(models):
        for i, pid in enumerate(problems):
            hit = [(e, d) for e, d in found if e.model == m and (e.problem or "–") == pid]
            if not hit:
                continue
            e, d = hit[0]
            meas = d if math.isfinite(d) else e.real_energy
            x = i - 0.4 + w * (j + 0.5)
            ax.bar(x - w / 4, e.predicted_energy, w / 2, color=colours[m], alpha=0.45, hatch="//",
                   edgecolor=colours[m], label=f"{m} predicted" if i == 0 else None)
            if math.isfinite(meas):
                ax.bar(x + w / 4, meas, w / 2, color=colours[m],
                       label=(f"{m} {'driven' if math.isfinite(d) else 'per-edge real'}") if i == 0 else None)
                ax.text(x + w / 4, meas, f"{meas:.0f}", ha="center", va="bottom", fontsize=7)
    ax.set_xticks(np.arange(len(problems)), problems)
    ax.set_ylabel("net energy [J]")
    ax.axhline(0, color="k", lw=0.6)
    ax.legend(fontsize=7, ncol=max(len(models), 1))
    ax.set_title("Energy per problem and model (same problems side by side)")
    return savefig(fig, path, dpi=110)


def _interval(plan: PlanResult) -> np.ndarray | None:
    """(2, k+1) lower and upper predicted cumulative energy [J] along the route (``budget["route_interval_j"]``,
    set with the path-energy distribution of `joulepath.planning.budget`), or None."""
    iv = plan.budget.get("route_interval_j") if isinstance(plan.budget, Mapping) else None
    if iv is None:
        return None
    a = np.asarray(iv, dtype=float)
    return a if a.shape == (2, len(plan.primitives) + 1) else None


def plot_route_energy(plans: Sequence[PlanResult], driven: Sequence[np.ndarray | None], path: str | Path, *,
                      budget_j: float | None = None, lattice: Lattice | None = None) -> Path:
    """One column per problem: top, cumulative predicted (dashed, with its interval shaded where the plan has one)
    and driven (solid) net energy [J] against the distance along the route [m], per model; bottom (when
    ``budget_j`` is given), the battery state: budget minus the driven energy so far [J]. Writes a PNG."""
    plt = _pyplot()
    problems = list(dict.fromkeys(e.problem or "–" for e in plans)) or ["–"]
    colours = model_colours([e.model for e in plans])
    rows = 2 if budget_j is not None else 1
    fig, axes = plt.subplots(rows, len(problems), figsize=(4.8 * len(problems) + 0.6, 3.2 * rows + 0.4),
                             squeeze=False, constrained_layout=True)
    for c, pid in enumerate(problems):
        ax = axes[0, c]
        for e, d in zip(plans, driven, strict=True):
            if (e.problem or "–") != pid:
                continue
            r = route_series(e, d, lattice)
            ax.plot(r["s"], r["predicted"], "--", color=colours[e.model], label=f"{e.model} predicted")
            iv = _interval(e)
            if iv is not None:
                p = e.budget.get("confidence", math.nan)
                ax.fill_between(r["s"], iv[0], iv[1], color=colours[e.model], alpha=0.15, lw=0,
                                label=f"{e.model} predicted {100 * (2 * p - 1):.0f} % interval")
            ax.plot(r["s"], r["driven"], "-", color=colours[e.model], label=f"{e.model} {r['what']}")
            if rows == 2:
                axes[1, c].plot(r["s"], budget_j - r["driven"], "-", color=colours[e.model], label=e.model)
        ax.set_title(f"{pid}: cumulative energy along the route", fontsize=9)
        ax.set_xlabel("distance along the route [m]")
        ax.set_ylabel("net energy [J]")
        ax.legend(fontsize=7)
        if rows == 2:
            b = axes[1, c]
            b.axhline(0, color="k", lw=0.8)
            b.axhline(budget_j, color="0.5", lw=0.6, ls=":")
            b.set_title(f"{pid}: battery left of {budget_j:.0f} J", fontsize=9)
            b.set_xlabel("distance along the route [m]")
            b.set_ylabel("remaining [J]")
            b.legend(fontsize=7)
    return savefig(fig, path, dpi=110)


def plotly_route_figure(plans: Sequence[PlanResult], driven: Sequence[np.ndarray | None], *,
                        budget_j: float | None = None, lattice: Lattice | None = None, title: str = "") -> Any:
    """The report's 2D chart of one route: cumulative predicted (dotted; its interval shaded where the plan has one,
    `_interval`) and driven (solid) energy [J] per model against the distance along the route [m], and below it
    (when ``budget_j`` is given) the battery state."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    rows = 2 if budget_j is not None else 1
    fig = make_subplots(rows=rows, cols=1, shared_xaxes=True, vertical_spacing=0.08,
                        subplot_titles=["cumulative net energy [J]"]
                        + (["battery left [J]"] if rows == 2 else []))
    colours = model_colours([e.model for e in plans])
    for e, d in zip(plans, driven, strict=True):
        r = route_series(e, d, lattice)
        s = np.round(r["s"], 4).tolist()
        fig.add_trace(go.Scatter(x=s, y=np.round(r["predicted"], 3).tolist(), mode="lines",
                                 line={"color": colours[e.model], "dash": "dot"}, name=f"{e.model} predicted"),
                      row=1, col=1)
        iv = _interval(e)
        if iv is not None:
            p = e.budget.get("confidence", math.nan)
            fig.add_trace(go.Scatter(x=s + s[::-1], y=np.round(np.concatenate([iv[1], iv[0][::-1]]), 3).tolist(),
                                     fill="toself", mode="lines", line={"width": 0}, fillcolor=colours[e.model],
                                     opacity=0.15, name=f"{e.model} predicted {100 * (2 * p - 1):.0f} % interval",
                                     hoverinfo="name"), row=1, col=1)
        fin = np.isfinite(r["driven"])
        if fin.any():
            fig.add_trace(go.Scatter(x=s, y=np.where(fin, np.round(r["driven"], 3), None).tolist(), mode="lines",
                                     line={"color": colours[e.model]}, name=f"{e.model} {r['what']}"),
                          row=1, col=1)
            if rows == 2:
                fig.add_trace(go.Scatter(x=s, y=np.where(fin, np.round(budget_j - r["driven"], 3), None).tolist(),
                                         mode="lines", line={"color": colours[e.model]}, showlegend=False,
                                         name=f"{e.model} battery"), row=2, col=1)
    fig.update_xaxes(title_text="distance along the route [m]", row=rows, col=1)
    fig.update_layout(height=300 * rows + 80, margin={"l": 60, "r": 10, "t": 50, "b": 40}, title=title)
    return fig


def plot_reliability(curves: Mapping[str, tuple[np.ndarray, np.ndarray]], path: str | Path, *, title: str = "",
                     extra: Mapping[str, str] | None = None) -> Path:
    """A reliability diagram: observed against nominal coverage of central intervals, one line per model.

    Parameters
    ----------
    curves : mapping of label → (nominal (k,), observed (k,)) float in [0, 1]
        From `joulepath.evaluation.metrics.reliability`; the diagonal is perfect calibration (above it: too wide
        intervals, below: overconfident).
    path : path
        PNG to write (atomically, `savefig`).
    extra : mapping of label → str, optional
        Text appended to each model's legend entry (its 90 % coverage and NLL, say).
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(4.6, 4.4))
    ax.plot([0, 1], [0, 1], color="k", lw=0.8, ls="--", label="calibrated")
    colours = model_colours(list(curves))
    for label, (nominal, observed) in curves.items():
        note = f" ({extra[label]})" if extra and label in extra else ""
        ax.plot(nominal, observed, marker="o", ms=3, lw=1.2, color=colours[label], label=f"{label}{note}")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("nominal coverage of the central interval")
    ax.set_ylabel("observed coverage (net energy)")
    ax.set_title(title or "reliability", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return savefig(fig, path, dpi=110)
