"""The HTML report in a real browser: headless Chromium draws the 3D view and the energy chart without errors.

A copy of ``report.html`` gets a small probe script at the top of ``<head>`` that records ``console.error`` calls,
uncaught errors and rejected promises, and, once plotly has drawn (or after a timeout), writes what it found
(the ``.js-plotly-plot`` element, its canvases and whether they hold a WebGL context, plotly's "WebGL is not
supported" notice) into ``<pre id="probe">``. ``chromium --dump-dom`` returns the DOM after the page has run;
a second run saves a screenshot next to the report (``report.png``; kept under ``$JOULEPATH_SCREENSHOT_DIR``
when that is set). Software WebGL (SwiftShader) stands in for a GPU. Skipped only where ``/usr/bin/chromium``
is absent (CI installs Debian's ``chromium``).
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from joulepath.evaluation.report import battery_summary, write_report
from joulepath.lattice import Lattice
from joulepath.terrain import HeightMap, Terrain, sample_cloud

CHROMIUM = Path("/usr/bin/chromium")

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not CHROMIUM.exists(), reason="/usr/bin/chromium is absent (apt-get install chromium)"),
]

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--hide-scrollbars", "--mute-audio"]

PROBE = """<script>
(function () {
  var errors = [];
  var origError = console.error;
  console.error = function () {
    errors.push(Array.prototype.map.call(arguments, String).join(" "));
    return origError.apply(console, arguments);
  };
  window.addEventListener("error", function (e) { errors.push("uncaught: " + (e.message || e)); });
  window.addEventListener("unhandledrejection", function (e) { errors.push("rejection: " + e.reason); });
  var t0 = Date.now();
  function report() {
    var plot = document.querySelector(".js-plotly-plot");
    var canvases = plot ? plot.querySelectorAll("canvas") : [];
    var gl = 0;
    canvases.forEach(function (c) {
      var ctx = null;
      try { ctx = c.getContext("webgl") || c.getContext("experimental-webgl") || c.getContext("webgl2"); }
      catch (e) { ctx = null; }
      if (ctx) { gl += 1; }
    });
    var route = document.getElementById("route-energy");
    var drawn = plot && plot._fullData && plot._fullData.length && route && route._fullData &&
      route.querySelectorAll("path.js-line").length;
    if (!drawn && Date.now() - t0 < 20000) { setTimeout(report, 200); return; }
    var out = document.createElement("pre");
    out.id = "probe";
    out.textContent = JSON.stringify({
      errors: errors,
      plot: !!plot,
      traces: plot && plot._fullData ? plot._fullData.map(function (d) { return d.type; }) : [],
      canvases: canvases.length,
      canvas_sizes: Array.prototype.map.call(canvases, function (c) { return [c.width, c.height]; }),
      webgl_canvases: gl,
      no_webgl_notice: document.body.innerText.indexOf("WebGL is not supported") >= 0,
      headline_rows: document.querySelectorAll("#headline tbody tr").length,
      route_traces: route && route._fullData ? route._fullData.map(function (d) { return d.name; }) : [],
      route_lines: route ? Array.prototype.filter.call(route.querySelectorAll("path.js-line"), function (p) {
        var d = p.getAttribute("d") || ""; return d.split("L").length > 2; }).length : 0
    });
    document.body.appendChild(out);
  }
  window.addEventListener("load", function () { setTimeout(report, 500); });
})();
</script>"""


def _chromium(args: list[str], user_dir: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    cmd = [str(CHROMIUM), *FLAGS, f"--user-data-dir={user_dir}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def _report(tmp_path: Path) -> Path:
    res = 0.0625
    n = 241
    x = np.arange(n) * res
    xx, yy = np.meshgrid(x, x)
    hm = HeightMap(0.4 * np.sin(xx / 2.5) * np.cos(yy / 3.0) + 0.03 * xx, res, (0.0, 0.0))
    terrain = Terrain(sample_cloud(hm, density=64.0, seed=0), hm, "browser-test")
    lat = Lattice()
    plans = []
    for model, prims in (("conv1d", [4, 4, 5, 5, 4]), ("ramp", [4, 3, 3, 4, 4]), ("sim", [5, 4, 4, 3])):
        poses = [np.array([2.0, 3.0, 0.3])]
        for p in prims:
            poses.append(lat.end_poses(poses[-1][None], np.array([p]))[0])
        edges = [{"energy_consumed": 10.0 + i, "energy_recovered": 0.5 * i, "real_energy_consumed": 11.0 + i,
                  "real_energy_recovered": 0.5 * i} for i in range(len(prims))]
        per_edge = [12.0 + 0.5 * i for i in range(len(prims))]
        driven = {"status": "ok", "energy": sum(per_edge), "energy_consumed": sum(per_edge) + 1.0,
                  "energy_recovered": 1.0, "per_edge": per_edge, "goal_miss_m": 0.1, "cross_track_rms_m": 0.02,
                  "cross_track_max_m": 0.04, "duration_s": 6.875 * len(prims)}
        plans.append({"model": model, "found": True, "poses": np.array(poses).tolist(), "primitives": prims,
                      "edges": edges, "nodes_expanded": 30, "node_time_s": 0.002, "total_time_s": 0.06,
                      "start": poses[0].tolist(), "goal": poses[-1][:2].tolist(), "problem": "P1",
                      "driven": driven, "driven_path": (np.array(poses) + [0.02, -0.02, 0.0]).tolist()})
    return write_report(tmp_path / "report", terrain, plans, title="browser test", battery=battery_summary(plans, 0.1),
                        missions=["P1"])["html"]


def test_report_draws_in_headless_chromium(tmp_path):
    page = _report(tmp_path)
    probed = page.with_name("probed.html")
    text = page.read_text(encoding="utf-8")
    probed.write_text(text.replace("<head>", "<head>" + PROBE, 1), encoding="utf-8")

    proc = _chromium(["--enable-logging=stderr", "--v=0", "--virtual-time-budget=30000", "--dump-dom",
                      probed.as_uri()], tmp_path / "profile1")
    assert proc.returncode == 0, proc.stderr[-2000:]
    m = re.search(r'<pre id="probe">(.*?)</pre>', proc.stdout, re.S)
    assert m, "the probe never reported: the page did not finish loading\n" + proc.stderr[-2000:]
    probe = json.loads(html.unescape(m.group(1)))
    uncaught = [ln for ln in proc.stderr.splitlines() if "CONSOLE" in ln and "Uncaught" in ln]
    assert probe["errors"] == [] and uncaught == [], (probe["errors"], uncaught)
    assert probe["plot"], "no .js-plotly-plot element"
    # the terrain, three planned paths, three driven paths
    assert probe["traces"] == ["surface"] + ["scatter3d"] * 6
    # the energy chart: predicted and driven cumulative energy and the battery state of each model, all drawn
    models = ("conv1d", "ramp", "sim")
    assert probe["route_traces"] == [n for m in models for n in (f"{m} predicted", f"{m} driven", f"{m} battery")]
    assert probe["route_lines"] == 9, probe
    assert probe["canvases"] >= 1 and probe["webgl_canvases"] >= 1, probe
    assert all(w > 100 and h > 100 for w, h in probe["canvas_sizes"][:1]), probe
    assert not probe["no_webgl_notice"]
    assert probe["headline_rows"] == 3
    # Nothing was fetched from the network (the page is self-contained).
    assert not re.search(r"(net::ERR_|Failed to load resource)", proc.stderr)

    shot_dir = Path(os.environ.get("JOULEPATH_SCREENSHOT_DIR", page.parent))
    shot_dir.mkdir(parents=True, exist_ok=True)
    shot = shot_dir / "report.png"
    proc = _chromium(["--window-size=1280,1100", "--virtual-time-budget=30000", f"--screenshot={shot}",
                      page.as_uri()], tmp_path / "profile2")
    assert proc.returncode == 0 and shot.is_file(), proc.stderr[-2000:]
    data = shot.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    # the screenshot is not blank: the plotly canvas draws a coloured surface (decode the PNG with matplotlib)
    import matplotlib.image as mpimg

    img = mpimg.imread(shot)
    assert img.shape[0] >= 1000 and img.shape[1] >= 1200
    rgb = img[..., :3]
    saturation = rgb.max(axis=2) - rgb.min(axis=2)
    assert float((saturation > 0.15).mean()) > 0.02, "the screenshot shows no coloured surface"
    if shot_dir != page.parent:
        shutil.copy(page, shot_dir / "report.html")
