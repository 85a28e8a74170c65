"""Conv1DEnergyModel: architecture, training accuracy, determinism, runtimes, checkpoints and ONNX."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest
import torch

from joulepath.errors import ModelFileError
from joulepath.models import Conv1DEnergyModel, load_model
from joulepath.models.nets import build_net
from joulepath.rover import default_spec


def test_layer_shapes_follow_the_paper():
    """Time axis 32 → 16 → 12 → 6 → 2 → 1 through the three stacks; FC 128 then 2 outputs."""
    net = build_net((32, 64, 128), 128, 0, 8)
    shapes: list[tuple[str, tuple[int, ...]]] = []
    for name, mod in net.named_modules():
        if isinstance(mod, torch.nn.Conv1d | torch.nn.MaxPool1d | torch.nn.Linear):
            mod.register_forward_hook(lambda m, i, o, name=name: shapes.append((name, tuple(o.shape))))
    out = net(torch.zeros(5, 8, 32))
    assert [s for _, s in shapes] == [
        (5, 32, 32), (5, 32, 32), (5, 32, 16),      # stack 1: k=2 'same' keeps 32, pool → 16
        (5, 64, 14), (5, 64, 12), (5, 64, 6),       # stack 2: k=3 valid 16 → 14 → 12, pool → 6
        (5, 128, 4), (5, 128, 2), (5, 128, 1),      # stack 3: 6 → 4 → 2, pool → 1
        (5, 128), (5, 2),                           # FC 128 (ReLU), FC 2 linear
    ]
    assert out.shape == (5, 2)
    kernels = [m.kernel_size[0] for m in net.modules() if isinstance(m, torch.nn.Conv1d)]
    assert kernels == [2, 2, 3, 3, 3, 3]
    relus = sum(isinstance(m, torch.nn.ReLU) for m in net.modules())
    assert relus == 7  # after each of the 6 convolutions and after FC 128


def test_conv1d_plus_concatenates_two_extra_inputs():
    net = build_net((32, 64, 128), 128, 2, 8)
    assert net.fc1.in_features == 128 + 2
    assert net(torch.zeros(3, 8, 32), torch.zeros(3, 2)).shape == (3, 2)


def test_short_training_reaches_r2(data):
    """On 1500 synthetic ramps+bumps grids, 15 epochs (lr 1e-3) reach total R² ≥ 0.9 on the held-out 20 % in < 20 s."""
    t0 = time.perf_counter()
    m = Conv1DEnergyModel(epochs=15, learning_rate=1e-3, seed=0).fit(data["grids"], data["ec"], data["er"])
    elapsed = time.perf_counter() - t0
    assert m.val_metrics_["total"]["r2"] >= 0.9, m.val_metrics_
    assert m.val_metrics_["consumption"]["r2"] >= 0.9, m.val_metrics_
    assert elapsed < 20.0
    assert len(m.history_) == 15 and m.n_train_ == 1200 and m.n_val_ == 300
    assert m.history_[-1]["train_loss"] < 0.5 * m.history_[0]["train_loss"]


def test_training_is_deterministic_given_the_seed(data):
    kw = dict(epochs=2, learning_rate=1e-3)
    g, ec, er = data["grids"][:300], data["ec"][:300], data["er"][:300]
    a = Conv1DEnergyModel(seed=3, **kw).fit(g, ec, er)
    b = Conv1DEnergyModel(seed=3, **kw).fit(g, ec, er)
    c = Conv1DEnergyModel(seed=4, **kw).fit(g, ec, er)
    for k, v in a.state().items():
        np.testing.assert_array_equal(v, b.state()[k])
    assert a.history_ == b.history_
    assert not np.array_equal(a.state()["fc2.weight"], c.state()["fc2.weight"])


def test_training_fraction_keeps_the_validation_split(data):
    """The paper's 25 % model: a quarter of the training split, validated on the same 20 % as the full model."""
    g, ec, er = data["grids"][:400], data["ec"][:400], data["er"][:400]
    full = Conv1DEnergyModel(epochs=1, seed=5).fit(g, ec, er)
    part = Conv1DEnergyModel(epochs=1, seed=5, train_fraction=0.25).fit(g, ec, er)
    np.testing.assert_array_equal(full.val_index_, part.val_index_)
    assert part.n_train_ == 80 and full.n_train_ == 320
    assert np.isin(part.train_index_, full.train_index_).all()


def test_early_stopping_keeps_the_best_epoch(data):
    seen = []
    m = Conv1DEnergyModel(epochs=40, learning_rate=3e-2, patience=2, seed=0).fit(
        data["grids"][:300], data["ec"][:300], data["er"][:300], callback=lambda e, t, v: seen.append((e, t, v)))
    assert len(seen) == len(m.history_) and seen[0][0] == 1
    best = min(range(len(seen)), key=lambda i: seen[i][2]) + 1
    assert m.best_epoch_ == best
    assert len(seen) - best <= 2  # stopped within `patience` epochs of the best


def test_normalisation_is_stored_and_predictions_clipped(data, small_models):
    m = small_models["conv1d"]
    norm = m.normalisation_
    assert norm.x_std > 0 and len(norm.y_mean) == 2
    # A grid far outside the training range may drive the linear output negative; the prediction is clipped.
    p = m.predict_grids(np.full((4, 32, 8), -50.0, dtype=np.float32))
    assert (p.energy_consumed >= 0).all() and (p.energy_recovered >= 0).all()


@pytest.mark.parametrize("variant", ["conv1d", "conv1d+"])
def test_numpy_and_onnxruntime_runtimes_match_torch(data, small_models, variant):
    m = small_models[variant]
    g, k = data["grids"][:9], data["curvature"][:9]
    ref = m.predict_grids(g, curvature=k, runtime="torch")
    for rt in ("numpy", "onnxruntime"):
        p = m.predict_grids(g, curvature=k, runtime=rt)
        np.testing.assert_allclose(p.energy_consumed, ref.energy_consumed, rtol=1e-4, atol=1e-4)
        np.testing.assert_allclose(p.energy_recovered, ref.energy_recovered, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("variant", ["conv1d", "conv1d+"])
def test_checkpoint_round_trip(tmp_path, data, small_models, variant):
    m = small_models[variant]
    path = m.save(tmp_path / "m.ckpt", metadata={"data": ["synthetic"], "n_samples": 400})
    blob = torch.load(path, weights_only=True)  # plain content only
    assert blob["spec_hash"] == default_spec().hash and blob["metadata"]["n_samples"] == 400
    m2 = load_model(path)
    assert isinstance(m2, Conv1DEnergyModel) and m2.variant == variant
    g, k = data["grids"][:50], data["curvature"][:50]
    for rt in ("torch", "numpy"):
        a, b = m.predict_grids(g, curvature=k, runtime=rt), m2.predict_grids(g, curvature=k, runtime=rt)
        np.testing.assert_array_equal(a.energy_consumed, b.energy_consumed)
        np.testing.assert_array_equal(a.energy_recovered, b.energy_recovered)
    assert m2.metadata_["metrics"]["total"]["r2"] == pytest.approx(m.val_metrics_["total"]["r2"])


def test_checkpoint_for_another_rover_is_refused(tmp_path, small_models):
    spec = default_spec()
    other = dataclasses.replace(spec, mass=dataclasses.replace(spec.mass, wheel=2.0))
    path = small_models["conv1d"].save(tmp_path / "other.ckpt", spec_hash=other.hash)
    with pytest.raises(ModelFileError, match="rover spec") as exc:
        load_model(path)
    assert "\n" not in str(exc.value) and str(path) in str(exc.value)
    assert isinstance(load_model(path, spec=other), Conv1DEnergyModel)


def test_missing_and_corrupt_checkpoints_raise_model_file_error(tmp_path):
    with pytest.raises(ModelFileError, match="not found"):
        load_model(tmp_path / "nope.ckpt")
    bad = tmp_path / "bad.ckpt"
    bad.write_bytes(b"\x00garbage" * 10)
    with pytest.raises(ModelFileError, match="not a readable checkpoint"):
        load_model(bad)
    other = tmp_path / "dict.ckpt"
    torch.save({"hello": 1}, other)
    with pytest.raises(ModelFileError, match="not a joulepath"):
        load_model(other)


@pytest.mark.parametrize("variant", ["conv1d", "conv1d+"])
def test_onnx_export_parity(tmp_path, data, small_models, variant):
    from joulepath.models.onnx import ort_session

    m = small_models[variant]
    path = m.export_onnx(tmp_path / "m.onnx")
    sess = ort_session(path)
    g, k = data["grids"][:200], data["curvature"][:200]
    feeds = {"grids": g}
    if variant == "conv1d+":
        feeds["extra"] = np.stack([k, np.full(200, 0.2)], axis=1).astype(np.float32)
    got = sess.run(None, feeds)[0]
    ref = m.predict_grids(g, curvature=k, speed=0.2, runtime="torch")
    want = np.stack([ref.energy_consumed, ref.energy_recovered], axis=1)
    scale = np.abs(want).max()
    assert np.abs(got - want).max() <= 1e-4 * scale


def test_wrong_grid_shape_is_rejected(small_models):
    with pytest.raises(ValueError, match="shape"):
        small_models["conv1d"].predict_grids(np.zeros((3, 8, 32)))


def test_model_card_states_data_size_and_metrics(tmp_path, small_models):
    from joulepath.models.card import model_card

    m = small_models["conv1d+"]
    path = m.save(tmp_path / "c.ckpt", metadata={"n_samples": 400, "datasets": ["synthetic"], "fraction": 1.0})
    card = model_card(load_model(path))
    n_params = sum(v.size for v in m.state().values())
    assert f"{n_params:,} parameters" in card and "400 samples from synthetic" in card
    assert f"| total | {m.val_metrics_['total']['mae']:.3f} |" in card
