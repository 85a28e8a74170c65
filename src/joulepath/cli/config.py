"""``--config FILE.toml`` for every command, implemented once for the whole command tree.

`main` strips ``--config PATH`` (or ``--config=PATH``) from the command line, finds the (sub)command the rest of
the line invokes, reads the TOML file and hands its values to Click as the ``default_map`` of that command, so
options given on the command line still override the file. Keys are the command's option names with ``-`` or
``_`` (``batch-size``, ``batch_size``; ``lr`` or ``learning-rate`` for ``--lr``), values are TOML scalars or
arrays (arrays for repeatable options). A table named after the command (``[plan]``) may hold its keys, so one
file can serve several commands; tables named after other commands are ignored. Unknown keys, or a key with a
value of the wrong type, are a one-line error (exit status 2). Relative paths in the file are relative to the
working directory, as on the command line.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from typer import _click as click  # Typer ≥ 0.29 vendors its own Click: the command tree is made of its classes
from typer._click.exceptions import BadParameter, ClickException
from typer.core import TyperGroup as Group
from typer.core import TyperOption as Option
from typer.exceptions import Abort, Exit

from joulepath.errors import JoulepathError

__all__ = ["Abort", "ClickException", "ConfigError", "Exit", "click", "default_map", "load_config", "split_config"]

CONFIG_OPTION = "--config"
SKIP_PARAMS = {"help", "version", "install_completion", "show_completion", "config"}


class ConfigError(JoulepathError):
    """A ``--config`` file is missing, not TOML, or names options the command does not have."""


def split_config(argv: Sequence[str]) -> tuple[list[str], Path | None]:
    """(argv without ``--config PATH``, PATH or None). Arguments after ``--`` are left alone.

    Raises
    ------
    ConfigError
        ``--config`` without a value, or given twice.
    """
    out: list[str] = []
    path: Path | None = None
    it = iter(range(len(argv)))
    args = list(argv)
    for i in it:
        a = args[i]
        if a == "--":
            out.extend(args[i:])
            break
        value = None
        if a == CONFIG_OPTION:
            if i + 1 >= len(args) or args[i + 1].startswith("--"):
                raise ConfigError("--config needs a FILE.toml argument")
            value = args[i + 1]
            next(it, None)
        elif a.startswith(CONFIG_OPTION + "="):
            value = a.split("=", 1)[1]
            if not value:
                raise ConfigError("--config needs a FILE.toml argument")
        if value is None:
            out.append(a)
            continue
        if path is not None:
            raise ConfigError(f"--config given twice ({path} and {value})")
        path = Path(value)
    return out, path


def load_config(path: Path) -> dict[str, Any]:
    """The TOML file as a dict. Raises `ConfigError` (one line) when missing, unreadable or not valid TOML."""
    if not path.exists():
        raise ConfigError(f"--config {path}: no such file")
    if not path.is_file():
        raise ConfigError(f"--config {path}: not a file")
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"--config {path}: not valid TOML ({str(exc).splitlines()[0]})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"--config {path}: cannot read ({exc})") from None


def resolve_command(root: click.Command, argv: Sequence[str]) -> list[tuple[str, click.Command]]:
    """The chain [(name, command), …] from ``root`` to the subcommand ``argv`` invokes (root first).

    Options before a subcommand name are skipped (their values too, when the option takes one).
    """
    chain: list[tuple[str, click.Command]] = [(root.name or "", root)]
    cmd = root
    args = list(argv)
    i = 0
    while isinstance(cmd, Group) and i < len(args):
        a = args[i]
        if a == "--":
            break
        if a.startswith("-"):
            opt = _find_option(cmd, a.split("=", 1)[0])
            i += 2 if (opt is not None and not opt.is_flag and not opt.count and "=" not in a) else 1
            continue
        sub = cmd.get_command(click.Context(cmd), a)
        if sub is None:
            break
        chain.append((a, sub))
        cmd = sub
        i += 1
    return chain


def _find_option(cmd: click.Command, flag: str) -> Option | None:
    for p in cmd.params:
        if isinstance(p, Option) and (flag in p.opts or flag in p.secondary_opts):
            return p
    return None


def param_keys(cmd: click.Command) -> dict[str, str]:
    """Accepted config keys of a command → the Click parameter name they set (``-`` and ``_`` both accepted)."""
    keys: dict[str, str] = {}
    for p in cmd.params:
        if p.name is None or p.name in SKIP_PARAMS:
            continue
        names = [p.name, *(o.lstrip("-") for o in getattr(p, "opts", []) if o.startswith("--"))]
        for n in names:
            keys[n.replace("-", "_")] = p.name
    return keys


def default_map(root: click.Command, argv: Sequence[str], config: Mapping[str, Any], source: Path) -> dict[str, Any]:
    """The nested ``default_map`` for ``root`` that gives the invoked command the values of ``config``.

    Raises
    ------
    ConfigError
        A key the invoked command has no option for (names the key, the command and the file).
    """
    chain = resolve_command(root, argv)
    name, cmd = chain[-1]
    siblings: set[str] = set()
    if len(chain) > 1 and isinstance(chain[-2][1], Group):
        siblings = set(chain[-2][1].list_commands(click.Context(chain[-2][1])))
    keys = param_keys(cmd)
    values: dict[str, Any] = {}
    items: list[tuple[str, Any]] = []
    for k, v in config.items():
        if isinstance(v, dict) and k == name and len(chain) > 1:
            items.extend(v.items())
        elif isinstance(v, dict) and k in siblings:
            continue
        else:
            items.append((k, v))
    label = " ".join(n for n, _ in chain[1:]) or "joulepath"
    for k, v in items:
        target = keys.get(str(k).replace("-", "_"))
        if target is None:
            allowed = ", ".join(sorted({n.replace("_", "-") for n in keys.values()})) or "none"
            raise ConfigError(f"--config {source}: unknown key {k!r} for `{label}` (options: {allowed})")
        if isinstance(v, dict):
            raise ConfigError(f"--config {source}: key {k!r} for `{label}` must be a value, not a table")
        values[target] = _convert(cmd, target, v, source, k, label)
    out: dict[str, Any] = values
    for sub_name, _ in reversed(chain[1:]):
        out = {sub_name: out}
    return out


def _convert(cmd: click.Command, target: str, value: Any, source: Path, key: str, label: str) -> Any:
    """Check a value against the parameter's type now, so a wrong type is a config error naming the key."""
    param = next(p for p in cmd.params if p.name == target)
    seq = isinstance(value, list)
    if seq and not (param.multiple or (param.nargs != 1)):
        raise ConfigError(f"--config {source}: key {key!r} for `{label}` takes one value, got a list")
    if any(isinstance(v, dict | list) for v in (value if seq else [value])):
        raise ConfigError(f"--config {source}: key {key!r} for `{label}`: nested tables/arrays are not allowed")
    for v in value if seq else [value]:
        expected = _toml_kind(param)
        if expected is not None and not _is_kind(v, expected):
            raise ConfigError(f"--config {source}: key {key!r} for `{label}` must be {expected}, "
                              f"got {type(v).__name__} {v!r}")
    raw = list(value) if (param.multiple and seq) else ([value] if param.multiple else value)
    try:
        coerce = getattr(param, "get_runtime_param", None)
        if coerce is not None:
            coerce().coerce(raw, param=param, ctx=click.Context(cmd))
        else:  # pragma: no cover
            param.type.convert(raw, param, None)
    except BadParameter as exc:
        raise ConfigError(f"--config {source}: key {key!r} for `{label}`: {exc.format_message()}") from None
    except ClickException as exc:
        raise ConfigError(f"--config {source}: key {key!r} for `{label}`: {exc.format_message()}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"--config {source}: key {key!r} for `{label}`: invalid value {value!r} ({exc})") from None
    if param.multiple and not seq:
        return [value]
    return value


def _toml_kind(param: click.Parameter) -> str | None:
    """What a TOML value for `param` must be: "a number", "an integer", "true or false", "a string", or None
    (unknown annotation: left to Click). No coercion: ``weight = "2"`` is an error, not 2.0."""
    import typing

    ann = getattr(getattr(param, "type_descriptor", None), "annotation", None)
    args = [a for a in typing.get_args(ann) if a is not type(None)]
    if typing.get_origin(ann) in (list, tuple) or len(args) == 1:
        ann = args[0] if args else ann
    if ann is bool:
        return "true or false"
    if ann is int:
        return "an integer"
    if ann is float:
        return "a number"
    if isinstance(ann, type) and issubclass(ann, str | Path):
        return "a string"
    return None


def _is_kind(value: Any, kind: str) -> bool:
    if kind == "true or false":
        return isinstance(value, bool)
    if isinstance(value, bool):
        return False
    return {"an integer": isinstance(value, int), "a number": isinstance(value, int | float),
            "a string": isinstance(value, str)}[kind]


def _config_param() -> click.Parameter | None:
    """A Typer option ``--config FILE.toml`` (value unused) so the option shows in every command's help."""
    try:
        import typer
        from typer.main import _get_param
        from typer.utils import get_params_from_function

        def _placeholder(
            config: str = typer.Option(None, "--config", metavar="FILE.toml", expose_value=False,
                                       help="Read this command's options from a TOML file (keys = option names; "
                                            "options on the command line override)."),
        ) -> None:
            pass  # pragma: no cover

        (meta,) = get_params_from_function(_placeholder).values()
        return _get_param(meta)
    except Exception:  # pragma: no cover - Typer internals moved: the option still works, only the help omits it
        return None


def add_config_option(root: click.Command) -> None:
    """Show ``--config FILE.toml`` in the help of every command (the value itself is taken out of argv by
    `split_config` before Click parses the line)."""
    seen: set[int] = set()
    param = _config_param()
    if param is None:
        return

    def walk(cmd: click.Command) -> None:
        if id(cmd) in seen:
            return
        seen.add(id(cmd))
        if not any(p.name == "config" for p in cmd.params):
            cmd.params.append(param)
        if isinstance(cmd, Group):
            for n in cmd.list_commands(click.Context(cmd)):
                sub = cmd.get_command(click.Context(cmd), n)
                if sub is not None:
                    walk(sub)

    walk(root)
