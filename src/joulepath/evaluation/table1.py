"""The paper's Table I: per dataset and model, MAE, MSE and R² of consumption, recovery and total (net) energy.

``evaluate_table1(models, datasets)`` predicts every usable row of every dataset with every model and returns a
`Table1`, which renders as a Rich table, Markdown, the JSON document::

    {"datasets": {NAME: {"samples": n, "models": {MODEL: {"consumption": {"mae", "mse", "r2"},
                                                          "recovery": {...},
                                                          "total": {"mae", "mse", "r2",
                                                                    "interval_90": {"coverage", "mean_width"},
                                                                    "nll"}}}}}}

and predicted-vs-true scatter plots (one PNG per dataset) with a reliability diagram beside them
(``<dataset>-reliability.png``). The calibration entries (``interval_90``, ``nll``; `calibration_metrics`) score
each model's predictive distribution of the net energy: the standard deviation its prediction carries
(``EnergyPrediction.std_net``), else its ``predict_distribution`` (a model wrapped with its fitted
`ResidualSpread`, `joulepath.models.uncertainty.UncertainEnergyModel`); they are null for a model without one.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.evaluation.metrics import TARGETS, calibration_metrics, energy_metrics, reliability
from joulepath.fileio import check_writable_dir, write_text
from joulepath.models.base import EnergyModel, EnergyPrediction
from joulepath.models.data import DatasetArrays

PREDICT_CHUNK = 4096
"""Edges per ``predict`` call during evaluation."""
TARGET_TITLES = {"consumption": "Consumption", "recovery": "Recovery", "total": "Total"}
TARGET_SHORT = {"consumption": "Cons.", "recovery": "Rec.", "total": "Total"}


@dataclass
class DatasetResult:
    """One dataset's truths, every model's predictions and metrics."""

    name: str
    samples: int
    energy_consumed: np.ndarray
    energy_recovered: np.ndarray
    predictions: dict[str, EnergyPrediction] = field(default_factory=dict)
    metrics: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)
    distributions: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    """Model label → (mean (n,), std (n,)) of its net-energy predictive distribution [J], for models with one."""


@dataclass
class Table1:
    """Results of several models on several datasets (insertion order kept)."""

    datasets: list[DatasetResult]

    def to_json(self) -> dict[str, Any]:
        return {"datasets": {d.name: {"samples": d.samples, "models": d.metrics} for d in self.datasets}}

    def write_json(self, path: str | Path) -> Path:
        """Write `to_json` to ``path`` atomically (parents created); `OutputError` if it cannot be written."""
        return write_text(_parent_made(path), json.dumps(self.to_json(), indent=2) + "\n")

    def write_markdown(self, path: str | Path) -> Path:
        """Write `to_markdown` to ``path`` atomically (parents created); `OutputError` if it cannot be written."""
        return write_text(_parent_made(path), self.to_markdown())

    def write(self, directory: str | Path) -> dict[str, Path]:
        """Write ``table1.json``, ``table1.md`` and the scatter plots (`plot`, ``DIR/plots/``) into ``directory``,
        each atomically; `OutputError` if ``directory`` cannot be written. Returns ``{"json", "markdown"}``."""
        directory = _dir_made(directory)
        files = {"json": self.write_json(directory / "table1.json"),
                 "markdown": self.write_markdown(directory / "table1.md")}
        self.plot(directory / "plots")
        return files

    def _calibration_cells(self, m: dict[str, Any]) -> list[str]:
        cal = m["total"].get("interval_90")
        if not cal:
            return ["–", "–"]
        return [f"{cal['coverage']:.3f}", f"{m['total']['nll']:.2f}"]

    def _best(self, d: DatasetResult) -> dict[str, str]:
        """Per target, the model with the highest R² on dataset ``d`` (bold in the tables)."""
        return {t: max(d.metrics, key=lambda m: d.metrics[m][t]["r2"]) for t in TARGETS} if d.metrics else {}

    def to_markdown(self) -> str:
        head = ["Dataset", "Samples", "Model"] + [f"{TARGET_TITLES[t]} {k}" for t in TARGETS
                                                  for k in ("MAE", "MSE", "R²")] + ["90 % cov.", "NLL"]
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * 3 + "---:|" * 11]
        lines += ["| " + " | ".join(cells) + " |" for cells, _ in self._rows("**{}**")]
        return "\n".join(lines) + "\n"

    def _rows(self, bold: str) -> Iterator[tuple[list[str], bool]]:
        """(cells, last row of its dataset) of every table row; the best R² per target formatted with ``bold``."""
        for d in self.datasets:
            best = self._best(d)
            for i, (model, m) in enumerate(d.metrics.items()):
                cells = [d.name if i == 0 else "", str(d.samples) if i == 0 else "", model]
                for t in TARGETS:
                    r2 = f"{m[t]['r2']:.3f}"
                    cells += [f"{m[t]['mae']:.3f}", f"{m[t]['mse']:.3f}",
                              bold.format(r2) if best.get(t) == model and len(d.metrics) > 1 else r2]
                cells += self._calibration_cells(m)
                yield cells, i == len(d.metrics) - 1

    def rich_table(self) -> Any:
        from rich.table import Table

        table = Table(title="Energy estimation results (paper Table I)", show_lines=False)
        for col in ("Dataset", "Samples", "Model"):
            table.add_column(col, justify="left" if col != "Samples" else "right")
        for t in TARGETS:
            for k in ("MAE", "MSE", "R²"):
                table.add_column(f"{TARGET_SHORT[t]} {k}", justify="right")
        table.add_column("90% cov.", justify="right")
        table.add_column("NLL", justify="right")
        for cells, last in self._rows("[bold]{}[/]"):
            table.add_row(*cells, end_section=last)
        return table

    def plot(self, directory: str | Path) -> list[Path]:
        """Predicted-vs-true scatter plots, ``DIR/<dataset>.png`` (rows: models; columns: the three targets), and
        for datasets where some model has a predictive distribution its reliability diagram,
        ``DIR/<dataset>-reliability.png`` (`joulepath.evaluation.figures.plot_reliability`)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from joulepath.evaluation.figures import plot_reliability, savefig

        directory = _dir_made(directory)
        paths = []
        for d in self.datasets:
            models = list(d.predictions)
            fig, axes = plt.subplots(len(models), 3, figsize=(11, 3.4 * len(models)), squeeze=False)
            truth = {"consumption": d.energy_consumed, "recovery": d.energy_recovered,
                     "total": d.energy_consumed - d.energy_recovered}
            for r, model in enumerate(models):
                p = d.predictions[model]
                pred = {"consumption": p.energy_consumed, "recovery": p.energy_recovered, "total": p.net}
                for c, t in enumerate(TARGETS):
                    ax = axes[r, c]
                    ax.scatter(truth[t], pred[t], s=float(np.clip(3000 / max(d.samples, 1), 2, 14)), alpha=0.5,
                               linewidths=0)
                    lo = float(min(truth[t].min(), pred[t].min()))
                    hi = float(max(truth[t].max(), pred[t].max()))
                    ax.plot([lo, hi], [lo, hi], color="k", lw=0.8)
                    ax.set_title(f"{model} — {TARGET_TITLES[t]} (R² {d.metrics[model][t]['r2']:.3f})", fontsize=9)
                    ax.set_xlabel("true [J]")
                    ax.set_ylabel("predicted [J]")
            fig.suptitle(f"{d.name} ({d.samples} samples)")
            fig.tight_layout()
            path = directory / f"{_safe(d.name)}.png"
            paths.append(savefig(fig, path, dpi=110))
            if d.distributions:
                truth_net = d.energy_consumed - d.energy_recovered
                curves = {m: reliability(truth_net, mu, sd) for m, (mu, sd) in d.distributions.items()}
                notes = {m: (f"90 %: {d.metrics[m]['total']['interval_90']['coverage']:.2f}, "
                             f"NLL {d.metrics[m]['total']['nll']:.2f}") for m in d.distributions}
                paths.append(plot_reliability(curves, directory / f"{_safe(d.name)}-reliability.png",
                                              title=f"{d.name}: net-energy intervals", extra=notes))
        return paths


def _dir_made(directory: str | Path) -> Path:
    """``directory``, created if missing; `OutputError` (one line) when it is a file or cannot be written."""
    directory = Path(directory)
    check_writable_dir(directory)
    directory.mkdir(parents=True, exist_ok=True)
    return directory


def _parent_made(path: str | Path) -> Path:
    path = Path(path)
    _dir_made(path.parent)
    return path


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name) or "dataset"


def predict_dataset(model: EnergyModel, data: DatasetArrays, chunk: int = PREDICT_CHUNK) -> EnergyPrediction:
    """Predictions of ``model`` for every row of ``data``, ``chunk`` edges per call (standard deviations kept when
    every chunk has them).

    A `SimulatorModel` without its own timestep simulates at the dataset's collection timestep.
    """
    from joulepath.models.sim import SimulatorModel

    if isinstance(model, SimulatorModel) and model.timestep is None and data.timestep is not None:
        model = model.with_timestep(data.timestep)
    edges = data.edges()
    parts = [model.predict(edges.subset(slice(i, i + chunk))) for i in range(0, len(edges), chunk)]
    if not parts:
        return EnergyPrediction(np.zeros(0), np.zeros(0))

    def cat(attr: str) -> np.ndarray | None:
        arrays = [getattr(p, attr) for p in parts]
        return None if any(a is None for a in arrays) else np.concatenate(arrays)

    return EnergyPrediction(cat("energy_consumed"), cat("energy_recovered"), cat("std_consumed"),  # type: ignore[arg-type]
                            cat("std_recovered"), cat("std_net"))


def predict_distribution_dataset(model: EnergyModel, data: DatasetArrays, prediction: EnergyPrediction | None = None,
                                 chunk: int = PREDICT_CHUNK) -> tuple[np.ndarray, np.ndarray] | None:
    """(mean (n,), std (n,)) [J] of ``model``'s net-energy predictive distribution on every row of ``data``, or None.

    From ``prediction.std_net`` when the model's prediction (``prediction``, else `predict_dataset`) carries one,
    else from ``model.predict_distribution`` (chunked like `predict_dataset`); None for a model with neither.
    """
    p = predict_dataset(model, data, chunk) if prediction is None else prediction
    if p.std_net is not None:
        return np.asarray(p.net, dtype=np.float64), np.asarray(p.std_net, dtype=np.float64)
    dist = getattr(model, "predict_distribution", None)
    if dist is None:
        return None
    edges = data.edges()
    parts = [dist(edges.subset(slice(i, i + chunk))) for i in range(0, len(edges), chunk)]
    return (np.concatenate([np.asarray(q.net, dtype=np.float64) for q, _ in parts]),
            np.concatenate([np.asarray(s, dtype=np.float64) for _, s in parts]))


def evaluate_table1(models: Mapping[str, EnergyModel], datasets: Sequence[DatasetArrays],
                    progress: Callable[[str, str], None] | None = None) -> Table1:
    """Table I for ``models`` (label → model) on ``datasets``; ``progress(dataset, model)`` before each run."""
    results = []
    for data in datasets:
        res = DatasetResult(data.name, len(data), data.energy_consumed, data.energy_recovered)
        for label, model in models.items():
            if progress is not None:
                progress(data.name, label)
            p = predict_dataset(model, data)
            res.predictions[label] = p
            m: dict[str, dict[str, Any]] = energy_metrics(data.energy_consumed, data.energy_recovered,
                                                          p.energy_consumed, p.energy_recovered)
            dist = predict_distribution_dataset(model, data, p)
            if dist is not None and np.all(dist[1] > 0):
                res.distributions[label] = dist
                m["total"].update(calibration_metrics(data.energy_consumed - data.energy_recovered, *dist))
            else:
                m["total"].update({"interval_90": None, "nll": None})
            res.metrics[label] = m
        results.append(res)
    return Table1(results)


def with_spreads(models: Mapping[str, EnergyModel], sources: Sequence[str]) -> dict[str, EnergyModel]:
    """``models`` (label → model, in the order of ``sources``, the names or paths they were loaded from) with each
    one that has a fitted `ResidualSpread` (the shipped ``<name>.spread.json``, or ``<file>.spread.json`` beside a
    model file) wrapped in `UncertainEnergyModel`, so Table I scores its predictive distribution too.

    Models whose own predictions carry a standard deviation, the simulator and models without a spread file pass
    unchanged (the wrapper's ``predict`` is the model's own, so the Table I metrics do not change).
    """
    from joulepath.errors import ModelFileError
    from joulepath.models.sim import SimulatorModel
    from joulepath.models.uncertainty import with_uncertainty

    out: dict[str, EnergyModel] = {}
    for (label, model), source in zip(models.items(), sources, strict=True):
        if isinstance(model, SimulatorModel) or hasattr(model, "predict_distribution") or getattr(
                model, "predicts_std", False):
            out[label] = model
            continue
        try:
            out[label] = with_uncertainty(model, source)
        except ModelFileError:
            out[label] = model
    return out
