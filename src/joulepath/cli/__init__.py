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
    add_completion=True,
    # Help texts carry units in square brackets ("[m]"): keep Rich from reading them as markup.
    rich_markup_mode=None,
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
    from joulepath.cli import cache  # noqa: F401, I001 (one line per stage, so parallel edits never collide)
    from joulepath.cli import collect  # noqa: F401
    from joulepath.cli import demo  # noqa: F401
    from joulepath.cli import drive  # noqa: F401
    from joulepath.cli import ingest  # noqa: F401
    from joulepath.cli import models  # noqa: F401
    from joulepath.cli import plan  # noqa: F401
    from joulepath.cli import reproduce  # noqa: F401
    from joulepath.cli import terrain  # noqa: F401


def run(argv: list[str] | None = None, *, typer_app: typer.Typer | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``) and return its exit status.

    ``--config FILE.toml`` anywhere on the line is taken out and its values become the invoked command's defaults
    (`joulepath.cli.config`). User errors (`JoulepathError`, Click usage errors) print one line on stderr and
    return 2; Ctrl-C returns 130.
    """
    from joulepath.cli import config as _config
    from joulepath.cli import validation
    from joulepath.cli.config import Abort, ClickException, Exit

    argv = list(sys.argv[1:] if argv is None else argv)
    if typer_app is None:
        _register()
    try:
        root = typer.main.get_command(typer_app or app)
        _config.add_config_option(root)
        validation.install(root, _config.Group, _config.click.Context)
        argv, cfg_path = _config.split_config(argv)
        default_map = None
        if cfg_path is not None:
            default_map = _config.default_map(root, argv, _config.load_config(cfg_path), cfg_path)
        rc = root.main(args=argv, prog_name="joulepath", standalone_mode=False, default_map=default_map)
        if rc == 130:  # Typer turns Ctrl-C into exit status 130
            err_console.print("interrupted: finished work is kept; rerun with --resume where the command has it")
        return rc if isinstance(rc, int) else 0
    except JoulepathError as exc:
        err_console.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
        return 2
    except Exit as exc:
        return int(exc.exit_code or 0)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except Abort:
        err_console.print("aborted")
        return 130
    except ClickException as exc:  # usage errors arrive here in non-standalone mode: one line, too
        ctx = getattr(exc, "ctx", None)
        hint = f" (see `{ctx.command_path} --help`)" if ctx is not None and getattr(ctx, "command_path", "") else ""
        msg = " ".join(exc.format_message().split())
        err_console.print(f"[bold red]error:[/] {msg}{hint}", highlight=False, soft_wrap=True)
        return 2


def main() -> None:
    """Console-script entry point: user errors become one line on stderr and exit status 2."""
    _register()
    sys.exit(run())
