"""``--config FILE.toml`` (generic over every command), ``--version`` and shell completion."""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Annotated

import pytest
import typer

from joulepath import __version__
from joulepath.cli import app as real_app
from joulepath.cli import run
from joulepath.cli.config import split_config

JOULEPATH = [sys.executable, "-c", "from joulepath.cli import main; main()"]


def _toy() -> typer.Typer:
    toy = typer.Typer(add_completion=False)
    sub = typer.Typer()

    @toy.callback()
    def _root() -> None:
        pass

    @toy.command()
    def go(
        out: Annotated[Path, typer.Option("--out")],
        steps: Annotated[int, typer.Option("--steps")] = 3,
        model: Annotated[list[str] | None, typer.Option("--model")] = None,
        verify: Annotated[bool, typer.Option("--verify/--no-verify")] = False,
        learning_rate: Annotated[float, typer.Option("--lr")] = 1e-4,
    ) -> None:
        print(json.dumps({"out": str(out), "steps": steps, "model": model, "verify": verify, "lr": learning_rate}))

    @sub.command()
    def deep(size: Annotated[float, typer.Option("--size")] = 1.0) -> None:
        print(json.dumps({"size": size}))

    toy.add_typer(sub, name="grp")
    return toy


def _run(capsys, argv, toy=None):
    rc = run(argv, typer_app=toy or _toy())
    out, err = capsys.readouterr()
    return rc, out, err


def _cfg(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "c.toml"
    p.write_text(text)
    return p


def test_split_config():
    assert split_config(["go", "--config", "a.toml", "--steps", "2"]) == (["go", "--steps", "2"], Path("a.toml"))
    assert split_config(["--config=b.toml", "go"]) == (["go"], Path("b.toml"))
    assert split_config(["go", "--", "--config", "x"]) == (["go", "--", "--config", "x"], None)


def test_config_values_and_command_line_override(tmp_path, capsys):
    cfg = _cfg(tmp_path, 'out = "o.json"\nsteps = 7\nmodel = ["ramp", "sim"]\nverify = true\nlr = 0.5\n')
    rc, out, _ = _run(capsys, ["go", "--config", str(cfg)])
    assert rc == 0
    assert json.loads(out) == {"out": "o.json", "steps": 7, "model": ["ramp", "sim"], "verify": True, "lr": 0.5}
    rc, out, _ = _run(capsys, ["go", "--steps", "9", "--config", str(cfg), "--no-verify", "--model", "conv1d"])
    assert rc == 0
    assert json.loads(out) == {"out": "o.json", "steps": 9, "model": ["conv1d"], "verify": False, "lr": 0.5}


def test_config_keys_with_dash_underscore_and_tables(tmp_path, capsys):
    cfg = _cfg(tmp_path, 'learning-rate = 0.25\nout = "x"\n[deep]\nsize = 4.5\n[other]\nzzz = 1\n')
    rc, out, _ = _run(capsys, ["go", "--config", str(cfg)])
    assert rc == 2  # `other` is not a command of the root group: unknown key for `go`
    cfg = _cfg(tmp_path, 'learning_rate = 0.25\nout = "x"\n[grp]\nignored = 1\n')
    rc, out, _ = _run(capsys, ["go", "--config", str(cfg)])
    assert rc == 0 and json.loads(out)["lr"] == 0.25
    cfg = _cfg(tmp_path, "[deep]\nsize = 4.5\n")
    rc, out, _ = _run(capsys, ["grp", "deep", "--config", str(cfg)])
    assert rc == 0 and json.loads(out) == {"size": 4.5}


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("stepz = 3\n", "unknown key 'stepz' for `go`"),
        ('steps = "many"\n', "key 'steps' for `go`"),
        ("steps = [1, 2]\n", "takes one value"),
        ("steps = \n", "not valid TOML"),
    ],
)
def test_config_errors_are_one_line_exit_2(tmp_path, capsys, text, needle):
    cfg = _cfg(tmp_path, text)
    rc, out, err = _run(capsys, ["go", "--out", "o", "--config", str(cfg)])
    assert rc == 2
    assert needle in err and str(cfg) in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_config_missing_file(tmp_path, capsys):
    rc, _, err = _run(capsys, ["go", "--config", str(tmp_path / "nope.toml")])
    assert rc == 2 and "no such file" in err and len(err.strip().splitlines()) == 1
    rc, _, err = _run(capsys, ["go", "--config"])
    assert rc == 2 and "needs a FILE.toml" in err


def test_real_commands_accept_config(tmp_path):
    """Every registered command mirrors its options: an unknown key names the real command's options."""
    from joulepath.cli import _register
    from joulepath.cli.config import param_keys, resolve_command

    _register()
    root = typer.main.get_command(real_app)
    names = root.list_commands(None)
    assert {"collect", "train"} <= set(names)
    for name in names:
        (_, _), (n, cmd) = resolve_command(root, [name])[:2]
        assert n == name
        assert "help" not in param_keys(cmd)
    cfg = _cfg(tmp_path, "epochz = 3\n")
    proc = subprocess.run([*JOULEPATH, "train", "--config", str(cfg)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "unknown key 'epochz' for `train`" in proc.stderr and "epochs" in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    proc = subprocess.run([*JOULEPATH, "train", "--help"], capture_output=True, text=True, timeout=60,
                          env={**os.environ, "COLUMNS": "200"})
    assert proc.returncode == 0 and "--config" in proc.stdout


def test_version():
    proc = subprocess.run([*JOULEPATH, "--version"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == f"joulepath {__version__}"


def test_shell_completion_script_and_completions():
    # The option detects the user's shell from the parent processes (shellingham): run it from bash, as a user would.
    line = shlex.join([*JOULEPATH, "--show-completion"]) + "; exit $?"  # '; exit' keeps bash from exec-ing it
    proc = subprocess.run(["bash", "-c", line], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0
    assert "complete" in proc.stdout and "_JOULEPATH_COMPLETE" in proc.stdout.upper()
    # What the installed script asks for: the command names completing "tr"
    env = {**os.environ, "_JOULEPATH_COMPLETE": "complete_bash", "COMP_WORDS": "joulepath tr", "COMP_CWORD": "1"}
    proc = subprocess.run([*JOULEPATH], capture_output=True, text=True, timeout=60, env=env)
    assert proc.returncode == 0 and "train" in proc.stdout.split()


def test_config_reaches_a_real_command(tmp_path, capsys):
    """A Path option and a comma list from TOML reach `joulepath demo` (which then rejects the missing file)."""
    cfg = _cfg(tmp_path, f'terrain = "{tmp_path / "survey.tif"}"\nmodels = "ramp,sim"\nproblems = 2\n')
    rc = run(["demo", "--config", str(cfg), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "--terrain" in err and "survey.tif: no such file" in err
    cfg = _cfg(tmp_path, "[demo]\nproblems = 0\n[plan]\nmax-nodes = 5\n")
    rc = run(["demo", "--config", str(cfg)])
    assert rc == 2 and "--problems must be ≥ 1, got 0" in capsys.readouterr().err
