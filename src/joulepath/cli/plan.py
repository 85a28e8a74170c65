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
from joulepath.errors import JoulepathError, PlanningError

HEURISTICS = ("bound", "paper", "beta", "zero")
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


def _simulator_for(models: list[Any], terrain: Any) -> Any:
    """A simulator on the terrain, shared with a SimulatorModel among ``models`` when there is one."""
    from joulepath.models import SimulatorModel
    from joulepath.planning.verify import make_simulator

    for m in models:
        if isinstance(m, SimulatorModel):
            return m.simulator(terrain.heightmap)
    return make_simulator(terrain)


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


def _planner(model: Any, terrain: Any, heuristic: str, constants: Path | None, max_nodes: int, mode: str,
             tolerance: float, weight: float, max_reopen: int, grid: Any = None) -> Any:
    from joulepath.planning import Planner

    if max_reopen < -1:
        raise PlanningError(f"--max-reopen {max_reopen}: use -1 (unlimited) or a count ≥ 0")
    return Planner(model, terrain, heuristic=heuristic, heuristic_constants=constants, max_nodes=max_nodes,
                   mode=mode, tolerance=tolerance, weight=weight, max_reopen=None if max_reopen == -1 else max_reopen,
                   grid=grid)


def _summary_table(entries: list[dict[str, Any]], title: str) -> Table:
    table = Table(title=title)
    for col in ("model", "result", "edges", "predicted [J]", "real [J]", "nodes", "node [ms]", "total [s]"):
        table.add_column(col, justify="left" if col in ("model", "result") else "right")
    for e in entries:
        real = e.get("real_energy")
        pred = e.get("predicted_energy")
        table.add_row(
            e["model"], e["reason"], str(len(e["primitives"])),
            "—" if pred is None else f"{pred:.2f}", "—" if real is None else f"{real:.2f}",
            str(e["nodes_expanded"]), f"{1e3 * e['node_time_s']:.2f}", f"{e['total_time_s']:.2f}",
        )
    return table


@app.command()
def plan(
    terrain: Annotated[Path, typer.Option("--terrain", help="Terrain file (any format joulepath reads).")],
    start: Annotated[str, typer.Option("--start", help="Start pose X,Y,YAW [m, m, rad].")],
    goal: Annotated[str, typer.Option("--goal", help="Goal position X,Y [m].")],
    model: Annotated[list[str], typer.Option("--model", help="Model name (conv1d, conv1d+, ramp, sim) or file; "
                                             "repeatable.")],
    heuristic: Annotated[str, typer.Option("--heuristic", help="bound, paper, beta or zero.")] = "bound",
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
) -> None:
    """Plan an energy-optimal path with one or more energy models (A* over the 9-arc lattice)."""
    from joulepath.planning.verify import verify_plan
    from joulepath.terrain import load_terrain

    start_pose = _floats(start, 3, "--start")
    goal_xy = _floats(goal, 2, "--goal")
    _choice(heuristic, HEURISTICS, "--heuristic")
    _choice(mode, MODES, "--mode")
    if max_nodes < 1:
        raise PlanningError(f"--max-nodes {max_nodes}: must be at least 1")
    grid = _grid(cell, heading_bins, mode)
    terr = load_terrain(terrain)
    models = _load_models(model)
    sim = None
    entries = []
    results = []
    for m in models:
        planner = _planner(m, terr, heuristic, heuristic_constants, max_nodes, mode, tolerance, weight, max_reopen,
                           grid)
        res = planner.plan(start_pose, goal_xy)
        entry = res.to_dict()
        if verify and res.found:
            sim = sim or _simulator_for(models, terr)
            verify_plan(res, terr, sim).annotate(entry)
        entries.append(entry)
        results.append(res)
        if planner.heuristic_origin.startswith("paper constants"):
            console.print("[yellow]note:[/] no fitted ramp model: the paper heuristic uses the paper's constants")
    console.print(_summary_table(entries, f"plan {terrain.name}: {start} → {goal}"))
    if out is not None:
        doc = {"terrain": str(terrain), "start": start_pose.tolist(), "goal": goal_xy.tolist(),
               "heuristic": heuristic, "mode": mode, "plans": entries}
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(doc, indent=1) + "\n")
        console.print(f"wrote {out}")
    if plot is not None:
        from joulepath.evaluation.table2 import plot_solutions

        plot.parent.mkdir(parents=True, exist_ok=True)
        plot_solutions(terr.heightmap, entries, plot, title=f"{terrain.name}: {start} → {goal}")
        console.print(f"wrote {plot}")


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
    heuristic: Annotated[str, typer.Option("--heuristic", help="paper, beta or zero.")] = "paper",
    heuristic_constants: Annotated[Path | None, typer.Option(
        "--heuristic-constants", help="RampModel JSON with G_up, G_down, beta (default: the shipped ramp).")] = None,
    max_nodes: Annotated[int, typer.Option("--max-nodes", help="Expansion budget per problem.")] = 20_000,
    mode: Annotated[str, typer.Option("--mode", help="hybrid or lattice.")] = "hybrid",
    weight: Annotated[float, typer.Option("--weight", help="Heuristic weight (1 = A*).")] = 1.0,
    max_reopen: Annotated[int, typer.Option("--max-reopen", help="Re-openings per state (-1: unlimited).")] = 2,
    cell: Annotated[float | None, typer.Option(
        "--cell", help="Closed-set cell [m]; coarser than plan's default so rough-ground queries finish.")] = 0.5,
    heading_bins: Annotated[int | None, typer.Option("--heading-bins", help="Closed-set yaw bins.")] = 16,
    min_distance: Annotated[float, typer.Option("--min-distance", help="Shortest start–goal distance [m].")] = 3.0,
    max_distance: Annotated[float, typer.Option("--max-distance", help="Longest start–goal distance [m].")] = 15.0,
    verify: Annotated[bool, typer.Option("--verify/--no-verify", help="Simulate chosen paths (real energy).")] = True,
) -> None:
    """Reproduce the paper's Table II: the same seeded problems for every model, resumable."""
    from joulepath.evaluation.table2 import plot_solutions, table2, write_table2
    from joulepath.planning.problems import Problem, sample_problems
    from joulepath.planning.verify import verify_plan
    from joulepath.terrain import load_terrain

    _choice(heuristic, HEURISTICS, "--heuristic")
    _choice(mode, MODES, "--mode")
    specs = [m.strip() for m in models.split(",") if m.strip()]
    if not specs:
        raise PlanningError("--models: give at least one model name")
    names = [_safe(m) for m in specs]
    if len(set(names)) != len(names):
        raise PlanningError(f"--models {models!r}: two models would share the label of their results")
    if problems < 1:
        raise PlanningError(f"--problems {problems}: must be at least 1")
    grid = _grid(cell, heading_bins, mode)
    terrains = [load_terrain(t) for t in terrain]
    loaded = _load_models(specs)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results").mkdir(exist_ok=True)
    spec = {"terrains": [str(t) for t in terrain], "problems": problems, "seed": seed,
            "min_distance": min_distance, "max_distance": max_distance}
    ppath = out / "problems.json"
    if resume and ppath.is_file():
        saved = json.loads(ppath.read_text())
        if saved.get("spec") != spec:
            raise JoulepathError(f"{ppath}: made with other terrains/problems/seed; use another --out or drop --resume")
        plist = [Problem.from_dict(d) for d in saved["problems"]]
    else:
        with console.status("drawing problems"):
            plist = sample_problems(terrains, problems, seed, min_distance=min_distance, max_distance=max_distance)
        ppath.write_text(json.dumps({"spec": spec, "problems": [p.to_dict() for p in plist]}, indent=1) + "\n")
    settings = {"heuristic": heuristic, "max_nodes": max_nodes, "sim_max_nodes": sim_max_nodes, "mode": mode,
                "weight": weight, "max_reopen": max_reopen, "cell": grid.cell, "heading_bins": grid.heading_bins,
                "verify": verify}
    sim_ids = {p.id for p in sorted(plist, key=lambda p: (p.distance, p.id))[: sim_subset if sim_subset is not None
                                                                                else len(plist)]}
    jobs = [(p, name, m) for p in plist for name, m in zip(names, loaded, strict=True)
            if not (name == "sim" and p.id not in sim_ids)]
    sims: dict[int, Any] = {}
    t_start = time.perf_counter()
    with Progress(TextColumn("[cyan]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TimeRemainingColumn(), console=console) as prog:
        task = prog.add_task("planning", total=len(jobs))
        for p, name, m in jobs:
            rpath = out / "results" / f"{p.id}-{_safe(name)}.json"
            if resume and rpath.is_file():
                prog.advance(task)
                continue
            prog.update(task, description=f"{p.id} {name}")
            terr = terrains[p.terrain]
            budget = sim_max_nodes if name == "sim" and sim_max_nodes is not None else max_nodes
            planner = _planner(m, terr, heuristic, heuristic_constants, budget, mode, 0.5, weight, max_reopen, grid)
            try:
                res = planner.plan(np.array(p.start), np.array(p.goal))
            except PlanningError as exc:  # cannot happen for validated problems, but keep the run going
                entry = {"model": name, "found": False, "reason": f"invalid: {exc}", "poses": [], "primitives": [],
                         "edges": [], "predicted_energy": None, "nodes_expanded": 0, "node_time_s": 0.0,
                         "total_time_s": 0.0}
            else:
                entry = res.to_dict()
                entry["model"] = name
                if verify and res.found:
                    if p.terrain not in sims:
                        sims[p.terrain] = _simulator_for(loaded, terr)
                    verify_plan(res, terr, sims[p.terrain]).annotate(entry)
            entry.update(problem=p.id, terrain=str(terrain[p.terrain]), distance=p.distance, settings=settings)
            rpath.write_text(json.dumps(entry) + "\n")
            prog.advance(task)
    entries = [json.loads(f.read_text()) for f in sorted((out / "results").glob("*.json"))]
    entries = [e for e in entries if e.get("problem") in {p.id for p in plist}]
    table = table2(entries, names)
    md, js = write_table2(table, out)
    console.print(_table2_rich(table))
    fig = plot_solutions_for_problem(entries, names, terrains, terrain, plist, out / "fig6.png", plot_solutions)
    console.print(f"wrote {md}, {js}" + (f", {fig}" if fig else "") + f" ({time.perf_counter() - t_start:.0f} s)")


def plot_solutions_for_problem(entries: list[dict], names: list[str], terrains: list, terrain_paths: list[Path],
                               plist: list, path: Path, plot: Any) -> Path | None:
    """Draw the longest problem every model solved (the paper's Fig. 6); None when there is none."""
    by_problem: dict[str, dict[str, dict]] = {}
    for e in entries:
        by_problem.setdefault(e["problem"], {})[e["model"]] = e
    for p in sorted(plist, key=lambda p: -p.distance):
        got = by_problem.get(p.id, {})
        if all(n in got and got[n].get("found") for n in names):
            hm = terrains[p.terrain].heightmap
            return plot(hm, [got[n] for n in names], path,
                        title=f"{p.id} on {terrain_paths[p.terrain].name}: {p.distance:.1f} m")
    return None


def _table2_rich(table: dict[str, Any]) -> Table:
    t = Table(title=f"Table II — {table['n_common']} problems solved by every model")
    cols = ("model", "solved", "nodes", "node [ms]", "total [s]", "MSE [J²]", "MAE [J]", "R²", "predicted [kJ]",
            "real [kJ]")
    for c in cols:
        t.add_column(c, justify="left" if c == "model" else "right")
    for r in table["rows"]:
        t.add_row(r["model"], f"{r['solved']}/{r['ran']}", str(r["nodes_expanded"]), _f(r["node_time_s"], 1e3, 2),
                  _f(r["total_time_s"], 1, 1), _f(r["mse"], 1, 2), _f(r["mae"], 1, 2), _f(r["r2"], 1, 3),
                  _f(r["predicted_energy"], 1e-3, 3), _f(r["real_energy"], 1e-3, 3))
    return t


def _f(v: float | None, scale: float, digits: int) -> str:
    return "—" if v is None else f"{v * scale:.{digits}f}"


def _safe(name: str) -> str:
    stem = Path(name).stem if name.endswith((".ckpt", ".json", ".pt", ".pth")) else name
    return "".join(c if c.isalnum() or c in "+-_" else "_" for c in stem) or "model"
