"""Every option value is validated in one place before work starts (joulepath.cli.validation).

The fuzz test drives the real command line (`joulepath.cli.run`: argument parsing, ``--config``, validation) with
random option values, but each command's body is replaced by a recorder, so a valid huge value never starts an
hours-long job. What it asserts: exit status 0 or 2 and never a traceback; a rejected value gets one line naming its
option; every value that reaches a command body is finite and inside its documented range.
"""

from __future__ import annotations

import math
import typing

import hypothesis.strategies as st
import pytest
import typer
from hypothesis import HealthCheck, event, given, settings

from joulepath import cli
from joulepath.cli import config, validation

cli._register()
ROOT = typer.main.get_command(cli.app)


def _leaves(cmd=ROOT, path=()):
    if isinstance(cmd, config.Group):
        for n in cmd.list_commands(config.click.Context(cmd)):
            yield from _leaves(cmd.get_command(config.click.Context(cmd), n), (*path, n))
    else:
        yield path, cmd


LEAVES = dict(_leaves())


def _annotation(p):
    ann = p.type_descriptor.annotation
    args = [a for a in typing.get_args(ann) if a is not type(None)]
    return args[0] if len(args) == 1 else ann


def test_every_numeric_option_has_a_documented_range():
    missing = [f"{' '.join(path)} --{name}" for path, cmd in LEAVES.items()
               for name in validation.numeric_params(cmd) if validation.range_for(" ".join(path), name) is None]
    assert missing == []


def test_every_output_option_named_in_the_table_exists():
    for command, outputs in validation.OUTPUTS.items():
        names = {p.name for p in LEAVES[tuple(command.split())].params}
        assert set(outputs) <= names, command


@pytest.mark.parametrize(("value", "why"), [
    (float("nan"), "must be a finite number"), (float("inf"), "must be a finite number"),
    (0.0, "must be in [1, 100]"), (0.999, "must be in [1, 100]"), (101.0, "must be in [1, 100]")])
def test_range_reasons(value, why):
    assert validation.RANGES["weight"].check(value) == why


def test_boundaries_are_inclusive_or_open_as_documented():
    frac = validation.RANGES["fraction"]
    assert frac.check(1.0) is None and frac.check(0.0) == "must be in (0, 1]" and frac.check(1e-9) is None
    assert validation.RANGES["epochs"].check(1) is None and validation.RANGES["epochs"].check(0) == "must be ≥ 1"


def _filler(p):
    """A value Click accepts for a required option that the fuzzed option is not."""
    ann = _annotation(p)
    return {int: "1", float: "1.0"}.get(ann, "x")


NUMERIC = [(path, cmd, name) for path, cmd in LEAVES.items() for name in validation.numeric_params(cmd)]
SPECIALS = [float("nan"), float("inf"), -float("inf"), 0, -1, -1e300, 1e300, 2**70, 1e-300]


@st.composite
def fuzz_case(draw):
    path, cmd, name = draw(st.sampled_from(NUMERIC))
    kind = draw(st.sampled_from(["special", "float", "int", "text"]))
    if kind == "special":
        value = draw(st.sampled_from(SPECIALS))
    elif kind == "float":
        value = draw(st.floats(allow_nan=True, allow_infinity=True))
    elif kind == "int":
        value = draw(st.integers(-(2**80), 2**80))
    else:
        value = draw(st.text(min_size=0, max_size=8))
    via_config = draw(st.booleans())
    return path, cmd, name, value, via_config


@pytest.fixture
def recorder(monkeypatch):
    """Replace every command body by one that records the values it was called with."""
    calls = []
    root = typer.main.get_command(cli.app)
    for _path, cmd in _leaves(root):
        cmd.callback = lambda *a, _calls=calls, **kw: _calls.append(kw)
    monkeypatch.setattr(typer.main, "get_command", lambda _app: root)
    return calls


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=fuzz_case())
def test_fuzzed_option_values_exit_0_or_2_with_one_line(case, recorder, capsys, tmp_path_factory):
    path, cmd, name, value, via_config = case
    flag = "--" + name.replace("_", "-")
    param = next(p for p in cmd.params if p.name == name)
    argv = list(path)
    for p in cmd.params:
        if p.required and p.name != name and p.name not in config.SKIP_PARAMS:
            argv += [p.opts[0], _filler(p)] if p.opts[0].startswith("-") else [_filler(p)]
    if via_config:
        cfg = tmp_path_factory.mktemp("cfg") / "c.toml"
        special = {math.inf: "inf", -math.inf: "-inf"}
        text = repr(value) if isinstance(value, str) else ("nan" if value != value else special.get(value, repr(value)))
        cfg.write_text(f"{name.replace('_', '-')} = {text}\n", encoding="utf-8")
        argv += ["--config", str(cfg)]
    else:
        argv += [f"{flag}={value}"]
    n_before = len(recorder)
    rc = cli.run(argv)
    out, err = capsys.readouterr()
    assert rc in (0, 2), (argv, rc, err)
    assert "Traceback" not in err + out
    event(f"exit {rc}")
    if rc == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        return
    (kwargs,) = recorder[n_before:]
    got = kwargs[name]
    for v in got if isinstance(got, list | tuple) else [got]:
        if isinstance(v, int | float) and not isinstance(v, bool):
            assert math.isfinite(v)
            assert validation.range_for(" ".join(path), name).check(v) is None, (flag, v)
    if isinstance(value, float) and not math.isfinite(value) and _annotation(param) is float:
        pytest.fail(f"{flag}={value} reached the command")


def test_unicode_and_unwritable_output_paths(recorder, capsys, tmp_path):
    ok = tmp_path / "résultats ünï 计划" / "plan.json"
    assert cli.run(["plan", "--terrain", "t", "--start", "1,1,0", "--goal", "2,2", "--model", "ramp",
                    "--out", str(ok)]) == 0
    blocker = tmp_path / "file"
    blocker.write_text("")
    rc = cli.run(["plan", "--terrain", "t", "--start", "1,1,0", "--goal", "2,2", "--model", "ramp",
                  "--out", str(blocker / "plan.json")])
    err = capsys.readouterr().err
    assert rc == 2 and "--out" in err and "is not a directory" in err
    rc = cli.run(["collect", "--out", str(blocker), "--terrain", "t", "--trajectories", "1", "--seed", "0"])
    assert rc == 2 and "--out" in capsys.readouterr().err
