"""``joulepath cache``: where the on-disk edge-cost cache lives, and emptying it."""

from __future__ import annotations

import typer

from joulepath.cli import app, console

cache_app = typer.Typer(help="The on-disk edge-cost cache of `plan` (docs/planning.md).", no_args_is_help=True,
                        rich_markup_mode=None)
app.add_typer(cache_app, name="cache")


@cache_app.command("info")
def info() -> None:
    """Show the cache directory, its files and their size."""
    from joulepath.planning import edge_cache

    d = edge_cache.edges_dir()
    files = sorted(d.glob("*.npz")) if d.is_dir() else []
    size = sum(f.stat().st_size for f in files)
    console.print(f"{d}: {len(files)} file(s), {size / 2**20:.1f} MiB (bound {edge_cache.MAX_BYTES / 2**20:.0f} MiB)",
                  highlight=False)


@cache_app.command("clear")
def clear() -> None:
    """Remove every edge-cost cache file."""
    from joulepath.planning import edge_cache

    n = edge_cache.clear()
    console.print(f"removed {n} cache file(s) from {edge_cache.cache_dir()}", highlight=False)
