"""train, fit-ramp, evaluate and export-onnx on a small dataset of a tilted plane (energies from known physics).

The dataset is written in the collect format's columns; `read_dataset` / `dataset_terrain` are replaced by
readers of this fixture so the test does not depend on running the simulator.
"""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pytest
from models_synth import plane_terrain
from typer.testing import CliRunner

from joulepath.cli import _register, app
from joulepath.errors import DatasetError
from joulepath.features.grid import edge_features
from joulepath.lattice import Lattice
from joulepath.models import RampModel, load_model
from joulepath.models.data import chord_inclination, load_dataset
from joulepath.models.ramp import RampCoefficients
from joulepath.rover import default_spec

TRUE = RampCoefficients(a_g=250.0, a_rr=5.0, a_k=1.0, s=0.5)
N = 240


@pytest.fixture()
def dataset(tmp_path, monkeypatch):
    terrain = plane_terrain(size=10.0, slope=0.15)
    rng = np.random.default_rng(0)
    poses = np.column_stack([rng.uniform(4, 6, N), rng.uniform(4, 6, N), rng.uniform(-np.pi, np.pi, N)])
    prims = rng.integers(0, 9, N)
    lat = Lattice()
    f = edge_features(terrain.cloud, poses, prims, lat, default_spec())
    ec, er = RampModel().energies(TRUE, f.pitch, f.roll, lat.curvature(prims))
    end = lat.end_poses(poses, prims)
    status = np.array(["ok"] * N, dtype=object)
    status[:5] = "stall"  # faulted rows are never used
    table = pa.table({
        "sample_id": np.arange(N), "terrain": ["plane"] * N, "x": poses[:, 0], "y": poses[:, 1], "yaw": poses[:, 2],
        "primitive": prims.astype(np.int8), "curvature": lat.curvature(prims), "speed": np.full(N, 0.2),
        "energy_consumed": ec, "energy_recovered": er, "status": list(status), "end_x": end[:, 0],
        "end_y": end[:, 1], "end_yaw": end[:, 2]})
    d = tmp_path / "plane"
    d.mkdir()
    import joulepath.dataset as dataset

    config = {"terrain": "plane.npy", "spec_hash": default_spec().hash, "n_trajectories": N}
    (d / "manifest.json").write_text(json.dumps({"format": dataset.FORMAT, "version": dataset.FORMAT_VERSION,
                                                 "config": config}))

    monkeypatch.setattr(dataset, "read_dataset", lambda path, **kw: table)
    monkeypatch.setattr(dataset, "dataset_terrain", lambda path, **kw: terrain)
    return d


def test_load_dataset_caches_features_and_drops_faults(dataset):
    a = load_dataset(dataset)
    assert len(a) + a.n_untraversable == N - 5
    caches = list(dataset.glob("features-*.npz"))
    assert len(caches) == 1
    calls = []
    b = load_dataset(dataset, progress=lambda done, total: calls.append(done))
    assert calls == []  # served from the cache
    np.testing.assert_array_equal(a.features.grids, b.features.grids)
    theta, d = chord_inclination(a)
    # Nominal arc chords on a 15 % plane: |inclination| ≤ atan(0.15); 3-D length = L·sinc(κL/2) / cos θ.
    assert np.all(np.abs(theta) <= np.degrees(np.arctan(0.15)) + 1e-6)
    half = a.curvature * 1.375 / 2
    horiz = 1.375 * np.sinc(half / np.pi)
    np.testing.assert_allclose(d, horiz / np.cos(np.radians(theta)), rtol=1e-9)


def test_dataset_of_another_rover_is_refused(dataset):
    import dataclasses

    spec = default_spec()
    other = dataclasses.replace(spec, mass=dataclasses.replace(spec.mass, rocker=2.0))
    with pytest.raises(DatasetError, match="rover spec"):
        load_dataset(dataset, spec=other)


def test_fit_ramp_train_evaluate_export(dataset, tmp_path):
    _register()
    runner = CliRunner()
    ramp = tmp_path / "ramp.json"
    r = runner.invoke(app, ["fit-ramp", "--data", str(dataset), "--out", str(ramp)])
    assert r.exit_code == 0, r.output
    m = load_model(ramp)
    assert m.coef_.a_g == pytest.approx(TRUE.a_g, rel=0.01) and m.coef_.a_rr == pytest.approx(TRUE.a_rr, rel=0.05)
    data = load_dataset(dataset)
    theta, d = chord_inclination(data)
    assert np.all(m.heuristic_(theta, d) <= data.energy_consumed - data.energy_recovered + 1e-9)
    assert "G_up" in r.output

    ckpt = tmp_path / "m.ckpt"
    r = runner.invoke(app, ["train", "--data", str(dataset), "--out", str(ckpt), "--epochs", "3", "--lr", "1e-3",
                            "--fraction", "0.5", "--variant", "conv1d+"])
    assert r.exit_code == 0, r.output
    c = load_model(ckpt)
    n_val = round(0.2 * len(data))
    assert c.variant == "conv1d+" and c.metadata_["n_train"] == round(0.5 * (len(data) - n_val))
    assert c.metadata_["n_val"] == n_val and c.val_split_["plane"].size == n_val
    assert c.metadata_["epochs"] == 3 and c.metadata_["seed"] == 0 and "date" in c.metadata_
    assert "val loss" in r.output

    out_json, out_md, plots = tmp_path / "t.json", tmp_path / "t.md", tmp_path / "plots"
    r = runner.invoke(app, ["evaluate", "--model", str(ramp), "--model", str(ckpt), "--data", str(dataset),
                            "--json", str(out_json), "--markdown", str(out_md), "--plots", str(plots)])
    assert r.exit_code == 0, r.output
    doc = json.loads(out_json.read_text())
    assert list(doc) == ["datasets"] and list(doc["datasets"]) == ["plane"]
    entry = doc["datasets"]["plane"]
    assert entry["samples"] == len(data) and set(entry["models"]) == {"ramp", "m"}
    for model in entry["models"].values():
        assert set(model) == {"consumption", "recovery", "total"}
        assert set(model["consumption"]) == set(model["recovery"]) == {"mae", "mse", "r2"}
        assert set(model["total"]) == {"mae", "mse", "r2", "interval_90", "nll"}
        assert model["total"]["nll"] is None  # no spread file beside these models: no uncertainty to score
    assert entry["models"]["ramp"]["total"]["r2"] > 0.999  # the data came from this physics
    assert "| plane |" in out_md.read_text()
    assert (plots / "plane.png").stat().st_size > 1000

    # MET (val)-style row: only the checkpoint's validation rows of the dataset it was trained on.
    r = runner.invoke(app, ["evaluate", "--model", str(ramp), "--data", str(dataset), "--val-split-of", str(ckpt),
                            "--json", str(out_json)])
    assert r.exit_code == 0, r.output
    doc = json.loads(out_json.read_text())
    assert doc["datasets"]["plane (val)"]["samples"] == n_val

    onnx_path = tmp_path / "m.onnx"
    r = runner.invoke(app, ["export-onnx", "--model", str(ckpt), "--out", str(onnx_path)])
    assert r.exit_code == 0, r.output
    rel = float(r.output.split("max relative difference")[1].split(")")[0])
    assert rel <= 1e-4


def test_cli_errors_are_one_line(tmp_path):
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-m", "joulepath.cli", "evaluate", "--model", str(tmp_path / "x.ckpt"),
                        "--data", str(tmp_path)], capture_output=True, text=True)
    if "No module named joulepath.cli.__main__" in p.stderr:
        p = subprocess.run([str(__import__("pathlib").Path(sys.executable).parent / "joulepath"), "evaluate",
                            "--model", str(tmp_path / "x.ckpt"), "--data", str(tmp_path)],
                           capture_output=True, text=True)
    assert p.returncode == 2
    assert "model file not found" in p.stderr and p.stderr.strip().count("\n") == 0


def test_training_library_is_quiet_and_records_its_validation_rows(dataset, tmp_path, capsys):
    """`train_conv1d` / `validation_rows` / `fit_ramp` / `onnx_parity` without the CLI: no output, same facts."""
    import dataclasses

    from joulepath.models.onnx import onnx_parity
    from joulepath.models.training import fit_ramp, join_datasets, train_conv1d, validation_rows

    data = load_dataset(dataset)
    epochs: list[tuple[int, float, float]] = []
    ckpt = tmp_path / "lib.ckpt"
    model = train_conv1d([dataset], ckpt, epochs=2, learning_rate=1e-3, seed=4,
                         callback=lambda e, tl, vl: epochs.append((e, tl, vl)))
    assert [e for e, _, _ in epochs] == [1, 2] and all(np.isfinite([tl, vl]).all() for _, tl, vl in epochs)
    # The recorded validation ids are the dataset rows the model held out, and evaluate's --val-split-of keeps
    # exactly those rows (their energies are the dataset's).
    n_val = round(0.2 * len(data))
    np.testing.assert_array_equal(model.val_split_["plane"], data.sample_id[model.val_index_])
    (val,) = validation_rows([data], ckpt)
    assert val.name == "plane (val)" and len(val) == n_val
    np.testing.assert_array_equal(val.energy_consumed, data.energy_consumed[model.val_index_])
    assert model.metadata_["data"] == [str(dataset)] and model.metadata_["n_available"] == len(data)
    # Same seed, same data → the same weights, whether given as a directory or as loaded arrays.
    again = train_conv1d([data], tmp_path / "again.ckpt", epochs=2, learning_rate=1e-3, seed=4)
    assert all(np.array_equal(a, b) for a, b in zip(model.state().values(), again.state().values(), strict=True))
    assert onnx_parity(model, model.export_onnx(tmp_path / "lib.onnx")) <= 1e-5
    ramp = fit_ramp(data, tmp_path / "ramp.json")
    assert ramp.coef_.a_g == pytest.approx(TRUE.a_g, rel=0.01)
    assert ramp.metadata_["metrics"]["total"]["r2"] > 0.999  # the data came from this physics
    assert capsys.readouterr().out == ""

    twice = join_datasets([data, data])
    assert twice.names == ("plane", "plane#2") and len(twice) == 2 * len(data)
    split = twice.split_ids(np.array([0, len(data) + 1]))
    assert {k: v.tolist() for k, v in split.items()} == {"plane": [data.sample_id[0]], "plane#2": [data.sample_id[1]]}
    with pytest.raises(DatasetError, match=f"^only 3 usable samples in {dataset}; collect more$"):
        join_datasets([data.take(np.arange(3))])
    with pytest.raises(DatasetError, match="none of the datasets was used to train it"):
        validation_rows([dataclasses.replace(data, name="other")], ckpt)


def test_train_members_writes_a_calibrated_ensemble_that_evaluate_scores(dataset, tmp_path):
    runner = CliRunner()
    _register()
    ens = tmp_path / "ens.ckpt"
    r = runner.invoke(app, ["train", "--data", str(dataset), "--out", str(ens), "--epochs", "2", "--lr", "1e-3",
                            "--members", "2"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "ens.member0.ckpt").is_file() and (tmp_path / "ens.member1.ckpt").is_file()
    m = load_model(ens)
    assert m.name == "conv1d-ens2" and [mm.seed for mm in m.members_] == [0, 1]
    out_json = tmp_path / "t.json"
    r = runner.invoke(app, ["evaluate", "--model", str(ens), "--data", str(dataset), "--json", str(out_json)])
    assert r.exit_code == 0, r.output
    total = json.loads(out_json.read_text())["datasets"]["plane"]["models"]["ens"]["total"]
    assert 0.0 <= total["interval_90"]["coverage"] <= 1.0 and total["interval_90"]["mean_width"] > 0
    assert np.isfinite(total["nll"])
