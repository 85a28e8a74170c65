"""Which per-edge uncertainty is best calibrated at an affordable node-time cost (issue 12; docs/models.md)?

Compares, trained on the same small flat + MET mixture and scored on held-out sets (other seeds, other families):

* ``single+spread``: one Conv1D with the model-agnostic `ResidualSpread` fitted on its validation residuals;
* ``ensemble``: a 5-member `Conv1DEnsemble` (one batched numpy forward), spread recalibrated on the validation split;
* ``hetero``: `HeteroscedasticConv1D` (Gaussian NLL head), recalibrated the same way;
* the shipped ``conv1d`` and ``ramp`` with their shipped spreads, for reference.

Per method and held-out set: 90 % interval coverage and mean width, NLL, total MAE and R²; and the forward cost,
ms per 1000 edges and per 9-edge planner node, against the single model in the same run.

Data (not committed; regenerate, 20 m maps at 6.25 cm; ``J="joulepath"``)::

    $J terrain generate -f ramps -p pitch=0 -p roll=0 --size 20 --seed 0 -o flat.npz
    $J terrain generate -f met --size 20 --seed 700 -o met-tr.npz
    $J terrain generate -f met --size 20 --seed 701 -p rock_density=0.9 -o met-ho.npz
    $J terrain generate -f utias --size 20 --seed 702 -o utias.npz
    $J terrain generate -f gravelpit --size 20 --seed 703 -o gravelpit.npz
    $J collect -t flat.npz -n 400 -s 1 -o flat-tr            # training, 1 ms step
    $J collect -t met-tr.npz -n 1600 -s 2 -o met-tr   # interrupted after 2 shards; copied to met-tr512 with
    #   the manifest cut to n_trajectories 512 (complete): the first 512 samples of that run
    $J collect -t utias.npz -n 320 -s 4 --timestep 0.002 -o utias-ho      # held out, 2 ms step
    $J collect -t flat.npz -n 320 -s 6 --timestep 0.002 -o flat-ho
    $J collect -t gravelpit.npz -n 320 -s 5 --timestep 0.002 -o gravelpit-ho
    $J collect -t met-ho.npz -n 320 -s 3 --timestep 0.002 -o met-ho

Then::

    nice -n 19 env PYTHONPATH=src python benchmarks/calibration.py train --train DIR [DIR …] --models M_DIR
    nice -n 19 env PYTHONPATH=src python benchmarks/calibration.py eval --models M_DIR --test DIR [DIR …] \
        --out benchmarks/results/calibration.json
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: one BLAS thread, like the planner's node loop
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from joulepath.evaluation.metrics import calibration_metrics
from joulepath.metrics import energy_metrics
from joulepath.models import Conv1DEnergyModel, load_model
from joulepath.models.data import load_datasets
from joulepath.models.ensemble import Conv1DEnsemble, HeteroscedasticConv1D, save_uncertain
from joulepath.models.training import join_datasets
from joulepath.models.uncertainty import ResidualSpread, UncertainEnergyModel, spread_features, with_uncertainty

COMMON = {"epochs": 100, "learning_rate": 1e-3, "num_threads": 1}


def train(args: argparse.Namespace) -> None:
    sets = load_datasets(args.train)
    data = join_datasets(sets)
    out = Path(args.models)
    out.mkdir(parents=True, exist_ok=True)
    log: dict = {"train": [str(p) for p in args.train], "n": len(data)}
    t = time.perf_counter()
    ens = Conv1DEnsemble(n_members=args.members, seed=0, **COMMON).fit(data.grids, data.energy_consumed,
                                                                       data.energy_recovered)
    log["ensemble_s"] = time.perf_counter() - t
    save_uncertain(ens, out / "ensemble.ckpt")
    single = ens.members_[0]  # seed 0, the shared split: exactly the single model
    single.save(out / "single.ckpt")
    # ResidualSpread of the single model on its validation rows
    v = single.val_index_
    owner = data.owner[v]
    feats, resid = [], []
    for i, d in enumerate(sets):
        rows = np.flatnonzero(np.isin(d.sample_id, data.sample_id[v[owner == i]]))
        sub = d.take(rows)
        edges = sub.edges()
        p = single.predict(edges)
        feats.append(spread_features(edges, p))
        resid.append(sub.energy_consumed - sub.energy_recovered - p.net)
    spread = ResidualSpread().fit(np.concatenate(feats), np.concatenate(resid))
    spread.save(out / "single.spread.json")
    t = time.perf_counter()
    het = HeteroscedasticConv1D(seed=0, **COMMON).fit(data.grids, data.energy_consumed, data.energy_recovered)
    log["hetero_s"] = time.perf_counter() - t
    save_uncertain(het, out / "hetero.ckpt")
    (out / "train.json").write_text(json.dumps(log, indent=2))


def _timing(fn, grids: np.ndarray, repeat: int = 7) -> float:
    best = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn(grids)
        best.append(time.perf_counter() - t)
    return float(np.median(best)) * 1e3


def evaluate(args: argparse.Namespace) -> None:
    mdir = Path(args.models)
    ens = load_model(mdir / "ensemble.ckpt")
    het = load_model(mdir / "hetero.ckpt")
    single = Conv1DEnergyModel.load(mdir / "single.ckpt")
    methods = {
        "single+spread": UncertainEnergyModel(single, ResidualSpread.load(mdir / "single.spread.json")),
        "ensemble": ens,
        "hetero": het,
        "shipped conv1d+spread": with_uncertainty(load_model("conv1d"), "conv1d"),
        "shipped ramp+spread": with_uncertainty(load_model("ramp"), "ramp"),
    }
    result: dict = {"train": json.loads((mdir / "train.json").read_text()), "sets": {}}
    for d in load_datasets(args.test):
        edges = d.edges()
        truth = d.energy_consumed - d.energy_recovered
        row = {}
        for name, m in methods.items():
            if hasattr(m, "predict_distribution"):
                p = m.predict(edges)
                q, std = m.predict_distribution(edges)
                mean = q.net
            else:
                p = m.predict(edges)
                mean, std = p.net, p.std_net
            em = energy_metrics(d.energy_consumed, d.energy_recovered, p.energy_consumed, p.energy_recovered)
            row[name] = {"total_mae": em["total"]["mae"], "total_r2": em["total"]["r2"],
                         "mean_abs_net": float(np.mean(np.abs(truth))), **calibration_metrics(truth, mean, std)}
        result["sets"][d.name] = {"samples": len(d), "methods": row}
        print(d.name, len(d), json.dumps(row, indent=1))
    # forward cost on 1000 and 9 grids of the last test set, same process, 1 thread
    import torch

    torch.set_num_threads(1)
    g = np.resize(d.features.grids, (1000, 32, 8))
    e0 = edges.subset(np.arange(min(9, len(edges))))
    costs = {
        "single (numpy ≤64, torch >64)": (_timing(single.predict_grids, g),
                                          _timing(single.predict_grids, g[:9], 51)),
        "single numpy": (_timing(lambda x: single.predict_grids(x, runtime="numpy"), g),
                         _timing(lambda x: single.predict_grids(x, runtime="numpy"), g[:9], 51)),
        "single+spread": (_timing(lambda x: methods["single+spread"].predict_distribution(edges.subset(
            np.resize(np.arange(len(edges)), x.shape[0]))), g), _timing(
            lambda x: methods["single+spread"].predict_distribution(e0), g[:9], 51)),
        f"ensemble x{len(ens.members_)} (one batched numpy pass)": (_timing(ens.predict_grids, g),
                                                                    _timing(ens.predict_grids, g[:9], 51)),
        "hetero (numpy)": (_timing(het.predict_grids, g), _timing(het.predict_grids, g[:9], 51)),
    }
    result["cost_ms"] = {k: {"per_1000_edges": a, "per_9_edge_node": b} for k, (a, b) in costs.items()}
    print(json.dumps(result["cost_ms"], indent=1))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train")
    t.add_argument("--train", nargs="+", required=True)
    t.add_argument("--models", required=True)
    t.add_argument("--members", type=int, default=5)
    e = sub.add_parser("eval")
    e.add_argument("--models", required=True)
    e.add_argument("--test", nargs="+", required=True)
    e.add_argument("--out", required=True)
    args = ap.parse_args()
    train(args) if args.cmd == "train" else evaluate(args)


if __name__ == "__main__":
    main()
