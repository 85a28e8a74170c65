"""Nothing lost in training: atomic model writes, ``train --resume`` bit-identical after interruptions and SIGKILLs,
refusals of a resume that would mix settings, and one run per ``--out`` at a time.

Faults are injected for real: a ``torch.save`` that writes half a file and raises, a full disk (``fsync`` fails),
a ``joulepath train`` subprocess that SIGKILLs itself in the middle of writing its resume file or checkpoint, or is
SIGKILLed from outside at a random moment. "Bit-identical" means every state-dict tensor is ``torch.equal`` and
the loss history is equal, to a run that was never interrupted.
"""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from disk_dataset import write_plane_dataset

from joulepath.cli import run
from joulepath.fileio import OutputError
from joulepath.models import Conv1DEnergyModel, RampModel
from joulepath.models.data import load_dataset
from joulepath.models.ramp import Heuristic, RampCoefficients
from joulepath.models.resume import ResumeError, output_lock, read_resume, resume_path
from joulepath.models.training import train_conv1d

SRC = str(Path(__file__).resolve().parents[2] / "src")
TRAIN = {"epochs": 6, "seed": 2, "batch_size": 16, "learning_rate": 3e-3, "patience": 1, "threads": 1}
"""A tiny run (160 samples, ≤ 6 epochs, about a second): early stopping ends it after epoch 5 and restores the
weights of epoch 4 (asserted in `reference`), so its state is part of what must survive."""
ARGS = ["--epochs", "6", "--seed", "2", "--batch-size", "16", "--lr", "3e-3", "--patience", "1", "--threads", "1"]


@pytest.fixture(scope="module")
def ds(tmp_path_factory) -> Path:
    d = write_plane_dataset(tmp_path_factory.mktemp("resume") / "plane", n=160)
    load_dataset(d)  # writes the feature cache, so subprocesses start training at once
    return d


@pytest.fixture(scope="module")
def reference(ds, tmp_path_factory) -> dict:
    """The uninterrupted run's checkpoint dict."""
    out = tmp_path_factory.mktemp("ref") / "ref.ckpt"
    model = train_conv1d([ds], out, **TRAIN)
    assert (len(model.history_), model.best_epoch_) == (5, 4)  # early stopping did stop it
    return torch.load(out, weights_only=True)


def assert_identical(path: Path, ref: dict) -> int:
    """Assert the checkpoint at ``path`` has ``ref``'s tensors (torch.equal) and history; returns tensors compared."""
    got = torch.load(path, weights_only=True)
    assert got["state_dict"].keys() == ref["state_dict"].keys()
    for k, v in ref["state_dict"].items():
        assert torch.equal(got["state_dict"][k], v), k
    assert got["history"] == ref["history"]
    assert got["metadata"]["best_epoch"] == ref["metadata"]["best_epoch"]
    for k, v in ref["val_split"].items():
        assert torch.equal(got["val_split"][k], v)
    return len(ref["state_dict"])


def _half_then_fail(real_save):
    """A ``torch.save`` that writes the first half of the real bytes to the target, then raises."""

    def save(obj, f, *a, **kw):
        import io

        buf = io.BytesIO()
        real_save(obj, buf)
        Path(f).write_bytes(buf.getvalue()[: len(buf.getvalue()) // 2])
        raise RuntimeError("killed mid-write")

    return save


# ---------------------------------------------------------------------------------------------------- atomicity
def test_a_save_that_fails_part_way_keeps_the_previous_model(tmp_path, monkeypatch, small_models, data):
    model = small_models["conv1d"]
    ckpt = model.save(tmp_path / "m.ckpt")
    before = ckpt.read_bytes()
    monkeypatch.setattr(torch, "save", _half_then_fail(torch.save))
    with pytest.raises(RuntimeError, match="killed mid-write"):
        model.save(ckpt)
    monkeypatch.undo()
    assert ckpt.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["m.ckpt"]
    again = Conv1DEnergyModel.load(ckpt)
    g = data["grids"][:50]
    np.testing.assert_array_equal(again.predict_grids(g).energy_consumed, model.predict_grids(g).energy_consumed)


def test_full_disk_keeps_the_previous_ramp_json_and_onnx(tmp_path, monkeypatch, small_models):
    ramp = RampModel()
    ramp.coef_ = RampCoefficients(a_g=245.25, a_rr=4.905, a_k=0.5, s=2.0)
    ramp.heuristic_ = Heuristic(G_up=6.13, G_down=1.18, beta=1.90)
    rp = ramp.save(tmp_path / "ramp.json")
    op = small_models["conv1d"].export_onnx(tmp_path / "m.onnx")
    old_ramp, old_onnx = rp.read_bytes(), op.read_bytes()

    def no_space(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", no_space)
    ramp.coef_ = RampCoefficients(a_g=1.0, a_rr=1.0, a_k=1.0, s=1.0)
    with pytest.raises(OutputError, match="no space left on the device; nothing was overwritten"):
        ramp.save(rp)
    with pytest.raises(OutputError, match="no space left"):
        small_models["conv1d+"].export_onnx(op)
    monkeypatch.undo()
    assert rp.read_bytes() == old_ramp and op.read_bytes() == old_onnx
    assert RampModel.load(rp).coef_.a_g == 245.25
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.onnx", "ramp.json"]


def test_a_feature_cache_write_that_fails_leaves_no_cache_and_is_redone(tmp_path, monkeypatch):
    d = write_plane_dataset(tmp_path / "plane", n=40, shard_size=16)

    def half(f, **arrays):
        f.write(b"PK\x03\x04 half a zip")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(np, "savez", half)
    first = load_dataset(d)  # the features are computed and returned; the failed cache is not left behind
    assert not list(d.glob("features-*")) and not list(d.glob(".features-*"))
    monkeypatch.undo()
    second = load_dataset(d)
    (cache,) = d.glob("features-*.npz")
    third = load_dataset(d)  # from the cache
    np.testing.assert_array_equal(first.features.grids, second.features.grids)
    np.testing.assert_array_equal(third.features.grids, second.features.grids)
    assert cache.stat().st_size > 1000


# ---------------------------------------------------------------------------------------------------- resume
@pytest.mark.parametrize("stop_in", [1, 3, 5])
def test_interrupted_training_resumes_bit_identical(ds, reference, tmp_path, stop_in):
    """Ctrl-C in epoch 1 (nothing saved yet), 3, 5 (the epoch early stopping ends) → resume → the same model."""
    out = tmp_path / "m.ckpt"

    def interrupt(epoch, tl, vl):
        if epoch == stop_in:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_conv1d([ds], out, callback=interrupt, **TRAIN)
    assert not out.exists()
    rp = resume_path(out)
    assert rp.exists() == (stop_in > 1)
    if stop_in > 1:
        assert read_resume(rp)[1].epoch == stop_in - 1
    seen = []
    model = train_conv1d([ds], out, resume=True, callback=lambda e, tl, vl: seen.append(e), **TRAIN)
    assert model.resumed_ == (stop_in - 1 if stop_in > 1 else None)
    assert seen == list(range(stop_in, len(reference["history"]) + 1))
    assert_identical(out, reference)
    assert not rp.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [".m.ckpt.lock", "m.ckpt"]
    # --resume once more: the finished checkpoint of these settings is kept as it is
    before = out.read_bytes()
    assert train_conv1d([ds], out, resume=True, **TRAIN).resumed_ == "finished"
    assert out.read_bytes() == before


def test_resume_refuses_other_settings_and_a_plain_run_refuses_a_resume_file(ds, tmp_path, capsys):
    out = tmp_path / "m.ckpt"
    base = ["train", "--data", str(ds), "--out", str(out)]

    def stop(epoch, tl, vl):
        if epoch == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_conv1d([ds], out, callback=stop, **TRAIN)
    rp = resume_path(out)
    saved = rp.read_bytes()
    cases = [
        (ARGS, f"{rp} holds an interrupted training run: pass --resume to continue it, or remove it to start over"),
        ([*ARGS[:3], "3", *ARGS[4:], "--resume"], "--seed 2 then, 3 now"),
        ([*ARGS[:7], "0.01", *ARGS[8:], "--resume"], "--lr 0.003 then, 0.01 now"),
        ([*ARGS[:1], "9", *ARGS[2:], "--variant", "conv1d+", "--resume"], "--variant 'conv1d' then, 'conv1d+' now"),
    ]
    for extra, needle in cases:
        assert run([*base, *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and needle in err and "Traceback" not in err, err
    assert "--epochs 6 then, 9 now" in err
    # other data (same directory name, one sample fewer): refused after reading it, naming the data
    other = write_plane_dataset(tmp_path / "x" / ds.name, n=159)
    with pytest.raises(ResumeError, match=r"--data \(samples\) 160 then, 159 now; --data \(content\) differs"):
        train_conv1d([other], out, resume=True, **TRAIN)
    assert rp.read_bytes() == saved and not out.exists()  # nothing was touched
    blob = torch.load(rp, weights_only=True)
    del blob["state"]["net"]["fc2.bias"]  # a hand-edited resume file: one tensor short
    torch.save(blob, rp)
    assert run([*base, *ARGS, "--resume"]) == 2
    err = capsys.readouterr().err
    assert "the saved training state does not fit this model (RuntimeError" in err and err.count("\n") == 1, err
    rp.write_bytes(saved[: len(saved) // 3])  # a truncated resume file
    assert run([*base, *ARGS, "--resume"]) == 2
    err = capsys.readouterr().err
    assert "not a readable resume file" in err and "remove it to start over" in err and err.count("\n") == 1


def test_ctrl_c_says_how_to_resume_and_resume_finishes_the_same_model(ds, reference, tmp_path, capsys, monkeypatch):
    import joulepath.models.training as training

    out = tmp_path / "m.ckpt"
    real = training.write_resume

    def write_then_interrupt(path, settings, state):
        real(path, settings, state)
        if state.epoch == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(training, "write_resume", write_then_interrupt)
    assert run(["train", "--data", str(ds), "--out", str(out), *ARGS]) == 130
    err = capsys.readouterr().err
    assert (f"interrupted: the finished epochs are saved in {resume_path(out)}; continue with the same options "
            "and --resume") in " ".join(err.split())
    monkeypatch.undo()
    assert run(["train", "--data", str(ds), "--out", str(out), *ARGS, "--resume"]) == 0
    assert "resumed after epoch 2" in capsys.readouterr().out
    assert_identical(out, reference)
    before = out.read_bytes()
    assert run(["train", "--data", str(ds), "--out", str(out), *ARGS, "--resume"]) == 0
    assert "is already trained with these settings; nothing to do" in " ".join(capsys.readouterr().out.split())
    assert out.read_bytes() == before


# ---------------------------------------------------------------------------------------------------- kills
KILLER = textwrap.dedent("""
    import os, signal, sys, torch
    k = int(os.environ["KILL_AT_SAVE"]); n = [0]; real = torch.save
    def save(obj, f, *a, **kw):
        n[0] += 1
        if n[0] == k:  # write half the file, then die as kill -9 would: mid-write
            import io
            buf = io.BytesIO(); real(obj, buf)
            with open(f, "wb") as fh:
                fh.write(buf.getvalue()[: len(buf.getvalue()) // 2]); fh.flush()
            os.kill(os.getpid(), signal.SIGKILL)
        return real(obj, f, *a, **kw)
    torch.save = save
    from joulepath.cli import main
    main()
""")


def _train_cmd(ds: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-c", KILLER, "train", "--data", str(ds), "--out", str(out), *ARGS, *extra]


def _env(kill_at: int = 0) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": SRC, "KILL_AT_SAVE": str(kill_at)}


@pytest.mark.parametrize("kill_at", [pytest.param(2, marks=pytest.mark.slow), 6])
def test_sigkill_during_a_save_then_resume_is_bit_identical(ds, reference, tmp_path, kill_at):
    """SIGKILL in the middle of writing the epoch-2 resume file (save 2), or the checkpoint (save 6, after the 5
    epochs' resume files; the last of them records that early stopping ended the run)."""
    out = tmp_path / "m.ckpt"
    p = subprocess.run(_train_cmd(ds, out), env=_env(kill_at), capture_output=True, text=True, timeout=120)
    assert p.returncode == -signal.SIGKILL, p.stderr[-2000:]
    assert not out.exists()  # the half-written file is a temporary, never the checkpoint
    assert list(tmp_path.glob(".m.ckpt*.tmp"))  # ... which the kill left behind
    assert read_resume(resume_path(out))[1].epoch == kill_at - 1
    assert run(["train", "--data", str(ds), "--out", str(out), *ARGS, "--resume"]) == 0
    assert_identical(out, reference)
    assert not resume_path(out).exists()


@pytest.mark.slow
def test_sigkill_at_random_moments_then_resume_is_bit_identical(ds, reference, tmp_path):
    """``joulepath train`` SIGKILLed from outside at random moments (hypothesis draws them over the whole run, or
    draws a save to die in the middle of); resumed by a second ``train --resume`` subprocess; compared."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    t0, timing, first = time.perf_counter(), tmp_path / "timing.ckpt", None  # when training starts, and ends
    p = subprocess.Popen(_train_cmd(ds, timing), env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    while p.poll() is None:
        if first is None and resume_path(timing).exists():
            first = time.perf_counter() - t0
        time.sleep(0.005)
    span = time.perf_counter() - t0
    assert p.returncode == 0 and first is not None
    start = 0.7 * first  # kill moments are drawn in [start, span]: the end of start-up, the epochs, the end
    n_saves = len(reference["history"]) + 1
    stats: dict = {"kills": 0, "compared": 0, "landed": []}

    @settings(max_examples=8, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
    @given(st.one_of(st.floats(0.0, 1.0).map(lambda f: ("time", f)),
                     st.integers(1, n_saves).map(lambda k: ("save", k))))
    def check(moment):
        kind, value = moment
        out = tmp_path / f"{kind}-{value}" / "m.ckpt"
        if out.parent.exists():
            return
        out.parent.mkdir()
        if kind == "save":
            p = subprocess.run(_train_cmd(ds, out), env=_env(value), capture_output=True, timeout=120)
            assert p.returncode == -signal.SIGKILL
        else:
            p = subprocess.Popen(_train_cmd(ds, out), env=_env(), stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
            time.sleep(start + value * (span - start))
            p.send_signal(signal.SIGKILL)
            p.wait(timeout=60)
        stats["kills"] += p.returncode == -signal.SIGKILL
        rp = resume_path(out)  # where the kill landed: epochs saved, or the checkpoint already written
        stats["landed"].append("done" if out.exists() else read_resume(rp)[1].epoch if rp.exists() else 0)
        r = subprocess.run(_train_cmd(ds, out, "--resume"), env=_env(), capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr[-2000:]
        assert_identical(out, reference)
        stats["compared"] += 1

    check()
    print(f"kill test: {stats}")
    assert stats["kills"] >= 4 and stats["compared"] >= 6, stats
    assert len({e for e in stats["landed"] if e not in (0, "done")}) >= 2, stats  # kills landed mid-training


# ---------------------------------------------------------------------------------------------------- lock
def test_two_runs_into_one_out_are_refused_and_a_killed_holder_frees_it(ds, tmp_path, capsys):
    out = tmp_path / "m.ckpt"
    code = ("import sys, time; from joulepath.models.resume import output_lock\n"
            "with output_lock(sys.argv[1]):\n    print('held', flush=True); time.sleep(60)\n")
    holder = subprocess.Popen([sys.executable, "-c", code, str(out)], env=_env(), stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        resume_path(out).write_bytes(b"the running holder's")  # the message names the run, not its resume file
        assert run(["train", "--data", str(ds), "--out", str(out), *ARGS]) == 2
        err = capsys.readouterr().err
        assert f"another joulepath run is writing it (pid {holder.pid})" in " ".join(err.split())
        assert err.count("\n") == 1 and not out.exists()
        assert resume_path(out).read_bytes() == b"the running holder's"
        resume_path(out).unlink()
        with pytest.raises(OutputError, match="another joulepath run is writing it"), output_lock(out):
            pass
        with output_lock(tmp_path / "other.ckpt"):  # another --out in the same directory is free
            pass
    finally:
        holder.kill()
        holder.wait()
    with output_lock(out) as lock, output_lock(out):  # free again once the holder is dead; re-entrant in a process
        assert lock == tmp_path / ".m.ckpt.lock" and lock.read_text().strip() == str(os.getpid())
