"""The report of a receding-horizon mission (``joulepath drive``): a PNG (`figures.plot_mission`: path planned vs
driven over the hillshade, predicted vs measured energy along the route) and a self-contained HTML page (the PNG
inlined, the summary and one row per edge), both written atomically beside mission.json."""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path

from joulepath.evaluation.figures import plot_mission
from joulepath.fileio import write_text
from joulepath.planning.mission import Mission
from joulepath.terrain.heightmap import HeightMap

_CSS = ("body{font-family:system-ui,sans-serif;margin:2em;max-width:75em}table{border-collapse:collapse}"
        "td,th{border:1px solid #bbb;padding:2px 8px;text-align:right}th{background:#eee}td.l,th.l{text-align:left}"
        ".bad{color:#b00}img{max-width:100%}p.note{color:#444;font-size:0.9em}")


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
    if faulted:
        rows.append(("energy up to the fault [J]", f"{sum(e.measured_energy for e in faulted):.1f} (not in totals)"))
    return rows


def write_mission_report(mission: Mission, hm: HeightMap, out: str | Path, *, title: str = "") -> dict[str, Path]:
    """Write ``<out stem>.png`` and ``<out stem>.html`` beside ``out`` (the mission.json path); returns
    ``{"png", "html"}`` → paths."""
    out = Path(out)
    png, page = out.with_suffix(".png"), out.with_suffix(".html")
    title = title or f"joulepath mission ({mission.model})"
    plot_mission(hm, mission, png, title=title)  # atomic (figures.savefig)
    data = base64.b64encode(png.read_bytes()).decode("ascii")
    esc = html.escape
    summary = "".join(f'<tr><th class="l">{esc(k)}</th><td class="l">{esc(v)}</td></tr>'
                      for k, v in mission_summary(mission))
    head = ("<tr><th>#</th><th>plan</th><th>primitive</th><th>start x, y, yaw</th><th>predicted [J]</th>"
            "<th>measured [J]</th><th class=\"l\">status</th></tr>")
    rows = "".join(
        f"<tr><td>{i}</td><td>{e.plan}</td><td>{e.primitive}</td>"
        f"<td>{e.pose[0]:.2f}, {e.pose[1]:.2f}, {e.pose[2]:+.2f}</td><td>{e.predicted_energy:.2f}</td>"
        f"<td>{e.measured_energy:.2f}</td><td class=\"l{'' if e.status == 'ok' else ' bad'}\">{esc(e.status)}</td></tr>"
        for i, e in enumerate(mission.edges))
    text = (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        f"<title>{esc(title)}</title><style>{_CSS}</style></head><body><h1>{esc(title)}</h1>"
        f"<table>{summary}</table>"
        '<p class="note">predicted: the model\'s net energy of each edge when it was planned; measured: the '
        "closed-loop drive's net energy for it, wheels and steering motor. Totals add up the completed edges; a "
        "faulted edge is listed with its energy up to the fault. Each re-plan restarts the drive from rest at the "
        "pose reached (its run-in is not metered).</p>"
        f'<img alt="mission" src="data:image/png;base64,{data}">'
        f"<h2>Edges</h2><table>{head}{rows}</table></body></html>\n"
    )
    write_text(page, text)
    return {"png": png, "html": page}
