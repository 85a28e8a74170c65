"""The `joulepath` command line (Typer + Rich). Each pipeline stage registers its commands from its module."""

from __future__ import annotations

import sys

import typer
from rich.console import Console

from joulepath import __version__
from joulepath.errors import JoulepathError

console = Console()
err_console = Console(stderr=True)

app = typer.Typer(
    name="joulepath",
    help="Energy-optimal path planning for wheeled robots on rough terrain.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        console.print(f"joulepath {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Show the version."),
) -> None:
    """Energy-optimal path planning for wheeled robots on rough terrain."""


def _register() -> None:
    # Each module adds its commands to `app`; imported here so `joulepath --help` lists them all.
    from joulepath.cli import collect  # noqa: F401
    from joulepath.cli import models  # noqa: F401
    from joulepath.cli import terrain  # noqa: F401


def main() -> None:
    """Console-script entry point: user errors become one line on stderr and exit status 2."""
    _register()
    try:
        app(standalone_mode=False)
    except JoulepathError as exc:
        err_console.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
        sys.exit(2)
    except (typer.Exit, SystemExit) as exc:
        code = getattr(exc, "exit_code", getattr(exc, "code", 0))
        sys.exit(code or 0)
    except typer.Abort:
        err_console.print("aborted")
        sys.exit(130)
    except Exception as exc:  # click usage errors arrive here in non-standalone mode
        import click

        if isinstance(exc, click.exceptions.ClickException):
            exc.show()
            sys.exit(2)
        raise
