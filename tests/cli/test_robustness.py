"""Bad inputs across the CLI (docs/robustness.md): each gets one line on stderr, exit status 2, no traceback.

Rows already covered by other stages' tests are referenced from docs/robustness.md; these are the rest, through
`joulepath.cli.run` (what the console script runs) and, for a few, the installed ``joulepath`` script itself.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from joulepath.cli import run
from joulepath.models.ramp import Heuristic, RampCoefficients, RampModel
from joulepath.terrain import HeightMap, io

EXE = Path(sys.executable).parent / "joulepath"
RES = 0.0625


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("robust")
    model = RampModel()  # steady-state coefficients of the 25 kg rover (a_g = m·g, a_rr = 0.02·m·g)
    model.coef_ = RampCoefficients(a_g=245.25, a_rr=4.905, a_k=0.5, s=2.0)
    model.heuristic_ = Heuristic(G_up=6.13, G_down=1.18, beta=1.90)
    ramp = model.save(d / "ramp.json")
    n = 129
    x = np.arange(n) * RES
    X, Y = np.meshgrid(x, x)
    flat = d / "flat.npz"
    io.write(HeightMap(0.02 * X, RES), flat)
    ring = d / "ring.npz"  # a 0.6 m wall all round (4, 4), 2.3–2.7 m from it
    r = np.hypot(X - 4, Y - 4)
    io.write(HeightMap(np.where((r > 2.3) & (r < 2.7), 0.6, 0.0), RES), ring)
    rng = np.random.default_rng(0)
    spiky = d / "spiky.npz"  # ±20 cm rubble within 1.2 m of (2, 4), smooth elsewhere
    io.write(HeightMap(np.where(np.hypot(X - 2, Y - 4) < 1.2, rng.uniform(-0.2, 0.2, X.shape), 0.0), RES), spiky)
    other = json.loads(ramp.read_text())
    other["spec_hash"] = "0000deadbeef"
    (d / "other-rover.json").write_text(json.dumps(other))
    return {"dir": d, "ramp": ramp, "flat": flat, "ring": ring, "spiky": spiky, "other": d / "other-rover.json"}


def _one_line_2(capsys, argv, *needles):
    rc = run(argv)
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert rc == 2, (argv, out[-500:], err)
    assert len(lines) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def _plan(f, terrain, start="2,4,0", goal="6,4", *extra):
    return ["plan", "--terrain", str(terrain), "--start", start, "--goal", goal, "--model", str(f["ramp"]),
            "--heuristic-constants", str(f["ramp"]), *extra]


def test_plan_missing_terrain(files, capsys):
    _one_line_2(capsys, _plan(files, files["dir"] / "nope.npz"), "nope.npz", "no such file")


def test_plan_truncated_terrain(files, capsys):
    cut = files["dir"] / "cut.npz"
    data = files["flat"].read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    _one_line_2(capsys, _plan(files, cut), "cut.npz")


def test_plan_nan_terrain_points(files, capsys):
    p = files["dir"] / "nan.xyz"
    p.write_text("0 0 0\n1 0 0\n0 1 nan\n1 1 0\n")
    _one_line_2(capsys, _plan(files, p), "nan.xyz", "non-finite")


def test_plan_too_sparse_cloud(files, capsys):
    rng = np.random.default_rng(0)
    p = files["dir"] / "sparse.xyz"
    np.savetxt(p, np.column_stack([rng.uniform(0, 10, 60), rng.uniform(0, 10, 60), rng.uniform(0, 0.1, 60)]))
    _one_line_2(capsys, _plan(files, p), "sparse.xyz", "too sparse")


def test_plan_empty_cloud(files, capsys):
    p = files["dir"] / "empty.ply"
    p.write_text("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\n"
                 "end_header\n")
    _one_line_2(capsys, _plan(files, p), "empty.ply")


def test_plan_untraversable_start(files, capsys):
    _one_line_2(capsys, _plan(files, files["spiky"], "2,4,0", "6.5,4"), "start", "untraversable")


def test_plan_untraversable_goal(files, capsys):
    _one_line_2(capsys, _plan(files, files["spiky"], "6.5,4,3.1416", "2,4"), "goal", "untraversable")


def test_plan_goal_off_map_and_nonfinite_start(files, capsys):
    _one_line_2(capsys, _plan(files, files["flat"], "2,4,0", "60,4"), "goal", "off the map")
    _one_line_2(capsys, _plan(files, files["flat"], "nan,4,0", "6,4"), "start")


def test_plan_unreachable_goal_is_a_result_not_an_error(files, capsys, tmp_path):
    """Walled in: the search ends without a path (budget here; the planner's own test exhausts the graph) and
    says so in plan.json; that is an answer, exit 0."""
    out = tmp_path / "plan.json"
    rc = run(_plan(files, files["ring"], "4,4,0", "7.5,4", "--max-nodes", "150", "--out", str(out)))
    _, err = capsys.readouterr()
    assert rc == 0, err
    entry = json.loads(out.read_text())["plans"][0]
    assert entry["found"] is False and entry["reason"] in ("no_path", "budget_exhausted")
    assert entry["poses"] == [] and entry["predicted_energy"] is None


def test_model_for_another_rover(files, capsys):
    _one_line_2(capsys, ["plan", "--terrain", str(files["flat"]), "--start", "2,4,0", "--goal", "6,4", "--model",
                         str(files["other"])], "other-rover.json", "rover spec 0000deadbeef")


def test_missing_and_corrupt_checkpoints(files, capsys):
    bad = files["dir"] / "corrupt.ckpt"
    bad.write_bytes(b"\x00garbage")
    base = ["plan", "--terrain", str(files["flat"]), "--start", "2,4,0", "--goal", "6,4", "--model"]
    _one_line_2(capsys, [*base, str(bad)], "corrupt.ckpt")
    _one_line_2(capsys, [*base, str(files["dir"] / "gone.ckpt")], "gone.ckpt")
    _one_line_2(capsys, [*base, "conv9d"], "conv9d")
    trunc = files["dir"] / "trunc.json"
    trunc.write_text(files["ramp"].read_text()[:40])
    _one_line_2(capsys, [*base, str(trunc)], "trunc.json", "not valid JSON")


def test_dataset_missing_or_empty(files, capsys, tmp_path):
    (tmp_path / "empty").mkdir()
    _one_line_2(capsys, ["train", "--data", str(tmp_path / "empty"), "--out", str(tmp_path / "m.ckpt")], "empty")
    _one_line_2(capsys, ["fit-ramp", "--data", str(tmp_path / "none"), "--out", str(tmp_path / "r.json")], "none")


def test_collect_missing_terrain(files, capsys, tmp_path):
    _one_line_2(capsys, ["collect", "--terrain", str(tmp_path / "nope.npz"), "--out", str(tmp_path / "c"), "-n",
                         "4", "--seed", "0"], "nope.npz")


def test_demo_and_reproduce_bad_options(files, capsys, tmp_path):
    _one_line_2(capsys, ["demo", "--out", str(tmp_path / "d"), "--problems", "0"], "--problems")
    _one_line_2(capsys, ["demo", "--out", str(tmp_path / "d"), "--models", " , "], "--models")
    _one_line_2(capsys, ["reproduce", "--out", str(tmp_path / "r"), "--workers", "0"], "--workers")


def test_usage_errors_are_one_line(capsys):
    _one_line_2(capsys, ["plan", "--nope"], "--nope")
    _one_line_2(capsys, ["collect", "--trajectories", "many"], "--trajectories")
    _one_line_2(capsys, ["frobnicate"], "frobnicate")


def test_ctrl_c_exits_130_with_one_line(capsys):
    import typer

    toy = typer.Typer()

    @toy.command()
    def slow() -> None:
        raise KeyboardInterrupt

    rc = run([], typer_app=toy)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 130 and len(err) == 1 and err[0].startswith("interrupted")


def test_console_script_prints_no_traceback(files, tmp_path):
    """The installed script, in a fresh process: the same one line and exit 2."""
    exe = [str(EXE)] if EXE.exists() else [sys.executable, "-c", "from joulepath.cli import main; main()"]
    proc = subprocess.run([*exe, "plan", "--terrain", str(files["flat"]), "--start", "2,4,0", "--goal", "6,4",
                           "--model", str(files["other"])], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "other-rover.json" in proc.stderr
