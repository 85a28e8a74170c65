"""Every result the evaluation writes is replaced atomically, and an unwritable output is one `OutputError` line.

A write is failed part-way by making the k-th fsync of a data file raise ENOSPC (the data is in the temporary
file, not yet renamed), or by a matplotlib ``savefig`` that dies half-way through its PNG. The files written
before the fault hold the new results, the rest hold the old ones byte for byte, and no temporary is left.
"""

from __future__ import annotations

import errno
import json
import os
import stat
from pathlib import Path

import numpy as np
import pytest

import joulepath.fileio as fileio
from joulepath.evaluation.report import write_report
from joulepath.evaluation.table1 import DatasetResult, Table1
from joulepath.fileio import OutputError
from joulepath.metrics import energy_metrics
from joulepath.models.base import EnergyPrediction
from joulepath.terrain import HeightMap


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _fail_fsync_of_file(monkeypatch, k: int) -> list[int]:
    """Make the k-th (1-based) fsync of a regular file raise ENOSPC; returns the running count."""
    real = os.fsync
    count = [0]

    def fsync(fd: int) -> None:
        if stat.S_ISREG(os.fstat(fd).st_mode):
            count[0] += 1
            if count[0] == k:
                raise OSError(errno.ENOSPC, "No space left on device")
        real(fd)

    monkeypatch.setattr(fileio.os, "fsync", fsync)
    return count


def _map() -> HeightMap:
    x = np.arange(81) * 0.125
    xx, yy = np.meshgrid(x, x)
    return HeightMap(0.2 * np.sin(xx / 2.0) + 0.05 * yy, 0.125, (0.0, 0.0))


def _plans(scale: float) -> list[dict]:
    from joulepath.lattice import Lattice

    lat = Lattice()
    poses = [np.array([2.0, 2.0, 0.0])]
    for p in (4, 4, 5):
        poses.append(lat.end_poses(poses[-1][None], np.array([p]))[0])
    edges = [{"energy_consumed": scale * (10.0 + i), "energy_recovered": 1.0, "real_energy_consumed": 12.0 + i,
              "real_energy_recovered": 1.0} for i in range(3)]
    return [{"model": m, "found": True, "poses": np.array(poses).tolist(), "primitives": [4, 4, 5], "edges": edges,
             "nodes_expanded": 30, "node_time_s": 0.002, "total_time_s": 0.1, "start": [2.0, 2.0, 0.0],
             "goal": poses[-1][:2].tolist()} for m in ("conv1d", "ramp")]


REPORT_ORDER = ["paths.png", "energy.png", "report.md", "report.html", "report.json"]


@pytest.mark.parametrize("k", range(1, len(REPORT_ORDER) + 1))
def test_report_fails_part_way_and_keeps_the_old_files(tmp_path, monkeypatch, k):
    hm = _map()
    write_report(tmp_path, hm, _plans(1.0), title="first")
    old = _files(tmp_path)
    assert sorted(old) == sorted(REPORT_ORDER)
    _fail_fsync_of_file(monkeypatch, k)
    with pytest.raises(OutputError, match="no space left on the device; nothing was overwritten"):
        write_report(tmp_path, hm, _plans(2.0), title="second")
    new = _files(tmp_path)
    assert sorted(new) == sorted(REPORT_ORDER)  # no temporary left behind
    for i, name in enumerate(REPORT_ORDER):
        assert (new[name] != old[name]) == (i < k - 1), name  # written before the fault: new; from it on: old
    assert json.loads(new["report.json"])["title"] == ("second" if k > 5 else "first")


def test_a_figure_dying_half_way_keeps_the_old_png(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from joulepath.evaluation.figures import plot_terrain

    png = plot_terrain(_map(), tmp_path / "t.png", "before")
    old = png.read_bytes()
    assert old.startswith(b"\x89PNG")
    real = Figure.savefig
    formats = []

    def dies(self, fname, **kw):
        formats.append(kw.get("format"))
        real(self, fname, **kw)
        Path(fname).write_bytes(Path(fname).read_bytes()[:100])
        raise MemoryError("killed half-way")

    monkeypatch.setattr(Figure, "savefig", dies)
    with pytest.raises(MemoryError):
        plot_terrain(_map(), png, "after")
    assert formats == ["png"]  # the temporary's name ends in .tmp: the format is given explicitly
    assert png.read_bytes() == old and sorted(p.name for p in tmp_path.iterdir()) == ["t.png"]


def _table1() -> Table1:
    rng = np.random.default_rng(0)
    tc, tr = rng.uniform(5, 20, 50), rng.uniform(0, 3, 50)
    pc, pr = tc + rng.normal(0, 1, 50), np.abs(tr + rng.normal(0, 0.3, 50))
    d = DatasetResult("met", 50, tc, tr, {"conv1d": EnergyPrediction(pc, pr)},
                      {"conv1d": energy_metrics(tc, tr, pc, pr)})
    return Table1([d])


@pytest.mark.parametrize("k", [1, 2, 3])
def test_table1_write_fails_part_way_and_keeps_the_old_files(tmp_path, monkeypatch, k):
    t = _table1()
    files = t.write(tmp_path)
    assert json.loads(files["json"].read_text())["datasets"]["met"]["samples"] == 50
    old = _files(tmp_path)
    assert sorted(old) == ["plots/met.png", "table1.json", "table1.md"]
    t.datasets[0].samples = 49  # another result: every file changes
    _fail_fsync_of_file(monkeypatch, k)
    with pytest.raises(OutputError):
        t.write(tmp_path)
    new = _files(tmp_path)
    assert sorted(new) == sorted(old)
    for i, name in enumerate(["table1.json", "table1.md", "plots/met.png"]):
        assert (new[name] != old[name]) == (i < k - 1), name


def test_library_writers_refuse_unwritable_outputs_with_one_line(tmp_path):
    afile = tmp_path / "a-file"
    afile.write_text("x")
    from joulepath.evaluation.table2 import table2

    t2 = table2(_plans(1.0))
    for call in (lambda: write_report(afile, _map(), _plans(1.0)), lambda: _table1().write(afile),
                 lambda: _table1().write_json(afile / "t.json"), lambda: _table1().write_markdown(tmp_path),
                 lambda: t2.write(afile)):
        with pytest.raises(OutputError) as exc:
            call()
        assert "\n" not in str(exc.value) and str(tmp_path) in str(exc.value)
    assert afile.read_text() == "x"


def test_reproduce_stamp_is_atomic(tmp_path, monkeypatch):
    from joulepath.evaluation.reproduce import read_stamp, stamp_path, write_stamp

    (tmp_path / "a.txt").write_text("abc")
    write_stamp(tmp_path, "s", {"n": 1}, [tmp_path / "a.txt"], 1.0)
    old = stamp_path(tmp_path, "s").read_bytes()
    _fail_fsync_of_file(monkeypatch, 1)
    with pytest.raises(OutputError):
        write_stamp(tmp_path, "s", {"n": 2}, [tmp_path / "a.txt"], 1.0)
    assert stamp_path(tmp_path, "s").read_bytes() == old and read_stamp(tmp_path, "s")["config"] == {"n": 1}
    assert sorted(p.name for p in (tmp_path / "stamps").iterdir()) == ["s.json"]


def test_plan_out_and_plot_are_replaced_atomically(tmp_path, monkeypatch, capsys):
    """``plan --out plan.json --plot plan.png``: a disk filling up while writing either keeps the previous file,
    and the command answers one line with exit status 2."""
    from joulepath.cli import run
    from joulepath.terrain import io

    terrain = io.write(_map(), tmp_path / "t.npz")
    out, png = tmp_path / "plan.json", tmp_path / "plan.png"
    args = ["plan", "--terrain", str(terrain), "--start", "2,2,0", "--goal", "4,2.5", "--model", "ramp", "--out",
            str(out), "--plot", str(png), "--no-cache"]  # the edge-cost cache would take an fsync
    assert run(args) == 0
    old = _files(tmp_path)
    plan = json.loads(out.read_text())["plans"][0]
    assert plan["found"] and plan["primitives"] and old["plan.png"].startswith(b"\x89PNG")
    capsys.readouterr()
    for k in (1, 2):  # plan.json's fsync, then the PNG's
        count = _fail_fsync_of_file(monkeypatch, k)
        assert run([*args[:6], "4.5,2.5", *args[7:]]) == 2  # another goal: both files would change
        err = capsys.readouterr().err
        assert "no space left on the device; nothing was overwritten" in err and "Traceback" not in err
        assert count[0] == k
        new = _files(tmp_path)
        assert sorted(new) == sorted(old)
        assert new["plan.png"] == old["plan.png"] and (new["plan.json"] != old["plan.json"]) == (k == 2)
        monkeypatch.undo()
        (tmp_path / "plan.json").write_bytes(old["plan.json"])
