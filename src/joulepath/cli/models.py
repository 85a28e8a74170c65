"""Commands of the models stage: ``train``, ``fit-ramp``, ``evaluate``, ``export-onnx``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from joulepath.cli import app, console, err_console
from joulepath.errors import ModelFileError


def _load(dirs: list[Path], label: str = "features") -> list:
    """``load_datasets`` of ``dirs``, with a progress bar while features are computed, then one line per dataset."""
    from joulepath.models.data import load_datasets

    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=console, transient=True) as prog:
        task = prog.add_task(f"[cyan]{label}[/]", total=None)

        def report(path: Path, done: int, total: int) -> None:
            prog.update(task, description=f"[cyan]{label}[/] {path.name}", completed=done, total=total)

        sets = load_datasets(dirs, progress=report)
    for d in sets:
        dropped = f", {d.n_untraversable} untraversable dropped" if d.n_untraversable else ""
        console.print(f"{d.path}: {len(d)} samples{dropped}")
    return sets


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
    resume: Annotated[bool, typer.Option(
        "--resume", help="Continue an interrupted run from OUT.resume (same options; bit-identical result).")] = False,
    family_weight: Annotated[list[float] | None, typer.Option(
        "--family-weight", help="Loss share of each --data's family (repeat, in --data order).")] = None,
    members: Annotated[int, typer.Option(
        "--members", help="Train a deep ensemble of this many members (1: one model).")] = 1,
    head: Annotated[str, typer.Option(
        "--head", help="mean (paper: E_c, E_r) or gaussian (means + log-variances, NLL).")] = "mean",
    warmup: Annotated[int | None, typer.Option(
        "--warmup", help="--head gaussian: mean-only (MSE) epochs before the NLL (default 10).")] = None,
) -> None:
    """Train a Conv1D energy model on collected datasets (MSE, RMSprop, random 80/20 split).

    --members K (≥ 2) trains a deep ensemble (OUT.member<k>.ckpt each, resumable, then OUT with the calibrated
    per-edge standard deviations). --head gaussian trains one heteroscedastic Conv1D instead (per-edge standard
    deviations from its own variance head, recalibrated on the validation split), resumable the same way.
    --family-weight W (once per --data) gives each dataset's family that share of
    the loss whatever its size (a training mixture); without it every row weighs the same, as in the paper.

    Every finished epoch is saved to OUT.resume (removed once OUT is written), so a killed or interrupted run
    continues with the same options plus --resume. Two runs into one --out at once are refused.
    """
    from joulepath.models.resume import output_lock, resume_path
    from joulepath.models.training import check_model_out, check_train_options, join_datasets, train_conv1d

    options = {"epochs": epochs, "seed": seed, "patience": patience, "batch_size": batch_size,
               "learning_rate": learning_rate, "threads": threads}
    check_model_out(out, ".ckpt")
    with output_lock(out):  # first: a run in progress is reported as such, not as its resume file
        given = {} if warmup is None and head != "gaussian" else {"warmup": 10 if warmup is None else warmup}
        check_train_options(variant=variant, fraction=fraction, out=out, resume=resume, head=head, members=members,
                            **options, **given)
        joined = join_datasets(_load(data))
        rpath = resume_path(out)
        what = f"{variant} with a gaussian head" if head == "gaussian" else variant
        console.print(f"training {what} on {fraction:.0%} of the 80 % training split of {len(joined)} samples, "
                      f"{epochs} epochs, seed {seed}")
        with Progress(TextColumn("[cyan]train[/]"), BarColumn(), MofNCompleteColumn(),
                      TextColumn("train loss [bold]{task.fields[train]}[/]  val loss [bold]{task.fields[val]}[/]"),
                      TimeElapsedColumn(), TimeRemainingColumn(), console=console) as prog:
            task = prog.add_task("epochs", total=epochs, train="–", val="–")

            def cb(epoch: int, tl: float, vl: float) -> None:
                prog.update(task, completed=epoch, train=f"{tl:.4f}", val=f"{vl:.4f}")

            try:
                if members > 1:
                    from joulepath.models.training import train_ensemble

                    prog.update(task, total=epochs * members)
                    done = [0]

                    def cb_all(epoch: int, tl: float, vl: float) -> None:
                        done[0] += 1
                        prog.update(task, completed=done[0], train=f"{tl:.4f}", val=f"{vl:.4f}")

                    ens = train_ensemble(joined, out, members=members, variant=variant, fraction=fraction,
                                         resume=resume, callback=cb_all, family_weights=family_weight or None,
                                         **options)
                elif head == "gaussian":
                    from joulepath.models.training import train_gaussian_head

                    options.pop("patience")
                    model = train_gaussian_head(joined, out, variant=variant, resume=resume, callback=cb,
                                                warmup=given["warmup"],
                                                family_weights=family_weight or None, **options)
                else:
                    model = train_conv1d(joined, out, variant=variant, fraction=fraction, resume=resume,
                                         callback=cb, family_weights=family_weight or None, **options)
            except KeyboardInterrupt:
                prog.stop()
                saved = (f"the finished epochs are saved in {rpath}; continue with the same options and --resume"
                         if rpath.exists() else "no epoch had finished, nothing to resume")
                err_console.print(f"interrupted: {saved}")
                raise typer.Exit(130) from None
    if members > 1:
        cal = ens.calibration_["net"]
        console.print(f"wrote {out}: ensemble of {members} (members {', '.join(ens.metadata_['members'])}); "
                      f"net σ = sqrt(({cal.a:.2f}·spread)² + ({cal.b:.2f} J)²) on the validation split")
        return
    if model.resumed_ == "finished":
        console.print(f"{out} is already trained with these settings; nothing to do")
        return
    if model.resumed_ is not None:
        console.print(f"resumed after epoch {model.resumed_} from {rpath}")
    elif resume:
        console.print(f"--resume: there was no {rpath}, so training started at epoch 1")
    m, secs = model.val_metrics_, model.metadata_["train_seconds"]
    console.print(f"wrote {out}: validation R² consumption {m['consumption']['r2']:.3f}, "
                  f"recovery {m['recovery']['r2']:.3f}, total {m['total']['r2']:.3f} "
                  f"({secs:.0f} s, {secs / max(len(model.history_), 1):.2f} s/epoch)")
    if head == "gaussian":
        cal = model.calibration_["net"]
        console.print(f"net σ = sqrt(({cal.a:.2f}·head σ)² + ({cal.b:.2f} J)²) on the validation split")


@app.command("fit-ramp")
def fit_ramp(
    data: Annotated[Path, typer.Option("--data", help="Ramps dataset directory.")],
    out: Annotated[Path, typer.Option("--out", help="RampModel file to write (ramp.json).")],
) -> None:
    """Fit the RampModel's coefficients and the planner's heuristic constants (G_up, G_down, β) on ramps data."""
    from joulepath.models import training

    training.check_model_out(out, ".json")
    (d,) = _load([data])
    model = training.fit_ramp(d, out)
    c, h, m = model.coef_, model.heuristic_, model.metadata_["metrics"]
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
    """Print the paper's Table I (MAE, MSE, R² of consumption, recovery, total) for models on datasets, and the
    90 % interval coverage and NLL of the net energy for models with an uncertainty (a fitted spread file)."""
    from joulepath.evaluation.table1 import evaluate_table1, with_spreads
    from joulepath.models import load_models
    from joulepath.models.training import validation_rows

    models = with_spreads(load_models(model), model)
    sets = _load(data)
    if val_split_of is not None:
        sets = validation_rows(sets, val_split_of)
    with console.status("evaluating") as status:
        table = evaluate_table1(models, sets, progress=lambda ds, m: status.update(f"evaluating {m} on {ds}"))
    console.print(table.rich_table())
    if json_out:
        console.print(f"wrote {table.write_json(json_out)}")
    if markdown:
        table.write_markdown(markdown)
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
    from joulepath.models.onnx import onnx_parity

    m = load_model(model)
    if not isinstance(m, Conv1DEnergyModel):
        raise ModelFileError(f"--model {model}: only Conv1D models export to ONNX (got {m.name})")
    m.export_onnx(out)
    console.print(f"wrote {out} (onnxruntime vs torch: max relative difference {onnx_parity(m, out):.1e})")
