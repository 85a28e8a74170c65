"""The report of a receding-horizon mission (``joulepath drive``): two PNGs and a self-contained HTML page (both
PNGs inlined, the summary and one row per edge), all written atomically beside mission.json.

* ``<stem>.png`` (`figures.plot_mission`): path planned vs driven over the hillshade, cumulative predicted vs
  measured energy along the route.
* ``<stem>.energy.png`` (`plot_mission_energy`): each edge's predicted energy with its interval against the measured
  one, the cumulative predicted energy with its interval (`Mission.energy_band`: the edges' AR(1)-correlated
  errors, the drive overhead, the hotel load) against the measured, and the battery state (Wh left against
  distance driven) when the mission had a starting charge.

Intervals are central `INTERVAL` (90 %) intervals of the Gaussian the planner budgets with (docs/battery.md).
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import norm

from joulepath.evaluation.figures import plot_mission, savefig
from joulepath.fileio import write_text
from joulepath.planning.budget import WH, DriveOverhead
from joulepath.planning.mission import Mission
from joulepath.terrain.heightmap import HeightMap

INTERVAL = 0.9
"""Probability of the central predicted intervals in the report."""

_CSS = ("body{font-family:system-ui,sans-serif;margin:2em;max-width:75em}table{border-collapse:collapse}"
        "td,th{border:1px solid #bbb;padding:2px 8px;text-align:right}th{background:#eee}td.l,th.l{text-align:left}"
        ".bad{color:#b00}img{max-width:100%}p.note{color:#444;font-size:0.9em}")


def edge_intervals(mission: Mission, overhead: DriveOverhead | None = None, level: float = INTERVAL
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each edge's predicted net energy in the drive [J]: mean (m,), and the central ``level`` interval's low and
    high ends (m,): N(predicted_mean + overhead mean, predicted_std² + τ²) (all NaN without a distribution);
    ``overhead`` None: the mission's (none for an adapted mission, whose posterior learned it)."""
    overhead = mission.overhead if overhead is None else overhead
    m = len(mission.edges)
    if not mission.has_distribution:
        nan = np.full(m, math.nan)
        return nan, nan, nan
    # the per-edge overhead means are the increments of the cumulative band's mean, less the hotel load
    band, _ = mission.energy_band(overhead)
    inc = np.diff(np.concatenate([[0.0], band])) - mission.hotel_w * mission.edge_time_s
    sd = np.sqrt(np.array([e.predicted_std for e in mission.edges]) ** 2 + overhead.std_j**2)
    z = float(norm.ppf(0.5 + 0.5 * level))
    return inc, inc - z * sd, inc + z * sd


def plot_mission_energy(mission: Mission, path: str | Path, *, title: str = "",
                        overhead: DriveOverhead | None = None, level: float = INTERVAL) -> Path:
    """Predicted (with intervals) against measured energy along the route, and the battery state; a PNG at ``path``.

    Panels: per edge (predicted ``predicted_energy`` ●, its central ``level`` interval in the drive, measured ◆);
    cumulative net energy + hotel load [J] (predicted mean and band, measured); with ``mission.battery_j``, the
    charge left [Wh] (measured, predicted mean, and the band's pessimistic end) against arc length driven [m].
    """
    plt = _pyplot()
    battery = mission.battery_j is not None
    ncol = 3 if battery else 2
    fig, axes = plt.subplots(1, ncol, figsize=(5.2 * ncol, 4.4), constrained_layout=True)
    m = len(mission.edges)
    ok = np.array([e.status == "ok" for e in mission.edges], dtype=bool)
    idx = np.arange(1, m + 1)
    pred = np.array([e.predicted_energy for e in mission.edges])
    meas = np.array([e.measured_energy for e in mission.edges])
    mid, lo, hi = edge_intervals(mission, overhead, level)
    pct = f"{100 * level:g} %"
    ax = axes[0]
    if mission.has_distribution:
        ax.errorbar(idx, mid, yerr=[mid - lo, hi - mid], fmt="none", ecolor="#4c72b0", alpha=0.6, capsize=3,
                    label=f"predicted {pct} interval in the drive")
    ax.plot(idx, pred, "o", c="#4c72b0", ms=4, label=f"predicted ({mission.model}, before driving)")
    ax.plot(idx[ok], meas[ok], "D", c="#dd8452", ms=4, label="measured")
    if (~ok).any():
        ax.plot(idx[~ok], meas[~ok], "X", c="#d62728", ms=9, label="faulted edge")
    ax.axhline(0.0, c="k", lw=0.6)
    ax.set_xlabel("edge")
    ax.set_ylabel("net energy [J]")
    ax.set_title("per edge", fontsize=10)
    ax.legend(fontsize=7, loc="best")
    dist = _edge_length(mission) * np.arange(m + 1)
    hotel = mission.hotel_w * mission.edge_time_s
    cum_meas = np.concatenate([[0.0], np.cumsum(meas + hotel)])
    band, std = mission.energy_band(overhead)
    z = float(norm.ppf(0.5 + 0.5 * level))
    ax = axes[1]
    if mission.has_distribution:
        mean = np.concatenate([[0.0], band])
        s = np.concatenate([[0.0], std])
        ax.fill_between(dist, mean - z * s, mean + z * s, color="#4c72b0", alpha=0.2, label=f"predicted {pct}")
        ov = mission.overhead if overhead is None else overhead
        ax.plot(dist, mean, "-", c="#4c72b0",
                label="predicted mean" + (" + drive overhead" if ov.offset_j or ov.std_j else " (posterior)"))
    ax.plot(dist, np.concatenate([[0.0], np.cumsum(pred + hotel)]), ":", c="#4c72b0", label="predicted (plans)")
    ax.plot(dist, cum_meas, "-o", ms=3, c="#dd8452", label="measured")
    ax.set_xlabel("arc length driven [m]")
    ax.set_ylabel("cumulative energy [J]" + (f" (hotel {mission.hotel_w:g} W incl.)" if hotel else ""))
    ax.set_title("energy along the route", fontsize=10)
    ax.legend(fontsize=7, loc="best")
    if battery:
        ax = axes[2]
        start = float(mission.battery_j) / WH  # type: ignore[arg-type]
        ax.plot(dist, mission.battery_wh(), "-o", ms=3, c="#dd8452", label="measured")
        if mission.has_distribution:
            mean = np.concatenate([[0.0], band])
            s = np.concatenate([[0.0], std])
            ax.plot(dist, start - mean / WH, "-", c="#4c72b0", label="predicted mean")
            ax.fill_between(dist, start - (mean + z * s) / WH, start - (mean - z * s) / WH, color="#4c72b0",
                            alpha=0.2, label=f"predicted {pct}")
        ax.axhline(0.0, c="#d62728", lw=0.8)
        ax.set_xlabel("arc length driven [m]")
        ax.set_ylabel("charge left [Wh]")
        ax.set_title(f"battery (start {start:.4g} Wh)", fontsize=10)
        ax.legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title, fontsize=11)
    return savefig(fig, path, dpi=110)


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _edge_length(mission: Mission) -> float:
    """Arc length of one edge [m] (the default lattice's)."""
    from joulepath.lattice import Lattice

    return float(Lattice().length)


def mission_summary(mission: Mission) -> list[tuple[str, str]]:
    """(label, value) rows of the mission's summary (the CLI's table and the HTML's)."""
    pred, meas = mission.total_predicted_energy, mission.total_measured_energy
    err = (pred - meas) / abs(meas) if meas else math.nan
    faulted = [e for e in mission.edges if e.status != "ok"]
    rows = [
        ("reached", "yes" if mission.reached else "no"),
        ("reason", mission.reason + (f" ({mission.fault})" if mission.fault else "")
         + (f": {mission.message}" if mission.message else "")),
        ("edges driven", f"{len(mission.completed)} completed" + (f", {len(faulted)} faulted" if faulted else "")),
        ("re-plans", str(mission.replans)),
        ("predicted [J]", f"{pred:.1f}"),
        ("measured [J]", f"{meas:.1f}"),
        ("predicted − measured", "—" if not math.isfinite(err) else f"{pred - meas:+.1f} J ({100 * err:+.1f} %)"),
        ("goal miss [m]", f"{mission.goal_miss_m:.3f} (tolerance {mission.tolerance:g})"),
    ]
    if mission.has_distribution and not faulted:
        band, std = mission.energy_band()
        z = float(norm.ppf(0.5 + 0.5 * INTERVAL))
        hotel = mission.hotel_w * mission.edge_time_s * len(mission.edges)
        rows.append((f"predicted in the drive, {100 * INTERVAL:g} % [J]",
                     f"{band[-1]:.1f} ({band[-1] - z * std[-1]:.1f} – {band[-1] + z * std[-1]:.1f}; "
                     f"measured {meas + hotel:.1f}" + (", hotel incl." if hotel else "") + ")"))
    if mission.battery_j is not None:
        left = mission.battery_wh()
        rows.append(("battery [Wh]", f"{left[0]:.4g} → {left[-1]:.4g} left"
                     + (f" (hotel {mission.hotel_w:g} W)" if mission.hotel_w else "")))
    if faulted:
        rows.append(("energy up to the fault [J]", f"{sum(e.measured_energy for e in faulted):.1f} (not in totals)"))
    return rows


def write_mission_report(mission: Mission, hm: HeightMap, out: str | Path, *, title: str = "") -> dict[str, Path]:
    """Write ``<out stem>.png``, ``<out stem>.energy.png`` and ``<out stem>.html`` beside ``out`` (the mission.json
    path); returns ``{"png", "energy_png", "html"}`` → paths."""
    out = Path(out)
    png, energy_png, page = out.with_suffix(".png"), out.with_suffix(".energy.png"), out.with_suffix(".html")
    title = title or f"joulepath mission ({mission.model})"
    plot_mission(hm, mission, png, title=title)  # atomic (figures.savefig)
    plot_mission_energy(mission, energy_png, title=title)
    imgs = "".join(f'<img alt="{alt}" src="data:image/png;base64,{base64.b64encode(p.read_bytes()).decode("ascii")}">'
                   for alt, p in (("mission", png), ("energy and battery", energy_png)))
    esc = html.escape
    summary = "".join(f'<tr><th class="l">{esc(k)}</th><td class="l">{esc(v)}</td></tr>'
                      for k, v in mission_summary(mission))
    pct = f"{100 * INTERVAL:g} %"
    head = ("<tr><th>#</th><th>plan</th><th>primitive</th><th>start x, y, yaw</th><th>predicted [J]</th>"
            f"<th>σ [J]</th><th>{pct} in the drive [J]</th><th>measured [J]</th>"
            + ("<th>battery left [Wh]</th>" if mission.battery_j is not None else "")
            + "<th class=\"l\">status</th></tr>")
    _, lo, hi = edge_intervals(mission)
    left = mission.battery_wh()

    def fmt(v: float, spec: str = ".2f") -> str:
        return format(v, spec) if math.isfinite(v) else "—"

    rows = "".join(
        f"<tr><td>{i}</td><td>{e.plan}</td><td>{e.primitive}</td>"
        f"<td>{e.pose[0]:.2f}, {e.pose[1]:.2f}, {e.pose[2]:+.2f}</td><td>{e.predicted_energy:.2f}</td>"
        f"<td>{fmt(e.predicted_std)}</td>"
        f"<td>{fmt(lo[i], '.1f')} – {fmt(hi[i], '.1f')}</td>"
        f"<td>{e.measured_energy:.2f}</td>"
        + (f"<td>{left[i + 1]:.4g}</td>" if left.size else "")
        + f"<td class=\"l{'' if e.status == 'ok' else ' bad'}\">{esc(e.status)}</td></tr>"
        for i, e in enumerate(mission.edges))
    text = (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        f"<title>{esc(title)}</title><style>{_CSS}</style></head><body><h1>{esc(title)}</h1>"
        f"<table>{summary}</table>"
        '<p class="note">predicted: the model\'s net energy of each edge when it was planned; σ: its predictive '
        "standard deviation then (the residual spread, or the adaptive model's posterior); the interval is the "
        f"central {pct} of what the edge costs inside one drive (the prediction's mean plus the drive overhead of "
        "docs/battery.md); measured: the closed-loop drive's net energy for it, wheels and steering motor. Totals "
        "add up the completed edges; a faulted edge is listed with its energy up to the fault. Each re-plan "
        "restarts the drive from rest at the pose reached (its run-in is not metered). Battery: the starting "
        "charge less the measured energy and the hotel load.</p>"
        f"{imgs}<h2>Edges</h2><table>{head}{rows}</table></body></html>\n"
    )
    write_text(page, text)
    return {"png": png, "energy_png": energy_png, "html": page}
