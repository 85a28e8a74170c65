"""`joulepath reproduce`: stage stamps (skip when valid, rerun when not, reset on a new configuration), the CLI's
input checks, and (slow) the whole pipeline at the hidden ``tiny`` scale, interrupted and resumed."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from joulepath.cli import run
from joulepath.evaluation.reproduce import SCALES, Runner, datasets_of, stage_valid


def _runner(tmp_path: Path, resume: bool = True) -> tuple[Runner, list[str]]:
    log: list[str] = []
    return Runner(tmp_path, resume, log.append), log


def test_stage_skipped_when_valid_and_rerun_when_output_changes(tmp_path):
    calls = []

    def make(text: str = "abc") -> None:
        calls.append(text)
        (tmp_path / "a.txt").write_text(text)

    r, log = _runner(tmp_path)
    r.stage("s", {"n": 1}, [tmp_path / "a.txt"], make)
    assert calls == ["abc"] and stage_valid(tmp_path, "s", {"n": 1}, [tmp_path / "a.txt"])
    r.stage("s", {"n": 1}, [tmp_path / "a.txt"], make)
    assert calls == ["abc"] and log[-1] == "[skip] s: done and valid"
    # a truncated output (size differs from the stamp) is not valid: the stage runs again
    (tmp_path / "a.txt").write_text("a")
    assert not stage_valid(tmp_path, "s", {"n": 1}, [tmp_path / "a.txt"])
    r.stage("s", {"n": 1}, [tmp_path / "a.txt"], make)
    assert calls == ["abc", "abc"]
    # another configuration is not valid either
    r.stage("s", {"n": 2}, [tmp_path / "a.txt"], make)
    assert len(calls) == 3
    # a missing output
    (tmp_path / "a.txt").unlink()
    assert not stage_valid(tmp_path, "s", {"n": 2}, [tmp_path / "a.txt"])


def test_interrupted_stage_keeps_partial_work_for_the_same_configuration(tmp_path):
    d = tmp_path / "parts"

    def interrupted() -> None:
        d.mkdir(exist_ok=True)
        (d / "part-0").write_text("done")
        raise KeyboardInterrupt

    def resumable() -> None:  # like collect(resume=True): keeps the parts already there
        d.mkdir(exist_ok=True)
        kept = sorted(p.name for p in d.iterdir())
        (d / "kept.json").write_text(json.dumps(kept))
        (d / "part-1").write_text("done")

    r, log = _runner(tmp_path)
    with pytest.raises(KeyboardInterrupt):
        r.stage("c", {"n": 2}, [d], interrupted)
    assert not stage_valid(tmp_path, "c", {"n": 2}, [d])  # no stamp: not done
    r.stage("c", {"n": 2}, [d], resumable)
    assert json.loads((d / "kept.json").read_text()) == ["part-0"]
    # interrupted again under another configuration: its partial outputs are removed before rerunning
    with pytest.raises(KeyboardInterrupt):
        r.stage("c", {"n": 3}, [d], interrupted)
    r.stage("c", {"n": 4}, [d], resumable)
    assert json.loads((d / "kept.json").read_text()) == []
    assert any(m.startswith("[reset] c") for m in log)


def test_paper_scale_sizes():
    """The paper's sizes (its Table I sample counts and Table II problem count)."""
    paper = SCALES["paper"]
    sets = {name: n for name, _, _, n in datasets_of(paper)}
    assert sum(n for name, n in sets.items() if name.startswith("met")) == 107_606
    assert sets["ramps"] == 1881 and sets["seeker"] == 33_673 and sets["utias"] == 11_668
    assert sets["quarry"] == 4699 and sets["gravelpit"] == 790
    assert paper.problems == 259
    seeds = {name: s for name, _, s, _ in datasets_of(paper)}
    train_seeds = {s for name, s in seeds.items() if name.startswith("met")}
    assert train_seeds.isdisjoint({s for name, s in seeds.items() if not name.startswith("met")})


def test_cli_checks(tmp_path, capsys):
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "x").write_text("1")
    for argv, needle in [
        (["reproduce", "--out", str(tmp_path / "busy")], "not empty: pass --resume"),
        (["reproduce", "--out", str(tmp_path / "o"), "--scale", "huge"], "--scale must be one of small, paper"),
        (["reproduce", "--out", str(tmp_path / "o"), "--backend", "slurm"], "--backend must be local or ray"),
    ]:
        rc = run(argv)
        _, err = capsys.readouterr()
        assert rc == 2 and needle in err and "Traceback" not in err, err
        assert len(err.strip().splitlines()) == 1


def test_a_locked_or_damaged_output_is_one_line_and_untouched(tmp_path, capsys):
    from joulepath.fileio import DirectoryLock

    out = tmp_path / "run"
    with DirectoryLock(out):  # another reproduce still running there
        rc = run(["reproduce", "--out", str(out), "--resume"])
        _, err = capsys.readouterr()
        assert rc == 2 and "in use by another joulepath run" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in out.iterdir()) == [".joulepath.lock"]  # no reproduce.json, no stage begun
    (out / "reproduce.json").write_text('{"scale": {"name": "tin')  # killed mid-write by an older version
    rc = run(["reproduce", "--out", str(out), "--resume"])
    _, err = capsys.readouterr()
    assert rc == 2 and "reproduce.json is damaged" in err and "Traceback" not in err
    assert (out / "reproduce.json").read_text() == '{"scale": {"name": "tin'


@pytest.mark.slow
def test_tiny_reproduction_end_to_end_and_resume(tmp_path, capsys):
    out = tmp_path / "rep"
    rc = run(["reproduce", "--scale", "tiny", "--out", str(out)])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    for f in ("REPRODUCTION.md", "report/report.html", "table1/table1.json", "table2/table2.json",
              "models/conv1d.ckpt", "models/conv1d-25.ckpt", "models/ramp.json"):
        assert (out / f).is_file(), f
    t1 = json.loads((out / "table1" / "table1.json").read_text())
    assert "ramps" in t1["datasets"] and set(t1["datasets"]["ramps"]["models"]) == {"conv1d", "ramp", "conv1d-25"}
    stamps = {p.stem for p in (out / "stamps").glob("*.json")}
    assert {"terrains", "collect-met-0", "train-100", "train-25", "fit-ramp", "table1", "table2", "report"} <= stamps
    # resume: nothing to do
    rc = run(["reproduce", "--scale", "tiny", "--out", str(out), "--resume"])
    text = " ".join(capsys.readouterr().out.split())
    assert rc == 0 and "[run]" not in text and text.count("[skip]") == len(stamps)
    # a damaged model file: only the stages that depend on it run again
    ck = out / "models" / "conv1d-25.ckpt"
    ck.write_bytes(ck.read_bytes()[:100])
    rc = run(["reproduce", "--scale", "tiny", "--out", str(out), "--resume"])
    text = " ".join(capsys.readouterr().out.split())
    assert rc == 0 and "[run] train-25" in text and "[run] collect" not in text and "[skip] train-100" in text
