"""``joulepath reproduce``: the paper end to end (collect, train, fit, Table I, Table II, report), resumable."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from joulepath.cli import app, console
from joulepath.errors import JoulepathError

PUBLIC_SCALES = ("small", "paper")


@app.command()
def reproduce(
    out: Annotated[Path, typer.Option("--out", help="Output directory (empty, or a previous run with --resume).")],
    scale: Annotated[str, typer.Option("--scale", help="small (~30 min on 2 cores) or paper (Ray).")] = "small",
    resume: Annotated[bool, typer.Option("--resume", help="Skip finished, valid stages; resume partial ones.")] =
        False,
    backend: Annotated[str, typer.Option("--backend", help="Collection backend: local or ray.")] = "local",
    workers: Annotated[int | None, typer.Option(
        "--workers", help="Collection processes / Ray actors (default 1 local, all CPUs on Ray).")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Offset of every seed.")] = 0,
) -> None:
    """Reproduce the paper: collect, train conv1d (100 %, 25 %), fit the ramp model, Tables I and II, report."""
    from joulepath.evaluation.reproduce import SCALES
    from joulepath.evaluation.reproduce import reproduce as run

    if scale not in SCALES:  # "tiny" is accepted but not advertised (tests)
        raise JoulepathError(f"--scale must be one of {', '.join(PUBLIC_SCALES)}, got {scale!r}")
    if backend not in ("local", "ray"):
        raise JoulepathError(f"--backend must be local or ray, got {backend!r}")
    if workers is None:
        workers = None if backend == "ray" else 1
    res = run(out, scale, resume=resume, backend=backend, workers=workers, seed=seed,
              progress=lambda m: console.print(m, highlight=False, markup=False))
    t = Table(title=f"reproduce ({res.scale})")
    t.add_column("stage")
    t.add_column("status")
    t.add_column("time [s]", justify="right")
    for s in res.stages:
        t.add_row(s.name, "skipped (valid)" if s.skipped else "ran", f"{s.elapsed_s:.1f}")
    console.print(t)
    console.print(f"summary: [bold]{res.files['reproduction']}[/]; report: [bold]{res.files['html']}[/]")
