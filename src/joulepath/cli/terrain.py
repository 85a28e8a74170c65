"""`joulepath terrain …` commands: generate, info, show."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from joulepath.cli import app, console
from joulepath.errors import JoulepathError

terrain_app = typer.Typer(help="Generate, inspect and draw terrains.", no_args_is_help=True, rich_markup_mode=None)
app.add_typer(terrain_app, name="terrain")


def _parse_params(items: list[str]) -> dict:
    """``KEY=VALUE`` strings → dict; VALUE is a number, ``a,b`` a pair of numbers, or ``none``."""
    out: dict = {}
    for item in items:
        if "=" not in item:
            raise JoulepathError(f"--param {item!r}: expected KEY=VALUE")
        key, value = (s.strip() for s in item.split("=", 1))
        try:
            if value.lower() == "none":
                out[key] = None
            elif "," in value:
                out[key] = tuple(float(v) for v in value.split(","))
            else:
                out[key] = float(value)
        except ValueError:
            raise JoulepathError(f"--param {item!r}: VALUE must be a number or a comma-separated pair") from None
    return out


TOPIC_HELP = "PointCloud2 topic of a ROS bag (default: its only one)."


def _load_map(path: Path, topic: str | None = None):
    """(object read, height map for statistics/plots): clouds are rasterised at their automatic resolution."""
    from joulepath.terrain import io
    from joulepath.terrain.stats import stats_map

    obj = io.read(path, topic=topic)
    try:
        return obj, stats_map(obj)
    except JoulepathError as exc:
        raise JoulepathError(f"{path}: {exc}") from None


@terrain_app.command()
def generate(
    family: Annotated[str, typer.Option("--family", "-f", help=(
        "ramps, met, utias, seeker, quarry, gravelpit (the paper's and its test sets), smooth, slopes, gravel, steps "
        "or survey (the training mixture's; docs/terrain.md)."))],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output file; format from the extension "
                                      "(.npz .tif .ply .las .laz .xyz .csv .txt .pcd .npy).")],
    size: Annotated[float, typer.Option(help="Side of the square map [m].")] = 40.0,
    resolution: Annotated[float, typer.Option(help="Cell size [m].")] = 0.0625,
    seed: Annotated[int, typer.Option(help="Seed of every random choice.")] = 0,
    param: Annotated[list[str] | None, typer.Option("--param", "-p", help="Family parameter override KEY=VALUE "
                                                    "(SI units, angles in rad; pairs as a,b). Repeatable.")] = None,
) -> None:
    """Generate a procedural terrain and write it."""
    from joulepath.terrain import io
    from joulepath.terrain.families import generate as make

    hm = make(family, size=size, resolution=resolution, seed=seed, **_parse_params(param or []))
    io.write(hm, out)
    st = hm.stats()
    console.print(
        f"wrote {out}: {family} {size:g} × {size:g} m, {hm.shape[1]} × {hm.shape[0]} cells at {resolution:g} m, "
        f"slope mean {np.degrees(st.slope_mean):.1f}° p95 {np.degrees(st.slope_p95):.1f}°, "
        f"roughness {1000 * st.roughness_mean:.1f} mm",
        highlight=False,
    )


@terrain_app.command()
def info(
    file: Annotated[Path, typer.Argument(help="Terrain file.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")] = False,
    topic: Annotated[str | None, typer.Option("--topic", help=TOPIC_HELP)] = None,
) -> None:
    """Extent, resolution or density, slope and roughness statistics of a terrain file."""
    import json

    from rich.table import Table

    from joulepath.terrain import io
    from joulepath.terrain.formats.rosbag import is_bag, read_bag_cloud
    from joulepath.terrain.stats import terrain_info

    ros = None
    if is_bag(file) and file.exists():
        bag = read_bag_cloud(file, topic)
        ros = {"topic": bag.topic, "frame_id": bag.frame_id, "messages": bag.n_messages,
               "dropped_points": bag.n_dropped}
        summary = terrain_info(bag.cloud, file=str(file))
    else:
        summary = terrain_info(io.read(file, topic=topic), file=str(file))
    data = summary.to_dict()
    if ros is not None:
        data["ros"] = ros
    if as_json:
        print(json.dumps(data, indent=2))
        return
    table = Table(title=str(file), show_header=False)
    table.add_column("quantity")
    table.add_column("value", justify="right")
    e = data["extent"]
    table.add_row("kind", data["kind"])
    table.add_row("crs", str(data["crs"]))
    if ros is not None:
        table.add_row("ROS topic / frame", f"{ros['topic']} / {ros['frame_id']}")
        table.add_row("messages merged / NaN points dropped", f"{ros['messages']} / {ros['dropped_points']:,}")
    table.add_row("extent x", f"{e['xmin']:.3f} … {e['xmax']:.3f} m ({e['width']:.2f} m)")
    table.add_row("extent y", f"{e['ymin']:.3f} … {e['ymax']:.3f} m ({e['height']:.2f} m)")
    table.add_row("z", f"{data['zmin']:.3f} … {data['zmax']:.3f} m")
    if data["kind"] == "pointcloud":
        table.add_row("points", f"{data['n_points']:,}")
        table.add_row("density", f"{data['density']:.1f} pts/m²")
        table.add_row("statistics on", f"{data['stats_resolution']:g} m raster")
    else:
        table.add_row("resolution", f"{data['resolution']:g} m")
        table.add_row("cells", f"{data['shape'][1]} × {data['shape'][0]} = {data['n_cells']:,}")
        table.add_row("no-data", f"{100 * data['nodata_fraction']:.1f} %")
    table.add_row("slope mean / p95 / max",
                  f"{data['slope_mean_deg']:.1f}° / {data['slope_p95_deg']:.1f}° / {data['slope_max_deg']:.1f}°")
    table.add_row(f"roughness mean / p95 ({data['roughness_window']:g} m window)",
                  f"{1000 * data['roughness_mean']:.1f} / {1000 * data['roughness_p95']:.1f} mm")
    console.print(table)


@terrain_app.command()
def show(
    file: Annotated[Path, typer.Argument(help="Terrain file.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="PNG to write.")],
    topic: Annotated[str | None, typer.Option("--topic", help=TOPIC_HELP)] = None,
) -> None:
    """Draw a terrain: hillshade with a slope overlay and colour bar."""
    obj, hm = _load_map(file, topic)
    st = hm.stats()
    title = (f"{file.name}: {hm.shape[1]}×{hm.shape[0]} cells at {hm.resolution:g} m\nslope mean "
             f"{np.degrees(st.slope_mean):.1f}°, p95 {np.degrees(st.slope_p95):.1f}°, roughness "
             f"{1000 * st.roughness_mean:.1f} mm")
    if out.suffix.lower() != ".png":
        raise JoulepathError(f"{out}: --out must be a .png file")
    from joulepath.evaluation.figures import plot_terrain

    plot_terrain(hm, out, title)
    console.print(f"wrote {out}", highlight=False)
