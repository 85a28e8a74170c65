"""Every option value checked in one place, before any work starts.

Each numeric option of every command has a documented range here (`RANGES`, by option name, with per-command
entries where one name means different things); every float must be finite. Output options (`OUTPUTS`) are checked
for writability before the work, so a bad ``--out`` fails at once rather than after an hour of planning. The checks
run on the values Click has parsed — from the command line or from ``--config`` — by wrapping each command's
callback (`install`), and a violation is a `ValidationError`: one line naming the option, exit status 2.

`tests/cli/test_validation.py` checks that every numeric option of every command has a range here, so an option
added without one fails the tests.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from joulepath.errors import JoulepathError
from joulepath.fileio import OutputError, check_writable, check_writable_dir


class ValidationError(JoulepathError):
    """An option value outside its documented range, or an output path that cannot be written."""


@dataclass(frozen=True)
class Range:
    """Closed (or open) interval a numeric option must lie in; `None` for no bound. Floats must be finite."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    def check(self, value: float) -> str | None:
        """None when `value` is inside, else what it must be, e.g. ``"must be ≥ 1"``, ``"must be in (0, 1]"``."""
        if isinstance(value, float) and not math.isfinite(value):
            return "must be a finite number"
        low = self.lo is not None and (value <= self.lo if self.lo_open else value < self.lo)
        high = self.hi is not None and (value >= self.hi if self.hi_open else value > self.hi)
        if not (low or high):
            return None
        if self.lo is not None and self.hi is not None:
            return f"must be in {self.describe()}"
        if low:
            return f"must be {'>' if self.lo_open else '≥'} {_fmt(self.lo)}"
        return f"must be {'<' if self.hi_open else '≤'} {_fmt(self.hi)}"

    def describe(self) -> str:
        """Interval notation, e.g. ``[1, ∞)``, ``(0, 1]``."""
        lo = "(-∞" if self.lo is None else f"{'(' if self.lo_open else '['}{_fmt(self.lo)}"
        hi = "∞)" if self.hi is None else f"{_fmt(self.hi)}{')' if self.hi_open else ']'}"
        return f"{lo}, {hi}"


def _fmt(v: float) -> str:
    return f"{v:g}"


POSITIVE = Range(0.0, lo_open=True)
AT_LEAST_ONE = Range(1)
NON_NEGATIVE = Range(0)
SEED = Range(0, 2**63 - 1)

RANGES: dict[str, Range] = {
    # counts
    "trajectories": Range(1, 10_000_000),  # the paper collected 107,606
    "workers": Range(1, 256),
    "shard_size": AT_LEAST_ONE,
    "problems": AT_LEAST_ONE,
    "sim_nodes": AT_LEAST_ONE,
    "sim_problems": NON_NEGATIVE,
    "sim_subset": NON_NEGATIVE,
    "max_nodes": AT_LEAST_ONE,
    "sim_max_nodes": AT_LEAST_ONE,
    "max_reopen": NON_NEGATIVE,
    "replan_every": AT_LEAST_ONE,  # edges driven per plan (joulepath drive)
    "max_edges": AT_LEAST_ONE,
    "heading_bins": Range(4, 360),
    "epochs": AT_LEAST_ONE,
    "patience": AT_LEAST_ONE,
    "batch_size": Range(1, 1_000_000),
    "threads": Range(1, 256),
    "seed": SEED,
    # physical quantities [SI]
    "timestep": Range(0.0, 0.01, lo_open=True),  # s: MuJoCo's contacts are unstable above ~10 ms
    "resolution": Range(0.005, 5.0),  # m per cell
    "size": Range(1.0, 2000.0),  # m, side of a generated terrain
    "tolerance": Range(0.05, 100.0),  # m, goal radius
    "cell": Range(0.01, 5.0),  # m, closed-set cell
    "weight": Range(1.0, 100.0),  # heuristic inflation ε ≥ 1
    "min_distance": POSITIVE,  # m
    "max_distance": POSITIVE,  # m
    "min_speed": Range(0.0, 5.0, lo_open=True),  # m/s, ingest: speed a free drive's first segment starts at
    "spacing": Range(0.001, 1.375),  # m, pose spacing of exported paths (at most one arc)
    "battery_wh": Range(0.0, 1e6, lo_open=True),  # Wh, battery budget of `plan`
    "confidence": Range(0.0, 1.0, lo_open=True, hi_open=True),  # probability of staying within the budget
    "hotel_power": Range(0.0, 1e4),  # W, avionics load while driving
    # learning
    "fraction": Range(0.0, 1.0, lo_open=True),
    "learning_rate": Range(0.0, 1.0, lo_open=True),
    "family_weight": Range(0.0, 1e6),  # train: loss share of a dataset's family in a mixture
    "members": Range(1, 64),  # train: deep-ensemble members (1: one model)
    "warmup": NON_NEGATIVE,  # train --head gaussian: mean-only epochs before the NLL
}
"""Option name → allowed range. The per-command table `COMMAND_RANGES` overrides it."""

COMMAND_RANGES: dict[tuple[str, str], Range] = {("demo", "distance"): Range(1.0, 50.0)}
"""(command path, option name) → range, where one name means something else in one command."""

OUTPUTS: dict[str, dict[str, str]] = {
    "collect": {"out": "dir"},
    "demo": {"out": "dir"},
    "train": {"out": "file"},
    "fit-ramp": {"out": "file"},
    "evaluate": {"json_out": "file", "markdown": "file", "plots": "dir"},
    "export-onnx": {"out": "file"},
    "plan": {"out": "file", "plot": "file", "geojson": "file"},
    "ingest": {"out": "dir"},
    "drive": {"out": "file"},
    "benchmark-planner": {"out": "dir"},
    "reproduce": {"out": "dir"},
    "terrain generate": {"out": "file"},
    "terrain show": {"out": "file"},
}
"""Command path → output option → "file" or "dir" (a file's missing parent directories are created)."""

RELATIONS: dict[str, list[tuple[str, str]]] = {
    "benchmark-planner": [("min_distance", "max_distance")],
}
"""Command path → pairs (a, b) of options that must satisfy a ≤ b when both are given."""


def range_for(command: str, name: str) -> Range | None:
    """The range of option `name` of `command` (path such as ``"terrain generate"``), or None."""
    return COMMAND_RANGES.get((command, name), RANGES.get(name))


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def check_values(command: str, values: dict[str, Any], numeric: Iterable[str]) -> None:
    """Raise `ValidationError` for the first value of `values` outside its range (None = not given, skipped).

    `numeric` names the options that are numeric (int or float), for the finiteness rule of options without a range.
    """
    for name in numeric:
        value = values.get(name)
        items = value if isinstance(value, list | tuple) else [value]
        for v in items:
            if v is None or isinstance(v, bool) or not isinstance(v, int | float):
                continue
            rng = range_for(command, name) or Range()
            why = rng.check(v)
            if why is not None:
                raise ValidationError(f"{_flag(name)} {why}, got {v!r}")
    for a, b in RELATIONS.get(command, []):
        va, vb = values.get(a), values.get(b)
        if va is not None and vb is not None and va > vb:
            raise ValidationError(f"{_flag(a)} must be ≤ {_flag(b)}, got {va!r} > {vb!r}")
    for name, kind in OUTPUTS.get(command, {}).items():
        path = values.get(name)
        if path is None:
            continue
        path = Path(path)
        try:
            if kind == "dir":
                check_writable_dir(path)
            elif not path.parent.exists():
                check_writable_dir(path.parent)
            else:
                check_writable(path)
        except OutputError as exc:
            raise ValidationError(f"{_flag(name)} {exc}") from None


def numeric_params(cmd: Any) -> list[str]:
    """Names of `cmd`'s parameters whose Python annotation is int or float (optionally None or a list of them)."""
    out = []
    for p in cmd.params:
        ann = getattr(getattr(p, "type_descriptor", None), "annotation", None)
        if _is_number(ann):
            out.append(p.name)
    return out


def _is_number(ann: Any) -> bool:
    import typing

    if ann in (int, float):
        return True
    args = typing.get_args(ann)
    return bool(args) and all(a is type(None) or _is_number(a) for a in args) and any(a is not type(None) for a in args)


def install(root: Any, group_type: type, context: Callable[[Any], Any]) -> None:
    """Wrap the callback of every leaf command under `root` with `check_values` (idempotent)."""

    def walk(cmd: Any, path: list[str]) -> None:
        if isinstance(cmd, group_type):
            for n in cmd.list_commands(context(cmd)):
                sub = cmd.get_command(context(cmd), n)
                if sub is not None:
                    walk(sub, [*path, n])
            return
        if cmd.callback is None or getattr(cmd.callback, "_joulepath_validated", False):
            return
        command, numeric, inner = " ".join(path), numeric_params(cmd), cmd.callback

        @functools.wraps(inner)
        def checked(*args: Any, **kwargs: Any) -> Any:
            check_values(command, kwargs, numeric)
            return inner(*args, **kwargs)

        checked._joulepath_validated = True  # type: ignore[attr-defined]
        cmd.callback = checked

    walk(root, [])
