"""``joulepath demo``: a 25–40 m mission → plans by conv1d and ramp → driven closed-loop in the simulator → report."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich import box
from rich.table import Table

from joulepath.cli import app, console
from joulepath.errors import JoulepathError

SHORT_HEADERS = {"predicted_energy": "pred J", "real_energy": "real J", "error": "err J", "error_pct": "err %",
                 "edge_mae": "edge MAE J", "planning_time_s": "plan s", "node_time_s": "node s",
                 "driven_ok": "drv ok", "driven_energy": "driven J", "driven_error": "pred−drv J"}
CONSOLE_COLUMNS = ("model", "found", "predicted_energy", "real_energy", "driven_ok", "driven_energy",
                   "driven_error", "planning_time_s")
"""The headline columns the console shows (the report has them all)."""


def headline_rich(headline: list[dict], title: str = "headline") -> Table:
    """The headline rows of `joulepath.evaluation.report.headline_table` as a Rich table (short headers, so it
    fits 80 columns)."""
    from joulepath.evaluation.report import HEADLINE_COLUMNS, format_cell

    cols = [c for c in HEADLINE_COLUMNS if c[0] in CONSOLE_COLUMNS]
    t = Table(title=title, box=box.SIMPLE_HEAD, padding=(0, 1), pad_edge=False,
              caption="net energy E_c − E_r over each model's problems; real = simulator per edge; driven = "
                      "closed-loop drive")
    for key, header, _ in cols:
        t.add_column(SHORT_HEADERS.get(key, header), justify="left" if key == "model" else "right",
                     no_wrap=key == "model", min_width=6 if key == "error" else None)
    for row in headline:
        t.add_row(*(format_cell(row, k, f) for k, _, f in cols))
    return t


@app.command()
def demo(
    out: Annotated[Path, typer.Option("--out", help="Report directory.")] = Path("joulepath-demo"),
    terrain: Annotated[Path | None, typer.Option(
        "--terrain", help="Real terrain file (TIF, LAZ, NPY, …): a 40 m window is resampled to 6.25 cm.")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the terrain, problems and roughness.")] = 0,
    models: Annotated[str, typer.Option(
        "--models", help="Comma-separated model names or files; add sim for DynSim on a short leg.")] =
        "conv1d,ramp",
    problems: Annotated[int, typer.Option(
        "--problems", help="Number of seeded 25–40 m missions (averaged, with the spread).")] = 1,
    sim_nodes: Annotated[int, typer.Option("--sim-nodes", help="Node budget of the simulator planner.")] = 40,
    sim_problems: Annotated[int, typer.Option(
        "--sim-problems", help="0: no DynSim leg even with sim in --models.")] = 1,
    distance: Annotated[float | None, typer.Option(
        "--distance", help="Start–goal distance of every mission [m] (default 30, 26, 34 m, cycled).")] = None,
    battery_wh: Annotated[float, typer.Option(
        "--battery-wh", help="Battery budget per mission [Wh] (default 0.5 Wh = 1800 J).")] = 0.5,
    confidence: Annotated[float, typer.Option(
        "--confidence", help="Confidence P of 'within budget at P' (path-energy distribution).")] = 0.95,
    max_nodes: Annotated[int, typer.Option("--max-nodes", help="Node budget of the other models.")] = 20_000,
    topic: Annotated[str | None, typer.Option(
        "--topic", help="PointCloud2 topic when --terrain is a ROS bag (default: its only one).")] = None,
) -> None:
    """Plan a 25–40 m mission with conv1d and ramp, drive each plan closed-loop in the simulator, write a report."""
    from joulepath.evaluation.demo import run_demo

    names = [m.strip() for m in models.split(",") if m.strip()]
    if not names:
        raise JoulepathError("--models is empty")
    if terrain is not None and not terrain.exists():
        raise JoulepathError(f"--terrain {terrain}: no such file")
    if terrain is not None:
        from joulepath.terrain.formats.rosbag import as_cloud_file

        terrain = as_cloud_file(terrain, topic, out / "terrain")  # a bag's cloud, as the report's terrain file
    elif topic is not None:
        raise JoulepathError("--topic needs --terrain (a ROS bag)")

    dist = {} if distance is None else {"distances": (float(distance),)}
    with console.status("[cyan]demo[/] starting…") as status:

        def progress(msg: str) -> None:
            console.print(f"[dim]·[/] {msg}", highlight=False)
            status.update(f"[cyan]demo[/] {msg[:70]}")

        res = run_demo(out, terrain=terrain, seed=seed, models=names, n_problems=problems, **dist,
                       sim_max_nodes=sim_nodes, sim_problems=sim_problems, battery_wh=battery_wh, confidence=confidence,
                       max_nodes=max_nodes, progress=progress)
    from joulepath.evaluation.report import headline_lines

    console.print(headline_rich(res.headline, title="joulepath demo: energy per model (the same missions)"))
    for line in headline_lines(res.summary, res.battery):
        console.print(line, highlight=False)
    faults = sum(e.verification.faults for e in res.plans if e.verification is not None)
    if faults:
        console.print(f"[yellow]note:[/] {faults} planned edges faulted in the simulator check (see report.md)")
    t = res.timings
    console.print(f"time: {t['total_s']:.1f} s (planning {t['planning_s']:.1f} s, per-edge check "
                  f"{t['verification_s']:.1f} s, closed-loop drives {t['driving_s']:.1f} s)")
    pngs = ", ".join(res.files[k].name for k in ("paths_png", "energy_png", "route_png") if k in res.files)
    console.print(f"report: [bold]{res.files['html']}[/] (also {res.files['markdown'].name}, {pngs})")
