"""``joulepath drive``: a receding-horizon mission in the simulator (`joulepath.planning.mission.run_mission`), one
Rich line per edge, a summary table, mission.json and its report (HTML + PNG) beside it."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table
from rich.text import Text

from joulepath.cli import app, console
from joulepath.cli.plan import _floats
from joulepath.errors import JoulepathError


def _rover(path: Path | None) -> Any:
    """The simulated rover: ``RoverSpec.from_toml(path)``, or the default spec; one-line error otherwise."""
    from joulepath.rover import RoverSpec, default_spec

    if path is None:
        return default_spec()
    try:
        return RoverSpec.from_toml(path)
    except FileNotFoundError:
        raise JoulepathError(f"--rover {path}: no such file") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:  # tomllib.TOMLDecodeError is a ValueError
        msg = " ".join(str(exc).split())
        raise JoulepathError(f"--rover {path}: not a rover spec TOML ({type(exc).__name__}: {msg})") from None


def _show(event: str, mission: Any, max_edges: int) -> None:
    if event == "plan":
        p = mission.plans[-1]
        what = (f"{len(p.primitives)} edges, predicted {p.predicted_energy:.1f} J" if p.found else p.reason)
        x, y, yaw = p.start
        console.print(f"[cyan]plan {len(mission.plans) - 1}[/] from ({x:.2f}, {y:.2f}, {yaw:+.2f}): {what} "
                      f"({p.nodes_expanded} nodes, {p.total_time_s:.2f} s)", highlight=False)
        return
    e = mission.edges[-1]
    i = len(mission.edges)
    colour = "green" if e.status == "ok" else "red"
    sd = f" (σ {e.predicted_std:.1f} J)" if e.predicted_std == e.predicted_std else ""
    console.print(f"  edge {i}/{max_edges} prim {e.primitive}: predicted {e.predicted_energy:.2f} J{sd}, measured "
                  f"{e.measured_energy:.2f} J [{colour}]{e.status}[/] → ({e.end_pose[0]:.2f}, {e.end_pose[1]:.2f})",
                  highlight=False)


@app.command("drive")
def drive(
    terrain: Annotated[Path, typer.Option("--terrain", help="Terrain file (any format joulepath reads).")],
    start: Annotated[str, typer.Option("--start", help="Start pose X,Y,YAW [m, m, rad].")],
    goal: Annotated[str, typer.Option("--goal", help="Goal position X,Y [m].")],
    model: Annotated[str, typer.Option("--model", help="Model name (conv1d, conv1d+, ramp, sim) or file.")],
    out: Annotated[Path, typer.Option("--out", help="Write mission.json here (report beside it).")],
    rover: Annotated[Path | None, typer.Option(
        "--rover", help="Rover spec TOML of the simulated rover (the truth; default rover/marcel.toml). The "
        "model keeps its own spec.")] = None,
    replan_every: Annotated[int, typer.Option("--replan-every", help="Edges driven per plan before re-planning.")] = 4,
    max_edges: Annotated[int, typer.Option("--max-edges", help="Most edges driven.")] = 40,
    tolerance: Annotated[float, typer.Option("--tolerance", help="Goal radius [m].")] = 0.5,
    max_nodes: Annotated[int, typer.Option("--max-nodes", help="Expansion budget per plan.")] = 50_000,
    adapt: Annotated[bool, typer.Option(
        "--adapt", help="Update the model from each driven edge's measured energy (closed-form Bayesian "
        "correction) and re-plan with it (docs/battery.md).")] = False,
    battery_wh: Annotated[float | None, typer.Option(
        "--battery-wh", help="Starting charge [Wh]: the report shows the charge left along the route.")] = None,
    hotel_power: Annotated[float, typer.Option(
        "--hotel-power", help="Avionics load [W] paid over the driving time (battery state, predicted band).")] = 0.0,
    per_edge: Annotated[bool, typer.Option(
        "--per-edge", help="Price every edge from a settled start (the paper's protocol), not the curvature "
        "changes too (plan's default; docs/planning.md, Transitions).")] = False,
) -> None:
    """Drive to a goal in the simulator: plan, drive N edges closed-loop, re-plan from the pose reached."""
    from joulepath.evaluation.mission_report import mission_summary, write_mission_report
    from joulepath.fileio import write_json
    from joulepath.models import load_model
    from joulepath.models.uncertainty import find_spread
    from joulepath.planning.budget import WH
    from joulepath.planning.mission import run_mission
    from joulepath.rover import default_spec
    from joulepath.terrain import load_terrain

    out.parent.mkdir(parents=True, exist_ok=True)  # validated as creatable before the command ran
    start_pose = _floats(start, 3, "--start")
    goal_xy = _floats(goal, 2, "--goal")
    truth = _rover(rover)
    terr = load_terrain(terrain)
    energy_model = load_model(model, spec=default_spec())  # refused if made for another spec, as everywhere
    if rover is not None:
        console.print(f"simulated rover: {truth.name} from {rover} (spec {truth.hash}, {truth.mass.total:.1f} kg); "
                      f"the model plans for {default_spec().name} ({default_spec().hash})", highlight=False)
    if adapt:
        console.print(f"adapting {model} (made for {default_spec().name}, spec {default_spec().hash}) to the "
                      f"simulated rover {truth.name} (spec {truth.hash}) from each driven edge", highlight=False,
                      soft_wrap=True)
    mission = run_mission(energy_model, terr, start_pose, goal_xy, rover=truth, replan_every=replan_every,
                          max_edges=max_edges, tolerance=tolerance, planner_options={"max_nodes": max_nodes},
                          progress=lambda ev, m: _show(ev, m, max_edges), adapt=adapt, spread=find_spread(model),
                          battery_j=None if battery_wh is None else battery_wh * WH, hotel_w=hotel_power,
                          transitions=not per_edge)
    write_json(out, mission.to_json())
    files = write_mission_report(mission, terr.heightmap, out,
                                 title=f"{terrain.name}: {start} → {goal} ({model}, {truth.name})")
    table = Table(title=f"mission {terrain.name}: {start} → {goal}", show_header=False)
    table.add_column("what", justify="left")
    table.add_column("value", justify="right")
    for k, v in mission_summary(mission):
        table.add_row(Text(k), Text(v))
    console.print(table)
    console.print(f"wrote {out}, {files['html']}, {files['png']}", highlight=False)
