"""ONNX export of a fitted Conv1D model, built node by node from its weights (no exporter dependency).

The graph holds the whole prediction: inputs ``grids`` (n, 32, 8) float32 [m] (and ``extra`` (n, 2) =
(curvature [1/m], speed [m/s]) for ``conv1d+``); output ``energy`` (n, 2) float32 = (E_c, E_r) [J], ≥ 0.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import onnx

    from joulepath.models.conv1d import Conv1DEnergyModel

OPSET = 17


def to_onnx(model: Conv1DEnergyModel) -> onnx.ModelProto:
    """The ONNX model of a fitted Conv1DEnergyModel (normalisation, network, de-normalisation, clip ≥ 0)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    model._check_fitted()
    state = model.state()
    norm = model.normalisation_
    inits: list[onnx.TensorProto] = []
    nodes: list[onnx.NodeProto] = []

    def const(name: str, value: Any) -> str:
        inits.append(numpy_helper.from_array(np.asarray(value, dtype=np.float32), name))
        return name

    def node(op: str, inputs: list[str], out: str, **attrs: Any) -> str:
        nodes.append(helper.make_node(op, inputs, [out], name=out, **attrs))
        return out

    h = node("Sub", ["grids", const("x_mean", norm.x_mean)], "x_centred")
    h = node("Div", [h, const("x_std", norm.x_std)], "x_std_")
    h = node("Transpose", [h], "x_channels", perm=[0, 2, 1])  # (n, 8, 32): columns are channels
    for s, pad in ((1, True), (2, False), (3, False)):
        for layer in (0, 2):
            key = f"stack{s}.{layer}"
            k = state[f"{key}.weight"].shape[2]
            pads = [(k - 1) // 2, k - 1 - (k - 1) // 2] if pad else [0, 0]  # PyTorch 'same'
            w = const(f"{key}.weight", state[f"{key}.weight"])
            h = node("Conv", [h, w, const(f"{key}.bias", state[f"{key}.bias"])], f"{key}.conv",
                     kernel_shape=[k], pads=pads)
            h = node("Relu", [h], f"{key}.relu")
        h = node("MaxPool", [h], f"stack{s}.pool", kernel_shape=[2], strides=[2])
    h = node("Flatten", [h], "flat", axis=1)
    inputs = [helper.make_tensor_value_info("grids", TensorProto.FLOAT, ["n", 32, 8])]
    if model.n_extra:
        inputs.append(helper.make_tensor_value_info("extra", TensorProto.FLOAT, ["n", model.n_extra]))
        e = node("Sub", ["extra", const("extra_mean", norm.extra_mean)], "extra_centred")
        e = node("Div", [e, const("extra_std", norm.extra_std)], "extra_std_")
        h = node("Concat", [h, e], "flat_extra", axis=1)
    h = node("Gemm", [h, const("fc1.weight", state["fc1.weight"]), const("fc1.bias", state["fc1.bias"])], "fc1",
             transB=1)
    h = node("Relu", [h], "fc1.relu")
    h = node("Gemm", [h, const("fc2.weight", state["fc2.weight"]), const("fc2.bias", state["fc2.bias"])], "fc2",
             transB=1)
    h = node("Mul", [h, const("y_std", norm.y_std)], "y_scaled")
    h = node("Add", [h, const("y_mean", norm.y_mean)], "y_physical")
    node("Relu", [h], "energy")  # clip to ≥ 0
    graph = helper.make_graph(nodes, f"joulepath_{model.variant.replace('+', '_plus')}", inputs,
                              [helper.make_tensor_value_info("energy", TensorProto.FLOAT, ["n", 2])], inits)
    proto = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                              producer_name="joulepath")
    proto.ir_version = min(proto.ir_version, 9)
    onnx.checker.check_model(proto)
    return proto


def export_onnx(model: Conv1DEnergyModel, path: str | Path) -> Path:
    """Write ``to_onnx(model)`` to ``path`` atomically (a failed write leaves the previous file as it was)."""
    from joulepath.fileio import write_bytes

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_bytes(path, to_onnx(model).SerializeToString())


def ort_session(model_bytes: bytes | str | Path, threads: int = 1) -> Any:
    """An onnxruntime CPU InferenceSession (``threads`` intra-op threads, sequential execution)."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    src = model_bytes if isinstance(model_bytes, bytes) else str(model_bytes)
    return ort.InferenceSession(src, sess_options=opts, providers=["CPUExecutionProvider"])


def onnx_parity(model: Conv1DEnergyModel, onnx_model: bytes | str | Path, n: int = 64, seed: int = 0) -> float:
    """Largest difference between an ONNX export (run in onnxruntime) and the torch forward of ``model``.

    Both predict ``n`` random grids (heights ~ N(0, 5 cm)) and, for ``conv1d+``, random lattice curvatures
    (|κ| ≤ 1.14 m⁻¹) at 0.2 m/s, drawn with ``seed``.

    Returns
    -------
    float
        max |E_onnx − E_torch| / max |E_torch| over both outputs (dimensionless; ~1e-7 for float32 round-off).
    """
    rng = np.random.default_rng(seed)
    g = rng.normal(0.0, 0.05, (n, 32, 8)).astype(np.float32)
    k = rng.uniform(-1.14, 1.14, n)
    feeds = {"grids": g}
    if model.n_extra:
        feeds["extra"] = np.stack([k, np.full(n, 0.2)], axis=1).astype(np.float32)
    got = ort_session(onnx_model).run(None, feeds)[0]
    ref = model.predict_grids(g, curvature=k, speed=0.2, runtime="torch")
    want = np.stack([ref.energy_consumed, ref.energy_recovered], axis=1)
    return float(np.abs(got - want).max() / max(np.abs(want).max(), 1e-9))
