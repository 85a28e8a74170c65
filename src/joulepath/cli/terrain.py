"""`joulepath terrain …` commands."""

from __future__ import annotations

import typer

from joulepath.cli import app

terrain_app = typer.Typer(help="Generate, inspect and draw terrains.", no_args_is_help=True)
app.add_typer(terrain_app, name="terrain")
