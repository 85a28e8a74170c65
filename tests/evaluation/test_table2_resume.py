"""`run_table2` loses nothing and mixes nothing: one atomic JSON file per problem and model, ``--resume`` refuses
other settings (touching nothing), damaged result files are recomputed, a lock per output directory, and a
``benchmark-planner`` killed at random moments resumes to the uninterrupted table."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from joulepath.errors import JoulepathError
from joulepath.evaluation.table2 import TIMING_KEYS, run_table2
from joulepath.fileio import DirectoryLock, OutputError


@pytest.fixture(scope="module")
def bench(ramp_bench):
    """A 10 m map rising 5° towards +x and a hand-made RampModel saved as a file (conftest.ramp_bench)."""
    terrain, _, constants = ramp_bench
    return terrain, constants


def _kw(constants: Path, **over):
    kw = {"problems": 3, "seed": 3, "min_distance": 3.0, "max_distance": 4.0, "heuristic_constants": constants,
          "verify": False, "max_nodes": 5000}
    kw.update(over)
    return kw


def _snapshot(root: Path) -> dict[str, tuple[bytes, int]]:
    """{relative path: (bytes, mtime_ns)} of every file under ``root``."""
    return {str(p.relative_to(root)): (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(root.rglob("*"))
            if p.is_file()}


def _untimed(doc: dict) -> dict:
    """A ``table2.json`` document without its wall-clock fields."""
    doc = json.loads(json.dumps(doc))
    for t in [doc, doc.get("wider") or {}]:
        for r in t.get("rows", []):
            for k in TIMING_KEYS:
                r.pop(k, None)
    return doc


@pytest.fixture(scope="module")
def finished(bench, tmp_path_factory):
    """One uninterrupted run: (out dir, its table2.json without timings)."""
    terrain, ramp = bench
    out = tmp_path_factory.mktemp("finished")
    run_table2([terrain], {"ramp": str(ramp)}, out, **_kw(ramp))
    return out, _untimed(json.loads((out / "table2.json").read_text()))


@pytest.mark.parametrize(("change", "named"), [
    ({"weight": 1.5}, "weight: 1.0 there, 1.5 now"),
    ({"max_nodes": 4000}, "max_nodes: 5000 there, 4000 now"),
    ({"heuristic": "zero"}, "heuristic: \"paper\" there, \"zero\" now"),
    ({"mode": "lattice"}, "mode: \"hybrid\" there, \"lattice\" now"),
    ({"seed": 4}, "seed: 3 there, 4 now"),
    ({"problems": 4}, "problems: 3 there, 4 now"),
    ({"max_reopen": None}, "max_reopen: 2 there, -1 now"),
    ({"max_distance": 5.0}, "max_distance: 4.0 there, 5.0 now"),
    ({"verify": True}, "verify: false there, true now"),
])
def test_resume_refuses_other_settings_and_touches_nothing(bench, finished, change, named):
    terrain, ramp = bench
    out, _ = finished
    before = _snapshot(out)
    with pytest.raises(JoulepathError) as exc:
        run_table2([terrain], {"ramp": str(ramp)}, out, resume=True, **_kw(ramp, **change))
    msg = str(exc.value)
    assert "\n" not in msg and named in msg and str(out) in msg
    assert _snapshot(out) == before  # not a byte, not a timestamp changed


def test_resume_refuses_another_grid_terrain_model_or_constants(bench, finished, tmp_path):
    from joulepath.lattice import StateGrid

    terrain, ramp = bench
    out, _ = finished
    before = _snapshot(out)

    def refused(terrains, models, **over) -> str:
        with pytest.raises(JoulepathError) as exc:
            run_table2(terrains, models, out, resume=True, **_kw(ramp, **over))
        assert _snapshot(out) == before
        return str(exc.value)

    assert "cell: 0.5 there, 0.25 now" in refused([terrain], {"ramp": str(ramp)},
                                                  grid=StateGrid(cell=0.25, heading_bins=16))
    from joulepath.models import load_model

    assert f"model ramp: {ramp} there, joulepath.models.ramp.RampModel now" in refused(
        [terrain], {"ramp": load_model(ramp)})  # the same label for another model
    # the same file names with other contents: a terrain file edited in place, a model file refitted
    edited = tmp_path / terrain.name
    edited.write_bytes(terrain.read_bytes())
    assert f"terrain 0: {terrain} there, {edited} now" in refused([edited], {"ramp": str(ramp)})
    saved_terrain, saved_ramp = terrain.read_bytes(), ramp.read_bytes()
    try:
        from joulepath.terrain import io

        hm = io.read(terrain)
        io.write(type(hm)(hm.z * 1.01, hm.resolution, hm.origin), terrain)
        assert f"terrain 0 ({terrain}): its content changed" in refused([terrain], {"ramp": str(ramp)})
        terrain.write_bytes(saved_terrain)
        doc = json.loads(saved_ramp)
        ramp.write_text(json.dumps(doc, indent=2))  # the same numbers, other bytes: a refit would differ more
        # (the file is both the model and the heuristic constants: the constants come first)
        assert f"heuristic_constants ({ramp}): its file changed" in refused([terrain], {"ramp": str(ramp)})
        ramp.write_bytes(saved_ramp)
        other = tmp_path / "refit.json"  # the same label, another model file
        other.write_bytes(saved_ramp)
        assert f"model ramp: {ramp} there, {other} now" in refused([terrain], {"ramp": str(other)})
    finally:
        terrain.write_bytes(saved_terrain)
        ramp.write_bytes(saved_ramp)


def test_models_can_be_added_one_run_at_a_time(bench, finished, tmp_path):
    """As docs/reproduce.md runs Table II: ``--models sim``, then ``ramp``, then all, each with ``--resume``."""
    import shutil

    from joulepath.evaluation.table2 import settings_difference

    terrain, ramp = bench
    out = tmp_path / "grown"
    shutil.copytree(finished[0], out)
    calls = []
    kw = _kw(ramp, progress=lambda *a: calls.append(a))
    run_table2([terrain], {"other": str(ramp)}, out, resume=True, **kw)  # a second model into the same --out
    assert [c[2] for c in calls] == ["p000 other", "p001 other", "p002 other", ""]
    assert list(json.loads((out / "settings.json").read_text())["models"]) == ["ramp", "other"]
    calls.clear()
    both = run_table2([terrain], {"ramp": str(ramp), "other": str(ramp)}, out, resume=True, **kw)
    assert [c[2] for c in calls] == [""]  # nothing left to run: each model's results were kept
    for key in ("predicted_energy", "nodes_expanded", "solved"):  # the same model under two labels
        assert both.row("ramp")[key] == both.row("other")[key]
    assert _untimed({"rows": [both.row("ramp")]})["rows"][0] == _untimed(finished[1])["rows"][0]
    # sim's subset and budget are its own settings: compared only for sim
    sim = {"identity": {"name": "sim"}, "sim_subset": None, "sim_max_nodes": None}
    assert settings_difference({"models": {"sim": sim}}, {"models": {"sim": {**sim, "sim_subset": 1}}}) == \
        "model sim: sim_subset: null there, 1 now"
    assert settings_difference({"models": {"sim": sim}}, {"models": {"ramp": {"identity": None}}}) is None


def test_resume_without_settings_file_checks_the_results_own_record(bench, finished, tmp_path):
    import shutil

    terrain, ramp = bench
    out = tmp_path / "old"
    shutil.copytree(finished[0], out)
    (out / "settings.json").unlink()  # as a run of an older version left it, or a user deleted it
    before = _snapshot(out)
    with pytest.raises(JoulepathError, match="weight: 1.0 there, 2.0 now"):
        run_table2([terrain], {"ramp": str(ramp)}, out, resume=True, **_kw(ramp, weight=2.0))
    assert _snapshot(out) == before


@pytest.mark.parametrize("edited", ['{"terrains": [1, 2], "models": ["x"]}', '{"models": {"ramp": 3}}', "[1, 2]",
                                    '{"weight": "heavy"}', "{not json"])
def test_a_hand_edited_settings_file_is_one_line_or_ignored(bench, finished, tmp_path, edited):
    import shutil

    terrain, ramp = bench
    out = tmp_path / "edited"
    shutil.copytree(finished[0], out)
    (out / "settings.json").write_text(edited)
    before = _snapshot(out)
    try:
        run_table2([terrain], {"ramp": str(ramp)}, out, resume=True, **_kw(ramp))
    except JoulepathError as exc:  # a structure that is not this run's: refused, nothing touched
        assert "\n" not in str(exc) and "other settings than the run there" in str(exc)
        assert _snapshot(out) == before
    else:  # not a settings document at all: the results' own record decides, and they match
        assert edited in ("[1, 2]", "{not json") and json.loads((out / "settings.json").read_text())["seed"] == 3
        assert _untimed(json.loads((out / "table2.json").read_text())) == finished[1]


@pytest.mark.parametrize("damage", ["truncated", "not json", "wrong keys", "other problem", "empty"])
def test_a_damaged_result_file_is_recomputed(bench, finished, tmp_path, damage):
    import shutil

    terrain, ramp = bench
    out = tmp_path / "damaged"
    shutil.copytree(finished[0], out)
    victim = out / "results" / "p001-ramp.json"
    good = victim.read_text()
    victim.write_text({"truncated": good[: len(good) // 2], "not json": "<html>oops</html>",
                       "wrong keys": json.dumps({"model": "ramp", "problem": "p001"}),
                       "other problem": good.replace('"problem": "p001"', '"problem": "p002"'),
                       "empty": ""}[damage])
    untouched = (out / "results" / "p000-ramp.json").read_bytes()
    calls = []
    run_table2([terrain], {"ramp": str(ramp)}, out, resume=True, **_kw(ramp, progress=lambda *a: calls.append(a)))
    assert [c[2] for c in calls] == ["p001 ramp", ""]  # only the damaged one ran again
    assert json.loads(victim.read_text())["problem"] == "p001"
    assert (out / "results" / "p000-ramp.json").read_bytes() == untouched
    assert _untimed(json.loads((out / "table2.json").read_text())) == finished[1]


def test_problems_file_damaged_or_edited_by_hand(bench, finished, tmp_path):
    import shutil

    terrain, ramp = bench
    out = tmp_path / "edited"
    shutil.copytree(finished[0], out)
    ppath = out / "problems.json"
    good = ppath.read_text()
    calls = []
    kw = _kw(ramp, progress=lambda *a: calls.append(a))
    # truncated: the same settings draw the same problems again; every result is kept
    ppath.write_text(good[: len(good) // 3])
    run_table2([terrain], {"ramp": str(ramp)}, out, resume=True, **kw)
    assert ppath.read_text() == good and [c[2] for c in calls] == ["drawing problems", ""]
    # one goal moved by hand: that problem's old answer is not kept
    doc = json.loads(good)
    doc["problems"][1]["goal"][0] -= 0.5
    ppath.write_text(json.dumps(doc))
    calls.clear()
    run_table2([terrain], {"ramp": str(ramp)}, out, resume=True, **kw)
    assert [c[2] for c in calls] == ["p001 ramp", ""]
    assert json.loads((out / "results" / "p001-ramp.json").read_text())["goal"] == doc["problems"][1]["goal"]
    # no settings.json and no results, only problems.json drawn with another seed: refused, nothing touched
    (out / "settings.json").unlink()
    shutil.rmtree(out / "results")
    before = _snapshot(out)
    with pytest.raises(JoulepathError, match="made with other terrains/problems/seed"):
        run_table2([terrain], {"ramp": str(ramp)}, out, resume=True, **_kw(ramp, seed=9))
    assert _snapshot(out) == before


def test_a_write_failing_part_way_keeps_earlier_results_and_resumes(bench, finished, tmp_path, monkeypatch):
    import joulepath.evaluation.table2 as t2
    from joulepath.fileio import atomic_path

    terrain, ramp = bench
    out = tmp_path / "full-disk"
    real = t2.write_text
    written = []

    def disk_fills(path, text, encoding="utf-8"):
        if len(written) == 2:  # the third result: half of it reaches the disk, then ENOSPC
            with atomic_path(path) as tmp, open(tmp, "w") as f:
                f.write(text[: len(text) // 2])
                raise OSError(errno.ENOSPC, "No space left on device")
        written.append(path)
        return real(path, text, encoding)

    monkeypatch.setattr(t2, "write_text", disk_fills)
    with pytest.raises(OutputError, match="no space left"):
        run_table2([terrain], {"ramp": str(ramp)}, out, **_kw(ramp))
    monkeypatch.undo()
    names = sorted(p.name for p in (out / "results").iterdir())
    assert names == ["p000-ramp.json", "p001-ramp.json"]  # no half-written p002, no temporary left
    assert not [p for p in out.rglob("*.tmp")]
    calls = []
    run_table2([terrain], {"ramp": str(ramp)}, out, resume=True, **_kw(ramp, progress=lambda *a: calls.append(a)))
    assert [c[2] for c in calls] == ["p002 ramp", ""]
    assert _untimed(json.loads((out / "table2.json").read_text())) == finished[1]


def test_output_directory_is_locked_and_checked(bench, tmp_path):
    terrain, ramp = bench
    out = tmp_path / "locked"
    with DirectoryLock(out), pytest.raises(OutputError, match="in use by another joulepath run"):
        run_table2([terrain], {"ramp": str(ramp)}, out, **_kw(ramp))
    assert not (out / "results").exists()
    afile = tmp_path / "a-file"
    afile.write_text("x")
    with pytest.raises(OutputError, match="not a directory"):
        run_table2([terrain], {"ramp": str(ramp)}, afile, **_kw(ramp))
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        try:
            with pytest.raises(OutputError, match="not writable"):
                run_table2([terrain], {"ramp": str(ramp)}, ro / "out", **_kw(ramp))
        finally:
            ro.chmod(0o700)


# --------------------------------------------------------------------------------------------------- kill -9

KILLS = 3
"""Kills per kill test: one right after the first result file lands, the rest at random moments (each costs one
CLI start, ~1.5 s here)."""


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-c", "from joulepath.cli import main; main()", *args]


def _env() -> dict[str, str]:
    src = str(Path(__file__).resolve().parents[2] / "src")
    return {**os.environ, "PYTHONPATH": src + os.pathsep + os.environ.get("PYTHONPATH", "")}


def test_benchmark_planner_killed_at_random_moments_resumes_to_the_same_table(tmp_path):
    from joulepath.terrain import families, io

    terrain = io.write(families.generate("met", size=8.0, resolution=0.125, seed=1), tmp_path / "met.npz")
    args = ["benchmark-planner", "--terrain", str(terrain), "--problems", "3", "--models", "ramp", "--no-verify",
            "--min-distance", "2", "--max-distance", "4", "--max-nodes", "3000", "--seed", "5"]
    ref = tmp_path / "ref"
    t0 = time.perf_counter()
    done = subprocess.run(_cli(*args, "--out", str(ref)), capture_output=True, text=True, timeout=120, env=_env())
    full_s = time.perf_counter() - t0
    assert done.returncode == 0, done.stderr
    out = tmp_path / "killed"
    rng = np.random.default_rng(15)
    killed, mid_run = 0, 0
    # the first run dies right after its first result file lands (mid-way for sure), the others at random moments
    for moment in [None, *rng.uniform(0.3 * full_s, 1.1 * full_s, KILLS - 1)]:
        proc = subprocess.Popen(_cli(*args, "--out", str(out), "--resume"), stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, env=_env())
        try:
            if moment is None:
                while proc.poll() is None and not list((out / "results").glob("*.json")):
                    time.sleep(0.005)
                raise subprocess.TimeoutExpired(proc.args, 0)
            proc.wait(timeout=moment)
        except subprocess.TimeoutExpired:
            proc.kill()  # SIGKILL: no cleanup runs
            proc.wait()
            if proc.returncode == -9:
                killed += 1
                mid_run += 0 < len(list((out / "results").glob("*.json"))) < 3
    again = subprocess.run(_cli(*args, "--out", str(out), "--resume"), capture_output=True, text=True, timeout=120,
                           env=_env())
    assert again.returncode == 0, again.stderr
    assert _untimed(json.loads((out / "table2.json").read_text())) == _untimed(
        json.loads((ref / "table2.json").read_text()))
    for f in sorted((ref / "results").glob("*.json")):  # every result: the same path, energies and counts
        a, b = json.loads(f.read_text()), json.loads((out / "results" / f.name).read_text())
        a, b = ({k: v for k, v in d.items() if not k.endswith("_time_s")} for d in (a, b))
        assert a == b and a["found"], f.name
    assert killed >= 1 and mid_run >= 1  # runs died with some results written and some not
    before = _snapshot(out)
    other = subprocess.run(_cli(*args, "--out", str(out), "--resume", "--weight", "2"), capture_output=True,
                           text=True, timeout=120, env=_env())
    assert other.returncode == 2 and "weight: 12.0 there, 2.0 now" in other.stderr
    assert len(other.stderr.strip().splitlines()) <= 2 and "Traceback" not in other.stderr  # one (wrapped) line
    assert _snapshot(out) == before
