"""Commands of the planning stage: ``plan`` (one start–goal query, any number of models) and
``benchmark-planner`` (the paper's Table II over seeded random problems, resumable)."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from joulepath.cli import app, console
from joulepath.errors import PlanningError

HEURISTICS = ("bound", "costgrid", "paper", "beta", "zero")
MODES = ("lattice", "hybrid")


def _floats(text: str, n: int, option: str) -> np.ndarray:
    try:
        vals = [float(v) for v in text.replace(" ", "").split(",")]
    except ValueError:
        vals = []
    if len(vals) != n or not np.all(np.isfinite(vals)):
        shape = "X,Y,YAW (m, m, rad)" if n == 3 else "X,Y (m)"
        raise PlanningError(f"{option} {text!r}: expected {n} comma-separated numbers {shape}")
    return np.array(vals)


def _choice(value: str, choices: tuple[str, ...], option: str) -> str:
    if value not in choices:
        raise PlanningError(f"{option} {value!r}: choose one of {', '.join(choices)}")
    return value


def _load_models(names: list[str]) -> list[Any]:
    from joulepath.models import load_model
    from joulepath.rover import default_spec

    spec = default_spec()  # given once, so models do not re-read marcel.toml on every predict
    return [load_model(n, spec=spec) for n in names]


def _grid(cell: float | None, heading_bins: int | None, mode: str) -> Any:
    """The closed-set StateGrid from the CLI options (None: the mode's default)."""
    from joulepath.lattice import StateGrid
    from joulepath.planning import HYBRID_GRID, LATTICE_GRID

    base = HYBRID_GRID if mode == "hybrid" else LATTICE_GRID
    cell = base.cell if cell is None else cell
    bins = base.heading_bins if heading_bins is None else heading_bins
    if not (cell > 0 and np.isfinite(cell)) or bins < 1:
        raise PlanningError(f"--cell {cell} / --heading-bins {bins}: need a positive cell size and ≥ 1 bin")
    return StateGrid(cell=float(cell), heading_bins=int(bins))


def _reopen(max_reopen: int) -> int | None:
    """The planner's ``max_reopen`` from ``--max-reopen`` (-1: unlimited, None)."""
    if max_reopen < -1:
        raise PlanningError(f"--max-reopen {max_reopen}: use -1 (unlimited) or a count ≥ 0")
    return None if max_reopen == -1 else max_reopen


def _planner(model: Any, terrain: Any, heuristic: str, constants: Path | None, max_nodes: int, mode: str,
             tolerance: float, weight: float, max_reopen: int, grid: Any = None, edge_cache: bool = False) -> Any:
    from joulepath.planning import Planner

    return Planner(model, terrain, heuristic=heuristic, heuristic_constants=constants, max_nodes=max_nodes,
                   mode=mode, tolerance=tolerance, weight=weight, max_reopen=_reopen(max_reopen), grid=grid,
                   edge_cache=edge_cache)


def _summary_table(results: list[Any], title: str) -> Table:
    """One row per `PlanResult`."""
    table = Table(title=title)
    for col in ("model", "result", "edges", "predicted [J]", "real [J]", "nodes", "node [ms]", "total [s]"):
        table.add_column(col, justify="left" if col in ("model", "result") else "right")
    for r in results:
        pred, real = r.predicted_energy, r.real_energy
        table.add_row(
            r.model, r.reason, str(len(r.primitives)),
            f"{pred:.2f}" if np.isfinite(pred) else "—", f"{real:.2f}" if np.isfinite(real) else "—",
            str(r.nodes_expanded), f"{1e3 * r.node_time_s:.2f}", f"{r.total_time_s:.2f}",
        )
    return table


@app.command()
def plan(
    terrain: Annotated[Path, typer.Option("--terrain", help="Terrain file (any format joulepath reads).")],
    start: Annotated[str, typer.Option("--start", help="Start pose X,Y,YAW [m, m, rad].")],
    goal: Annotated[str, typer.Option("--goal", help="Goal position X,Y [m].")],
    model: Annotated[list[str], typer.Option("--model", help="Model name (conv1d, conv1d+, ramp, sim) or file; "
                                             "repeatable.")],
    heuristic: Annotated[str, typer.Option("--heuristic", help=(
        "bound (admissible: certified eps and gap), costgrid (the model's cost-to-go; empirical), paper, beta or "
        "zero."))] = "bound",
    heuristic_constants: Annotated[Path | None, typer.Option(
        "--heuristic-constants", help="RampModel JSON with G_up, G_down, beta (default: the shipped ramp).")] = None,
    max_nodes: Annotated[int, typer.Option("--max-nodes", help="Expansion budget per model.")] = 50_000,
    mode: Annotated[str, typer.Option("--mode", help="lattice (snapped states) or hybrid (exact arcs).")] = "lattice",
    tolerance: Annotated[float, typer.Option("--tolerance", help="Goal radius [m].")] = 0.5,
    weight: Annotated[float, typer.Option("--weight", help="Heuristic weight ε (weighted A*; 1 = A*).")] = 12.0,
    max_reopen: Annotated[int, typer.Option("--max-reopen", help="Re-openings per state (-1: unlimited).")] = 2,
    cell: Annotated[float | None, typer.Option("--cell", help="Closed-set cell [m] (default by mode).")] = None,
    heading_bins: Annotated[int | None, typer.Option("--heading-bins", help="Closed-set yaw bins.")] = None,
    verify: Annotated[bool, typer.Option("--verify", help="Simulate each plan's edges (real energy).")] = False,
    out: Annotated[Path | None, typer.Option("--out", help="Write plan.json here.")] = None,
    plot: Annotated[Path | None, typer.Option("--plot", help="Draw the paths on the hillshade (PNG).")] = None,
    topic: Annotated[str | None, typer.Option(
        "--topic", help="PointCloud2 topic when --terrain is a ROS bag (default: its only one).")] = None,
    ros_out: Annotated[Path | None, typer.Option(
        "--ros-out", help="Write a ROS 2 bag directory (MCAP) with one nav_msgs/Path per model.")] = None,
    geojson: Annotated[Path | None, typer.Option(
        "--geojson", help="Write the paths as GeoJSON LineStrings with per-edge energies.")] = None,
    geojson_crs: Annotated[str, typer.Option(
        "--geojson-crs", help="wgs84 (longitude/latitude, reprojected) or native (the terrain's CRS).")] = "wgs84",
    frame_id: Annotated[str | None, typer.Option(
        "--frame-id", help="header.frame_id of --ros-out (default: the bag's cloud frame, else map).")] = None,
    spacing: Annotated[float, typer.Option(
        "--spacing", help="Pose spacing along the arcs in --ros-out and --geojson [m].")] = 0.1,
    battery_wh: Annotated[float | None, typer.Option(
        "--battery-wh", help="Battery budget [Wh]: least expected energy with P(energy ≤ budget) ≥ --confidence "
        "(docs/battery.md).")] = None,
    confidence: Annotated[float, typer.Option("--confidence", help="P of staying within --battery-wh.")] = 0.95,
    hotel_power: Annotated[float, typer.Option(
        "--hotel-power", help="Avionics load [W] over the driving time (with --battery-wh).")] = 0.0,
    no_cache: Annotated[bool, typer.Option(
        "--no-cache", help="Do not read or write the on-disk edge-cost cache ($JOULEPATH_CACHE_DIR, else the "
        "user's cache directory; `joulepath cache clear` empties it).")] = False,
    per_edge: Annotated[bool, typer.Option(
        "--per-edge", help="Price every edge from a settled start (the paper's protocol), not the curvature "
        "changes too (docs/planning.md, Transitions).")] = False,
) -> None:
    """Plan an energy-optimal path with one or more energy models (A* over the 9-arc lattice)."""
    from joulepath.models.transition import TransitionModel
    from joulepath.planning.verify import make_simulator, verify_plan
    from joulepath.terrain import load_terrain
    from joulepath.terrain.formats.rosbag import DEFAULT_FRAME, bag_frame_id, is_bag

    start_pose = _floats(start, 3, "--start")
    goal_xy = _floats(goal, 2, "--goal")
    _choice(heuristic, HEURISTICS, "--heuristic")
    _choice(mode, MODES, "--mode")
    grid = _grid(cell, heading_bins, mode)
    _choice(geojson_crs, ("wgs84", "native"), "--geojson-crs")
    if ros_out is not None and ros_out.exists():
        raise PlanningError(f"--ros-out {ros_out} exists; a ROS 2 bag is written to a new directory")
    terr = load_terrain(terrain, topic=topic)
    frame = frame_id or (bag_frame_id(terrain, topic) if is_bag(terrain) else DEFAULT_FRAME)
    models = _load_models(model)
    sim = None
    results = []
    for m in models:
        planner = _planner(m if per_edge or battery_wh is not None else TransitionModel(m), terr, heuristic,
                           heuristic_constants, max_nodes, mode, tolerance, weight, max_reopen, grid,
                           edge_cache=not no_cache)
        res = planner.plan(start_pose, goal_xy) if battery_wh is None else _budget_plan(
            m, model[len(results)], terr, battery_wh, confidence, hotel_power, planner, start_pose, goal_xy)
        if verify and res.found:
            sim = sim or make_simulator(terr, models)
            res.verification = verify_plan(res, terr, sim)
        results.append(res)
        if planner.heuristic_origin.startswith("paper constants"):
            console.print("[yellow]note:[/] no fitted ramp model: the paper heuristic uses the paper's constants")
    console.print(_summary_table(results, f"plan {terrain.name}: {start} → {goal}"))
    if out is not None:
        doc = {"terrain": str(terrain), "start": start_pose.tolist(), "goal": goal_xy.tolist(),
               "heuristic": heuristic, "mode": mode, "plans": [r.to_json() for r in results]}
        from joulepath.fileio import write_text

        out.parent.mkdir(parents=True, exist_ok=True)
        write_text(out, json.dumps(doc, indent=1) + "\n")  # atomic: a failed write keeps the old plan.json
        console.print(f"wrote {out}")
    if ros_out is not None or geojson is not None:
        _export(results, terr, ros_out, geojson, geojson_crs, frame, spacing)
    if plot is not None:
        from joulepath.evaluation.figures import plot_paths

        plot.parent.mkdir(parents=True, exist_ok=True)
        plot_paths(terr.heightmap, results, plot, layout="overlay", title=f"{terrain.name}: {start} → {goal}")
        console.print(f"wrote {plot}")


def _export(results: list[Any], terr: Any, ros_out: Path | None, geojson: Path | None, crs_mode: str, frame: str,
            spacing: float) -> None:
    """``--ros-out`` and ``--geojson``: the found plans, in world coordinates of the terrain."""
    from joulepath.evaluation.export import geojson_paths, write_geojson, write_ros_paths

    hm = terr.heightmap
    if ros_out is not None:
        topics = write_ros_paths(results, ros_out, frame_id=frame, heightmap=hm, offset=hm.offset, spacing=spacing)
        console.print(f"wrote {ros_out}: {', '.join(topics.values()) or 'no path found'} (frame {frame})",
                      highlight=False)
    if geojson is not None:
        doc = geojson_paths(results, crs=hm.crs, target=crs_mode, frame_id=frame if hm.crs is None else None,
                            heightmap=hm, offset=hm.offset, spacing=spacing)
        write_geojson(doc, geojson)
        where = doc["crs"]["properties"]["name"]
        console.print(f"wrote {geojson} ({where if hm.crs else 'local frame ' + frame + ', metres'})",
                      highlight=False)
def _budget_plan(m: Any, source: str, terr: Any, battery_wh: float, confidence: float, hotel_power: float,
                 planner: Any, start_pose: np.ndarray, goal_xy: np.ndarray) -> Any:
    """`BudgetPlanner` with the same search settings as ``planner``; prints its one-line verdict."""
    from joulepath.models.uncertainty import with_uncertainty
    from joulepath.planning.budget import WH, BudgetPlanner

    bp = BudgetPlanner(with_uncertainty(m, source), terr, battery_j=battery_wh * WH, confidence=confidence,
                       hotel_w=hotel_power, heuristic=planner.heuristic, grid=planner.grid, mode=planner.mode,
                       max_nodes=planner.max_nodes, tolerance=planner.tolerance, weight=planner.weight,
                       max_reopen=planner.max_reopen)
    res = bp.plan(start_pose, goal_xy)
    if res.found and res.within_budget:
        console.print(f"{res.model}: within {battery_wh:g} Wh at P = {confidence:g}: {res.energy_quantile:.1f} J at "
                      f"P, P(within) = {res.p_within_budget:.3f}", soft_wrap=True)
    else:
        console.print(f"[yellow]{res.model}:[/] {res.budget.get('message', 'not within budget')}", soft_wrap=True)
    return res


@app.command("benchmark-planner")
def benchmark_planner(
    terrain: Annotated[list[Path], typer.Option("--terrain", help="Terrain file (repeatable).")],
    out: Annotated[Path, typer.Option("--out", help="Output directory.")],
    problems: Annotated[int, typer.Option("--problems", help="Number of random start–goal problems.")] = 259,
    models: Annotated[str, typer.Option("--models", help="Comma-separated model names or files.")] = "conv1d,ramp,sim",
    seed: Annotated[int, typer.Option("--seed", help="Seed of the problems.")] = 0,
    resume: Annotated[bool, typer.Option("--resume", help="Keep finished problem-model results.")] = False,
    sim_subset: Annotated[int | None, typer.Option(
        "--sim-subset", help="Run the sim model only on the K shortest problems (DynSim is slow).")] = None,
    sim_max_nodes: Annotated[int | None, typer.Option(
        "--sim-max-nodes", help="Expansion budget of the sim model (default: --max-nodes).")] = None,
    heuristic: Annotated[str, typer.Option("--heuristic", help=(
        "bound (plan's default), costgrid, paper (the paper's Table II: with --mode hybrid --weight 1 --cell 0.5 "
        "--heading-bins 16), beta or zero."))] = "bound",
    heuristic_constants: Annotated[Path | None, typer.Option(
        "--heuristic-constants", help="RampModel JSON with G_up, G_down, beta (default: the shipped ramp).")] = None,
    max_nodes: Annotated[int, typer.Option("--max-nodes", help="Expansion budget per problem.")] = 20_000,
    mode: Annotated[str, typer.Option("--mode", help="lattice (snapped states) or hybrid (exact arcs).")] = "lattice",
    weight: Annotated[float, typer.Option("--weight", help="Heuristic weight ε (weighted A*; 1 = A*).")] = 12.0,
    max_reopen: Annotated[int, typer.Option("--max-reopen", help="Re-openings per state (-1: unlimited).")] = 2,
    cell: Annotated[float | None, typer.Option("--cell", help="Closed-set cell [m] (default by mode).")] = None,
    heading_bins: Annotated[int | None, typer.Option("--heading-bins", help="Closed-set yaw bins.")] = None,
    min_distance: Annotated[float, typer.Option("--min-distance", help="Shortest start–goal distance [m].")] = 3.0,
    max_distance: Annotated[float, typer.Option("--max-distance", help="Longest start–goal distance [m].")] = 15.0,
    verify: Annotated[bool, typer.Option("--verify/--no-verify", help="Simulate chosen paths (real energy).")] = True,
    per_edge: Annotated[bool, typer.Option(
        "--per-edge", help="Price every edge from a settled start (the paper's protocol), not the curvature "
        "changes too (plan's default; docs/planning.md, Transitions).")] = False,
) -> None:
    """Table II: the same seeded problems for every model, resumable; plan's default search unless told otherwise
    (docs/reproduce.md gives the paper's settings)."""
    from joulepath.evaluation.table2 import run_table2, table2_label

    _choice(heuristic, HEURISTICS, "--heuristic")
    _choice(mode, MODES, "--mode")
    specs = [m.strip() for m in models.split(",") if m.strip()]
    if not specs:
        raise PlanningError("--models: give at least one model name")
    names = [table2_label(m) for m in specs]
    if len(set(names)) != len(names):
        raise PlanningError(f"--models {models!r}: two models would share the label of their results")
    reopen = _reopen(max_reopen)
    grid = _grid(cell, heading_bins, mode)
    t_start = time.perf_counter()
    with Progress(TextColumn("[cyan]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TimeRemainingColumn(), console=console) as prog:
        task = prog.add_task("planning", total=None)

        def show(done: int, total: int, what: str) -> None:
            if total == 0:
                prog.update(task, description=what)
            else:
                prog.update(task, total=total, completed=done, description=what or "planning")

        table = run_table2(terrain, dict(zip(names, specs, strict=True)), out, problems=problems, seed=seed,
                           resume=resume, sim_subset=sim_subset, sim_max_nodes=sim_max_nodes, heuristic=heuristic,
                           heuristic_constants=heuristic_constants, max_nodes=max_nodes, mode=mode, weight=weight,
                           max_reopen=reopen, grid=grid,
                           min_distance=min_distance, max_distance=max_distance, verify=verify,
                           transitions=not per_edge, progress=show)
    console.print(table.rich_table())
    wrote = ", ".join(str(table.files[k]) for k in ("markdown", "json", "fig6") if k in table.files)
    console.print(f"wrote {wrote} ({time.perf_counter() - t_start:.0f} s)")
