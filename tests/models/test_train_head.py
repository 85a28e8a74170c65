"""``train --head gaussian``: the heteroscedastic Conv1D trained resumably like the plain model, read back by
``load_model`` and ``evaluate``, and its bad option combinations refused in one line.

Two small datasets on disk (`disk_dataset.write_plane_dataset`: 160 and 100 samples of a 10 % plane) are a
weighted mixture; a run is 5 epochs (2 mean-only, then the NLL), about a second.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from disk_dataset import write_plane_dataset

from joulepath.cli import run
from joulepath.models import load_model
from joulepath.models.card import model_card
from joulepath.models.data import load_dataset
from joulepath.models.ensemble import HeteroscedasticConv1D
from joulepath.models.resume import read_resume, resume_path
from joulepath.models.training import train_gaussian_head

TRAIN = {"epochs": 5, "warmup": 2, "seed": 1, "batch_size": 16, "learning_rate": 3e-3, "threads": 1,
         "family_weights": [1.0, 3.0]}
ARGS = ["--head", "gaussian", "--epochs", "5", "--warmup", "2", "--seed", "1", "--batch-size", "16", "--lr", "3e-3",
        "--threads", "1", "--family-weight", "1", "--family-weight", "3"]


@pytest.fixture(scope="module")
def sets(tmp_path_factory) -> list[Path]:
    root = tmp_path_factory.mktemp("head")
    dirs = [write_plane_dataset(root / "a", n=160, seed=3), write_plane_dataset(root / "b", n=100, seed=4)]
    for d in dirs:
        load_dataset(d)  # the feature cache, written once
    return dirs


@pytest.fixture(scope="module")
def reference(sets, tmp_path_factory) -> dict:
    """The uninterrupted run's checkpoint dict."""
    out = tmp_path_factory.mktemp("ref") / "ref.ckpt"
    model = train_gaussian_head(sets, out, **TRAIN)
    assert len(model.history_) == 5 and model.resumed_ is None
    assert not resume_path(out).exists()
    return torch.load(out, weights_only=True)


def assert_same_weights(path: Path, ref: dict) -> None:
    got = torch.load(path, weights_only=True)
    (a,), (b,) = got["members"], ref["members"]
    assert a["state_dict"].keys() == b["state_dict"].keys()
    for k, v in b["state_dict"].items():
        assert torch.equal(a["state_dict"][k], v), k
    assert got["calibration"] == ref["calibration"] and got["net_scale"] == ref["net_scale"]
    assert got["metadata"]["history"] == ref["metadata"]["history"]
    assert got["metadata"]["val_split"] == ref["metadata"]["val_split"]


@pytest.mark.parametrize("stop_in", [2, 4])  # killed in the mean-only warm-up, and after the NLL took over
def test_an_interrupted_gaussian_head_resumes_to_the_same_weights(sets, reference, tmp_path, stop_in):
    out = tmp_path / "h.ckpt"

    def interrupt(epoch, tl, vl):
        if epoch == stop_in:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_gaussian_head(sets, out, callback=interrupt, **TRAIN)
    assert not out.exists() and read_resume(resume_path(out))[1].epoch == stop_in - 1
    seen: list[int] = []
    model = train_gaussian_head(sets, out, resume=True, callback=lambda e, tl, vl: seen.append(e), **TRAIN)
    assert model.resumed_ == stop_in - 1 and seen == list(range(stop_in, 6))
    assert_same_weights(out, reference)
    assert not resume_path(out).exists()
    before = out.read_bytes()  # --resume once more: the finished checkpoint of these settings stays as it is
    assert train_gaussian_head(sets, out, resume=True, **TRAIN).resumed_ == "finished"
    assert out.read_bytes() == before


def test_the_family_weights_are_part_of_the_result(sets, reference, tmp_path):
    """Weights (1, 3) and the unweighted mixture give different networks from the same seed and split."""
    out = tmp_path / "flat.ckpt"
    train_gaussian_head(sets, out, **{**TRAIN, "family_weights": None})
    a = torch.load(out, weights_only=True)["members"][0]["state_dict"]
    b = reference["members"][0]["state_dict"]
    assert not all(torch.equal(a[k], b[k]) for k in b)
    assert reference["metadata"]["settings"]["family_weights"] == {"a": 1.0, "b": 3.0}


def test_cli_head_gaussian_trains_a_model_that_load_model_and_evaluate_read(sets, reference, tmp_path, capsys):
    out = tmp_path / "g.ckpt"
    data = ["--data", str(sets[0]), "--data", str(sets[1])]
    assert run(["train", *data, "--out", str(out), *ARGS]) == 0
    assert "net σ = sqrt((" in capsys.readouterr().out
    assert_same_weights(out, reference)  # the CLI runs the same training as the Python call
    model = load_model(out)
    assert isinstance(model, HeteroscedasticConv1D) and model.predicts_std
    n_val = {k: len(v) for k, v in model.val_split_.items()}
    assert sum(n_val.values()) == 52 and n_val["a"] > 0 and n_val["b"] > 0  # 20 % of 260 rows, from both sets
    card = model_card(model)
    c = model.calibration_["net"]
    assert "Gaussian head" in card and "260 samples from a, b (family weights a 1, b 3)" in card
    assert f"net σ = sqrt(({c.a:.3f}·s)² + ({c.b:.3f} J)²)" in card and "train --head gaussian" in card
    js = tmp_path / "t.json"
    assert run(["evaluate", "--model", str(out), *data, "--val-split-of", str(out), "--json", str(js)]) == 0
    table = json.loads(js.read_text())["datasets"]
    assert {k: v["samples"] for k, v in table.items()} == {"a (val)": n_val["a"], "b (val)": n_val["b"]}
    total = table["a (val)"]["models"]["g"]["total"]
    assert 0.0 <= total["interval_90"]["coverage"] <= 1.0 and total["interval_90"]["mean_width"] > 0
    assert np.isfinite(total["nll"])


def test_bad_head_options_are_one_line_errors(sets, tmp_path, capsys):
    out = tmp_path / "x.ckpt"
    base = ["train", "--data", str(sets[0]), "--out", str(out), "--epochs", "3"]
    cases = [
        (["--head", "laplace"], "--head must be mean or gaussian, got 'laplace'"),
        (["--head", "gaussian", "--members", "3"], "--head gaussian trains one model"),
        (["--head", "gaussian", "--patience", "2"], "--head gaussian has no early stopping"),
        (["--head", "gaussian", "--fraction", "0.5"], "--head gaussian trains on the whole training split"),
        (["--warmup", "2"], "--warmup is for --head gaussian"),
        (["--head", "gaussian", "--warmup", "-1"], "--warmup"),
    ]
    for extra, needle in cases:
        assert run([*base, *extra]) == 2, extra
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and needle in err and "Traceback" not in err, err
    assert not out.exists() and not resume_path(out).exists()
    # a gaussian run's resume file is not resumed by the mean head (nor the other way round)
    with pytest.raises(KeyboardInterrupt):
        train_gaussian_head([sets[0]], out, epochs=3, warmup=1, callback=lambda e, *_: (_ for _ in ()).throw(
            KeyboardInterrupt) if e == 2 else None)
    assert run([*base, "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--head 'gaussian' then, 'mean' now" in err and err.count("\n") == 0, err
    assert run([*base, "--head", "gaussian", "--warmup", "1", "--resume"]) == 0
    assert isinstance(load_model(out), HeteroscedasticConv1D)
