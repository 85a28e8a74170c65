"""Commands of the models stage: ``train``, ``fit-ramp``, ``evaluate``, ``export-onnx``."""

from __future__ import annotations

import datetime as _dt
import time
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from joulepath.cli import app, console
from joulepath.errors import DatasetError, JoulepathError, ModelFileError


def _load(dirs: list[Path], label: str = "features") -> list:
    from joulepath.models.data import load_dataset

    out = []
    for d in dirs:
        with Progress(TextColumn(f"[cyan]{label}[/] {d.name}"), BarColumn(), MofNCompleteColumn(),
                      TimeElapsedColumn(), console=console, transient=True) as prog:
            task = prog.add_task("", total=None)

            def report(done: int, total: int, prog: Progress = prog, task: int = task) -> None:
                prog.update(task, completed=done, total=total)

            data = load_dataset(d, progress=report)
        dropped = f", {data.n_untraversable} untraversable dropped" if data.n_untraversable else ""
        console.print(f"{d}: {len(data)} samples{dropped}")
        out.append(data)
    return out


def _unique(names: list[str]) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for n in names:
        seen[n] = seen.get(n, 0) + 1
        out.append(n if seen[n] == 1 else f"{n}#{seen[n]}")
    return out


@app.command()
def train(
    data: Annotated[list[Path], typer.Option("--data", help="Dataset directory (repeatable).")],
    out: Annotated[Path, typer.Option("--out", help="Checkpoint to write (.ckpt).")],
    fraction: Annotated[float, typer.Option("--fraction", help="Fraction of the training split (0.25).")] = 1.0,
    epochs: Annotated[int, typer.Option("--epochs", help="Training epochs (paper: 100).")] = 100,
    variant: Annotated[str, typer.Option("--variant", help="conv1d (paper) or conv1d+.")] = "conv1d",
    seed: Annotated[int, typer.Option("--seed", help="Seed: subset, split, weights, batches.")] = 0,
    patience: Annotated[int | None, typer.Option("--patience", help="Stop after N epochs without gain.")] = None,
    batch_size: Annotated[int, typer.Option("--batch-size", help="Mini-batch size (paper: 64).")] = 64,
    learning_rate: Annotated[float, typer.Option("--lr", help="RMSprop learning rate (paper: 1e-4).")] = 1e-4,
    threads: Annotated[int, typer.Option("--threads", help="Torch threads while training.")] = 1,
) -> None:
    """Train a Conv1D energy model on collected datasets (MSE, RMSprop, random 80/20 split)."""
    from joulepath.models import Conv1DEnergyModel
    from joulepath.rover import default_spec

    if variant not in ("conv1d", "conv1d+"):
        raise JoulepathError(f"--variant must be conv1d or conv1d+, got {variant!r}")
    if not 0.0 < fraction <= 1.0:
        raise JoulepathError(f"--fraction must be in (0, 1], got {fraction}")
    if out.suffix != ".ckpt":
        raise ModelFileError(f"--out {out}: a checkpoint file must end in .ckpt")
    sets = _load(data)
    grids = np.concatenate([d.features.grids for d in sets])
    ec = np.concatenate([d.energy_consumed for d in sets])
    er = np.concatenate([d.energy_recovered for d in sets])
    curv = np.concatenate([d.curvature for d in sets])
    speed = np.concatenate([d.speed for d in sets])
    names = _unique([d.name for d in sets])
    owner = np.concatenate([np.full(len(d), i) for i, d in enumerate(sets)])
    ids = np.concatenate([d.sample_id for d in sets])
    n = grids.shape[0]
    if n < 5:
        raise DatasetError(f"only {n} usable samples in {', '.join(map(str, data))}; collect more")
    model = Conv1DEnergyModel(variant=variant, epochs=epochs, batch_size=batch_size, learning_rate=learning_rate,
                              train_fraction=fraction, seed=seed, patience=patience, num_threads=threads)
    console.print(f"training {variant} on {fraction:.0%} of the 80 % training split of {n} samples, "
                  f"{epochs} epochs, seed {seed}")
    t0 = time.perf_counter()
    with Progress(TextColumn("[cyan]train[/]"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("train loss [bold]{task.fields[train]}[/]  val loss [bold]{task.fields[val]}[/]"),
                  TimeElapsedColumn(), TimeRemainingColumn(), console=console) as prog:
        task = prog.add_task("epochs", total=epochs, train="–", val="–")

        def cb(epoch: int, tl: float, vl: float) -> None:
            prog.update(task, completed=epoch, train=f"{tl:.4f}", val=f"{vl:.4f}")

        model.fit(grids, ec, er, curvature=curv, speed=speed, callback=cb)
    meta = {
        "data": [str(p) for p in data], "datasets": names, "n_samples": int(model.n_train_ + model.n_val_),
        "n_available": int(n), "fraction": fraction, "epochs": epochs, "epochs_run": len(model.history_),
        "seed": seed, "patience": patience, "metrics": model.val_metrics_, "n_train": model.n_train_,
        "n_val": model.n_val_, "train_seconds": round(time.perf_counter() - t0, 2),
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
    val = model.val_index_
    split = {names[i]: ids[val[owner[val] == i]] for i in range(len(sets))}
    model.save(out, metadata=meta, spec_hash=default_spec().hash, val_split=split)
    m = model.val_metrics_
    console.print(f"wrote {out}: validation R² consumption {m['consumption']['r2']:.3f}, "
                  f"recovery {m['recovery']['r2']:.3f}, total {m['total']['r2']:.3f} "
                  f"({meta['train_seconds']:.0f} s, {meta['train_seconds'] / max(len(model.history_), 1):.2f} s/epoch)")


@app.command("fit-ramp")
def fit_ramp(
    data: Annotated[Path, typer.Option("--data", help="Ramps dataset directory.")],
    out: Annotated[Path, typer.Option("--out", help="RampModel file to write (ramp.json).")],
) -> None:
    """Fit the RampModel's coefficients and the planner's heuristic constants (G_up, G_down, β) on ramps data."""
    from joulepath.evaluation.metrics import energy_metrics
    from joulepath.models import RampModel
    from joulepath.models.data import chord_inclination

    if out.suffix != ".json":
        raise ModelFileError(f"--out {out}: a RampModel file must end in .json")
    (d,) = _load([data])
    model = RampModel(spec=d.spec, lattice=d.lattice).fit(d.features.pitch, d.features.roll, d.curvature,
                                                        d.energy_consumed, d.energy_recovered, d.speed)
    theta, dist = chord_inclination(d)
    model.fit_heuristic(theta, dist, d.energy_consumed - d.energy_recovered)
    p = model.predict_arrays(d.features.pitch, d.features.roll, d.curvature, d.speed)
    m = energy_metrics(d.energy_consumed, d.energy_recovered, p.energy_consumed, p.energy_recovered)
    model.save(out, metadata={"data": str(data), "metrics": m,
                              "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")})
    c, h = model.coef_, model.heuristic_
    console.print(f"RampModel on {len(d)} samples: a_g {c.a_g:.2f} N, a_rr {c.a_rr:.3f} N, a_k {c.a_k:.3f} N·m, "
                  f"s {c.s:.3f} W; R² consumption {m['consumption']['r2']:.3f}, recovery {m['recovery']['r2']:.3f},"
                  f" total {m['total']['r2']:.3f}")
    console.print(f"heuristic H = (G·θ + β)·d: G_up {h.G_up:.3f} J/m/°, G_down {h.G_down:.3f} J/m/°, "
                  f"β {h.beta:.3f} J/m")
    console.print(f"wrote {out}")


@app.command()
def evaluate(
    model: Annotated[list[str], typer.Option("--model", help="Model path or conv1d|conv1d+|ramp|sim.")],
    data: Annotated[list[Path], typer.Option("--data", help="Dataset directory (repeatable).")],
    json_out: Annotated[Path | None, typer.Option("--json", help="Write the table as JSON.")] = None,
    markdown: Annotated[Path | None, typer.Option("--markdown", help="Write the table as Markdown.")] = None,
    plots: Annotated[Path | None, typer.Option("--plots", help="Directory for scatter plots.")] = None,
    val_split_of: Annotated[
        Path | None, typer.Option("--val-split-of", help="Use only this checkpoint's validation rows.")] = None,
) -> None:
    """Print the paper's Table I (MAE, MSE, R² of consumption, recovery, total) for models on datasets."""
    from joulepath.evaluation.table1 import evaluate_table1
    from joulepath.models import MODEL_NAMES, load_model

    labels = _unique([m if m in MODEL_NAMES else Path(m).stem for m in model])
    models = {label: load_model(m) for label, m in zip(labels, model, strict=True)}
    sets = _load(data)
    for name, d in zip(_unique([d.name for d in sets]), sets, strict=True):
        d.name = name
    if val_split_of is not None:
        from joulepath.models.checkpoint import load_checkpoint

        split = getattr(load_checkpoint(val_split_of), "val_split_", {})
        for i, d in enumerate(sets):
            if d.name in split:
                sets[i] = d.take(np.flatnonzero(np.isin(d.sample_id, split[d.name])))
                sets[i].name = f"{d.name} (val)"
        if not any(d.name.endswith(" (val)") for d in sets):
            raise DatasetError(f"--val-split-of {val_split_of}: none of the datasets was used to train it "
                               f"(it holds {', '.join(split) or 'no split'})")
    with console.status("evaluating") as status:
        table = evaluate_table1(models, sets, progress=lambda ds, m: status.update(f"evaluating {m} on {ds}"))
    console.print(table.rich_table())
    if json_out:
        console.print(f"wrote {table.write_json(json_out)}")
    if markdown:
        markdown.parent.mkdir(parents=True, exist_ok=True)
        markdown.write_text(table.to_markdown())
        console.print(f"wrote {markdown}")
    if plots:
        for p in table.plot(plots):
            console.print(f"wrote {p}")


@app.command("export-onnx")
def export_onnx(
    model: Annotated[str, typer.Option("--model", help="Conv1D checkpoint or shipped name (conv1d, conv1d+).")],
    out: Annotated[Path, typer.Option("--out", help="ONNX file to write.")],
) -> None:
    """Export a Conv1D model (normalisation, network, clip) to ONNX; checks onnxruntime parity."""
    from joulepath.models import Conv1DEnergyModel, load_model
    from joulepath.models.onnx import ort_session

    m = load_model(model)
    if not isinstance(m, Conv1DEnergyModel):
        raise ModelFileError(f"--model {model}: only Conv1D models export to ONNX (got {m.name})")
    m.export_onnx(out)
    rng = np.random.default_rng(0)
    g = rng.normal(0.0, 0.05, (64, 32, 8)).astype(np.float32)
    k = rng.uniform(-1.14, 1.14, 64)
    feeds = {"grids": g}
    if m.n_extra:
        feeds["extra"] = np.stack([k, np.full(64, 0.2)], axis=1).astype(np.float32)
    got = ort_session(out).run(None, feeds)[0]
    ref = m.predict_grids(g, curvature=k, speed=0.2, runtime="torch")
    want = np.stack([ref.energy_consumed, ref.energy_recovered], axis=1)
    err = float(np.abs(got - want).max() / max(np.abs(want).max(), 1e-9))
    console.print(f"wrote {out} (onnxruntime vs torch: max relative difference {err:.1e})")
