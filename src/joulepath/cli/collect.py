"""`joulepath collect`: simulate primitives over a terrain into a Parquet dataset."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    Task,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Table
from rich.text import Text

from joulepath.cli import app, console


class _RateColumn(ProgressColumn):
    """Samples per second averaged over Rich's speed window."""

    def render(self, task: Task) -> Text:
        speed = task.finished_speed or task.speed
        return Text("– samples/s" if speed is None else f"{speed:.2f} samples/s", style="progress.data.speed")


@app.command()
def collect(
    out: Annotated[Path, typer.Option("--out", "-o", help="Dataset directory to create (or complete with --resume).")],
    terrain: Annotated[
        Path | None, typer.Option("--terrain", "-t", help="Terrain file (any format joulepath reads).")
    ] = None,
    trajectories: Annotated[
        int | None, typer.Option("--trajectories", "-n", "--samples", help="Number of samples to collect.")
    ] = None,
    seed: Annotated[
        int | None, typer.Option("--seed", "-s", help="Seed the poses and primitives are drawn from.")
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option("--workers", "-w", help="Simulator processes (local; default 1) or Ray actors (default: all)"),
    ] = None,
    backend: Annotated[str, typer.Option("--backend", help="local (process pool) or ray.")] = "local",
    resume: Annotated[
        bool, typer.Option("--resume", help="Keep the finished shards in --out and simulate the rest.")
    ] = False,
    shard_size: Annotated[
        int | None, typer.Option("--shard-size", help="Samples per Parquet shard [default: 256].")
    ] = None,
    timestep: Annotated[
        float | None, typer.Option("--timestep", help="Physics step [s] (default: the rover spec's).")
    ] = None,
    resolution: Annotated[
        float | None,
        typer.Option("--resolution", help="Rasterisation cell [m] for point-cloud terrains (default: load_terrain's)."),
    ] = None,
    ray_address: Annotated[
        str | None, typer.Option("--ray-address", help="Ray cluster to join (default: $RAY_ADDRESS, else local).")
    ] = None,
    topic: Annotated[str | None, typer.Option("--topic", help="PointCloud2 topic of a ROS bag terrain.")] = None,
    pairs: Annotated[
        bool, typer.Option("--pairs", help="Consecutive primitive pairs: meter each edge driven on from another.")
    ] = False,
    mixture: Annotated[
        str | None,
        typer.Option("--mixture", help="A training mixture (generalist): one dataset per terrain under --out, "
                     "--samples in all (default: the paper's scale); resumes by itself."),
    ] = None,
) -> None:
    """Drive random primitives over a terrain in the simulator and write them as a Parquet dataset."""
    from joulepath.sim.collection import collect as run_collect
    from joulepath.terrain.formats.rosbag import as_cloud_file

    if mixture is not None:
        if pairs:
            from joulepath.errors import DatasetError

            raise DatasetError("--pairs and --mixture do not combine: a mixture collects edges from a settled "
                               "start (the transition term is fitted on --pairs datasets of single terrains)")
        _collect_mixture(mixture, out, trajectories, terrain, seed, workers, timestep)
        return

    columns = (
        TextColumn("[bold]collect"),
        BarColumn(),
        MofNCompleteColumn(),
        _RateColumn(),
        TextColumn("elapsed"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
    )
    # Started on the first report, so that option and manifest errors print without an empty bar.
    bar = Progress(*columns, console=console, transient=False, speed_estimate_period=60.0)
    task = bar.add_task("collect", total=None, start=False)

    def progress(done: int, total: int) -> None:
        if not bar.live.is_started:  # shards kept by --resume count as done, not in the rate
            bar.start()
            bar.reset(task, total=total, completed=done)
        else:
            bar.update(task, completed=done, total=total)

    try:
        summary = run_collect(
            terrain if terrain is None else as_cloud_file(terrain, topic),
            out,
            trajectories,
            seed,
            workers=workers,
            backend=backend,
            resume=resume,
            shard_size=shard_size,
            timestep=timestep,
            resolution=resolution,
            progress=progress,
            ray_address=ray_address,
            pairs=pairs,
        )
    except KeyboardInterrupt:
        bar.stop()
        console.print(f"interrupted: finished shards are kept; complete with joulepath collect --out {out} --resume")
        raise typer.Exit(130) from None
    finally:
        bar.stop()

    console.print(f"[bold]{summary.out}[/]: {summary.n_trajectories} samples in {summary.n_shards} shards")
    table = Table()
    table.add_column("status")
    table.add_column("samples", justify="right")
    table.add_column("share", justify="right")
    for status, count in summary.status_counts.items():
        style = "green" if status == "ok" else ("red" if count else "dim")
        table.add_row(Text(status, style=style), str(count), f"{100.0 * count / summary.n_trajectories:.1f} %")
    console.print(table)
    rate = f"{summary.samples_per_s:.2f} samples/s" if summary.samples_run else "nothing left to simulate"
    console.print(
        f"simulated {summary.samples_run} samples ({summary.shards_run} shards, {summary.shards_kept} kept from "
        f"before) in {summary.elapsed_s:.1f} s: {rate}"
    )


def _collect_mixture(name: str, out: Path, samples: int | None, terrain: Path | None, seed: int | None,
                     workers: int | None, timestep: float | None) -> None:
    """`joulepath collect --mixture NAME --samples N --out DIR`: the terrains and seeds come from the mixture."""
    from joulepath.errors import DatasetError
    from joulepath.sim.collection.mixture import GENERALIST_SAMPLES, collect_mixture, get_mixture

    if terrain is not None or seed is not None:
        raise DatasetError("--mixture draws its own terrains and seeds: drop --terrain and --seed")
    mix = get_mixture(name)
    with Progress(TextColumn("[bold]collect"), BarColumn(), MofNCompleteColumn(), _RateColumn(),
                  TextColumn("ETA"), TimeRemainingColumn(), console=console, speed_estimate_period=60.0) as bar:
        task = bar.add_task("mixture", total=None)
        summary = collect_mixture(mix, out, GENERALIST_SAMPLES if samples is None else samples, workers=workers,
                                  timestep=timestep, progress=lambda d, t: bar.update(task, completed=d, total=t))
    ok = summary.status_counts.get("ok", 0)
    console.print(f"[bold]{summary.out}[/]: mixture {name}, {summary.n_trajectories} samples on {summary.terrains} "
                  f"terrains ({summary.terrains_kept} complete before); {ok} ok")
    rate = f"{summary.samples_per_s:.2f} samples/s" if summary.samples_run else "nothing left to simulate"
    console.print(f"simulated {summary.samples_run} samples in {summary.elapsed_s:.1f} s: {rate}")
