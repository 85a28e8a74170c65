"""Conv1D training and inference speed on this CPU.

1. Seconds per training epoch (paper settings: batch 64, RMSprop, MSE) on a training set of ``--n`` samples —
   a dataset's grids with ``--data``, else synthetic grids of the full 32×8 size — with 1 torch thread (the
   default, reproducible) and with all cores (baseline ratio).
2. Forward time of one planner node's 9 grids: eager PyTorch (the baseline), ``torch.inference_mode``,
   onnxruntime (1 thread) and the numpy path; plus ``Conv1DEnergyModel.predict_grids`` with the default
   runtime, and a whole node (``edge_features`` of 9 successors on a 256 pts/m² cloud + predict) against the
   planner's 2 ms node-time target.

Usage: ``.venv/bin/python benchmarks/train.py [--n 20000] [--epochs 1] [--data DIR]``; prints the figures and
writes ``benchmarks/results/train.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from joulepath.models import Conv1DEnergyModel
from joulepath.models.conv1d import SMALL_BATCH_RUNTIME
from joulepath.models.onnx import ort_session, to_onnx

RESULTS = Path(__file__).parent / "results" / "train.json"


def synthetic_grids(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n, 32, 8) ramp-plus-noise grids and a smooth energy target (only the timing matters here)."""
    rng = np.random.default_rng(seed)
    s = np.linspace(-0.3, 1.7, 32)
    slope = rng.uniform(-0.25, 0.25, n)
    g = slope[:, None, None] * s[None, :, None] + rng.normal(0, 0.02, (n, 32, 8))
    ec = np.maximum(340 * slope + 8, 0) + 5 * np.abs(np.diff(g, axis=1)).sum(axis=(1, 2))
    er = 0.3 * np.maximum(-340 * slope - 8, 0)
    return g.astype(np.float32), ec, er


def epoch_seconds(grids: np.ndarray, ec: np.ndarray, er: np.ndarray, epochs: int, threads: int) -> float:
    """Mean seconds per epoch (training + validation pass) of the paper's settings."""
    times: list[float] = []
    last = [time.perf_counter()]

    def cb(epoch: int, tl: float, vl: float) -> None:
        now = time.perf_counter()
        times.append(now - last[0])
        last[0] = now

    m = Conv1DEnergyModel(epochs=epochs, num_threads=threads, seed=0)
    last[0] = time.perf_counter()
    m.fit(grids, ec, er, callback=cb)
    return statistics.mean(times)


def time_call(fn, repeat: int = 300) -> float:
    """Median seconds of ``fn()`` over ``repeat`` calls after 20 warm-up calls."""
    for _ in range(20):
        fn()
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000, help="training samples (default 20,000 = 80%% of 25,000)")
    ap.add_argument("--epochs", type=int, default=1, help="epochs to time per setting")
    ap.add_argument("--data", type=Path, action="append", help="use this dataset's grids instead of synthetic")
    ap.add_argument("--repeat", type=int, default=300)
    args = ap.parse_args()

    n_total = int(round(args.n / 0.8))  # fit() holds out 20 %: epochs run over --n training samples
    if args.data:
        from joulepath.models.data import load_dataset

        sets = [load_dataset(d) for d in args.data]
        grids = np.concatenate([d.features.grids for d in sets])[:n_total]
        ec = np.concatenate([d.energy_consumed for d in sets])[:n_total]
        er = np.concatenate([d.energy_recovered for d in sets])[:n_total]
        source = ", ".join(map(str, args.data))
    else:
        grids, ec, er = synthetic_grids(n_total)
        source = "synthetic"
    n_train = grids.shape[0] - int(round(0.2 * grids.shape[0]))
    cores = os.cpu_count() or 1
    print(f"training set: {n_train} samples ({source}), batch 64, RMSprop; {cores} CPU cores")
    e1 = epoch_seconds(grids, ec, er, args.epochs, threads=1)
    en = epoch_seconds(grids, ec, er, args.epochs, threads=cores) if cores > 1 else e1
    print(f"  seconds per epoch, 1 thread: {e1:.2f} s  (100 epochs ≈ {100 * e1 / 60:.1f} min)")
    print(f"  seconds per epoch, {cores} threads: {en:.2f} s  (ratio 1-thread / {cores}-thread: {e1 / en:.2f})")

    # --- forward of 9 grids
    g_small, ec_s, er_s = synthetic_grids(400, seed=1)
    model = Conv1DEnergyModel(epochs=1, seed=0).fit(g_small, ec_s, er_s)
    x9 = g_small[:9]
    torch.set_num_threads(1)
    net = model.net_
    xn = torch.from_numpy(model._standardise(x9, model.normalisation_))
    e0 = torch.zeros(9, 0)
    sess = ort_session(to_onnx(model).SerializeToString())
    npnet = model.numpy_net

    def eager() -> None:
        net(xn, e0)

    def inference() -> None:
        with torch.inference_mode():
            net(xn, e0)

    timings = {
        "torch_eager": time_call(eager, args.repeat),
        "torch_inference_mode": time_call(inference, args.repeat),
        "onnxruntime": time_call(lambda: sess.run(None, {"grids": x9}), args.repeat),
        "numpy": time_call(lambda: npnet.forward(x9, np.zeros((9, 0), np.float32)), args.repeat),
        "predict_grids_default": time_call(lambda: model.predict_grids(x9), args.repeat),
    }
    fastest = min(("torch_eager", "torch_inference_mode", "onnxruntime", "numpy"), key=timings.__getitem__)
    print("forward of 9 grids (median, 1 thread):")
    for k, v in timings.items():
        print(f"  {k:24s} {v * 1e3:7.3f} ms   (eager / this: {timings['torch_eager'] / v:5.2f}×)")
    print(f"  fastest runtime: {fastest}; predict() uses '{SMALL_BATCH_RUNTIME}' for batches ≤ 64")

    # --- a whole node: features of the 9 successors + prediction
    node = None
    try:
        from joulepath.features.edges import EdgeBatch
        from joulepath.terrain import HeightMap, PointCloud, Terrain

        res = 1 / 16
        xs = np.arange(0, 12, res)
        X, Y = np.meshgrid(xs, xs)
        Z = 0.1 * X + 0.03 * np.sin(3 * X) * np.cos(2 * Y)
        terrain = Terrain(PointCloud(np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])), HeightMap(Z, res))
        rng = np.random.default_rng(0)
        starts = rng.uniform(4, 8, (64, 2))
        k = [0]

        def one_node() -> None:
            p = starts[k[0] % 64]
            k[0] += 1
            model.predict(EdgeBatch(np.tile([p[0], p[1], 0.3], (9, 1)), np.arange(9), terrain))

        node = time_call(one_node, max(args.repeat // 3, 50))
        print(f"node (edge_features of 9 successors on 256 pts/m² + predict): {node * 1e3:.3f} ms "
              f"(target ≤ 2 ms: {'met' if node <= 2e-3 else 'NOT met'})")
    except Exception as exc:  # features not available: report the model alone
        print(f"node timing skipped: {type(exc).__name__}: {exc}")

    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    out = {
        "machine": {"cpu_count": cores, "platform": platform.platform(), "torch": torch.__version__},
        "training": {"source": source, "n_train": n_train, "batch_size": 64, "epochs_timed": args.epochs,
                     "seconds_per_epoch_1_thread": e1, f"seconds_per_epoch_{cores}_threads": en,
                     "minutes_per_100_epochs_1_thread": 100 * e1 / 60, "ratio_1_over_all_threads": e1 / en},
        "forward_9_grids_seconds": timings,
        "forward_speedup_over_eager": {k: timings["torch_eager"] / v for k, v in timings.items()},
        "fastest_runtime": fastest,
        "predict_small_batch_runtime": SMALL_BATCH_RUNTIME,
        "node_seconds": node,
    }
    RESULTS.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
