"""``joulepath ingest``: a recorded drive (ROS bag) → a Parquet dataset like ``collect`` writes."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from joulepath.cli import app, console


@app.command()
def ingest(
    bag: Annotated[Path, typer.Argument(help="ROS 2 bag directory, .mcap/.db3 file or ROS 1 .bag of the drive.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Dataset directory to create (absent or empty).")],
    cloud_topic: Annotated[str | None, typer.Option(
        "--topic", help="PointCloud2 topic of the terrain (default: the only one).")] = None,
    odom_topic: Annotated[str | None, typer.Option(
        "--odom-topic", help="nav_msgs/Odometry topic (default: the only one).")] = None,
    joint_topic: Annotated[str | None, typer.Option(
        "--joint-topic", help="sensor_msgs/JointState topic with wheel velocity and effort.")] = None,
    battery_topic: Annotated[str | None, typer.Option(
        "--battery-topic", help="sensor_msgs/BatteryState topic (used when there are no joint states).")] = None,
    plan_topic: Annotated[str | None, typer.Option(
        "--plan-topic", help="nav_msgs/Path of the lattice poses followed (default: the only one, if any).")] = None,
    wheels: Annotated[str | None, typer.Option(
        "--wheels", help="Comma-separated wheel joint names (default: wheel_fl,… or joints named *wheel*).")] = None,
    min_speed: Annotated[float, typer.Option(
        "--min-speed", help="Speed [m/s] at which a free drive's first segment starts.")] = 0.05,
    shard_size: Annotated[int, typer.Option("--shard-size", help="Samples per Parquet shard.")] = 256,
) -> None:
    """Cut a recorded drive into lattice-length segments, meter the motors (paper eq. 3), write a dataset."""
    from joulepath.sim.ingest import ingest as run_ingest

    names = [w.strip() for w in wheels.split(",") if w.strip()] if wheels else None
    s = run_ingest(bag, out, cloud_topic=cloud_topic, odom_topic=odom_topic, joint_topic=joint_topic,
                   battery_topic=battery_topic, plan_topic=plan_topic, wheels=names, min_speed=min_speed,
                   shard_size=shard_size)
    console.print(f"[bold]{s.out}[/]: {s.n_segments} segments from {bag.name} (terrain {s.terrain}: "
                  f"{s.n_points:,} points of {s.cloud_topic})", highlight=False)
    table = Table()
    table.add_column("status")
    table.add_column("segments", justify="right")
    for status, count in s.status_counts.items():
        table.add_row(status, str(count))
    console.print(table)
    net = s.energy_consumed - s.energy_recovered
    console.print(f"energy per segment: consumed {s.energy_consumed.mean():.2f} J, recovered "
                  f"{s.energy_recovered.mean():.2f} J, net {net.mean():.2f} J on average", highlight=False)
