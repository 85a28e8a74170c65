"""Model cards: a short Markdown description of a trained model (data, sizes, metrics) from its own metadata."""

from __future__ import annotations

from typing import Any

from joulepath.models.conv1d import Conv1DEnergyModel
from joulepath.models.ramp import RampModel


def _metrics_lines(metrics: dict[str, Any] | None) -> list[str]:
    if not metrics:
        return ["- metrics: not recorded"]
    out = ["| target | MAE [J] | MSE [J²] | R² |", "|---|---:|---:|---:|"]
    for t in ("consumption", "recovery", "total"):
        if t in metrics:
            m = metrics[t]
            out.append(f"| {t} | {m['mae']:.3f} | {m['mse']:.3f} | {m['r2']:.3f} |")
    return out


def _calibration_lines(model: Any) -> list[str]:
    """How the per-edge standard deviations of an ensemble or heteroscedastic head are recalibrated."""
    cal = getattr(model, "calibration_", {}) or {}
    parts = [f"{k} σ = sqrt(({c.a:.3f}·s)² + ({c.b:.3f} J)²)" for k, c in cal.items()]
    source = "the members' spread" if hasattr(model, "members_") else "the Gaussian head's σ"
    return [f"- uncertainty: per-edge std from {source} s, recalibrated on the validation split by maximum "
            "likelihood: " + "; ".join(parts)]


def _weights_text(meta: dict[str, Any]) -> str:
    """`` (family weights a 1, b 3)`` when the training mixture was weighted, else ``""``."""
    w = (meta.get("settings") or {}).get("family_weights")
    return f" (family weights {', '.join(f'{k} {v:g}' for k, v in w.items())})" if w else ""


def _origin_text(meta: dict[str, Any]) -> str:
    """`` (`joulepath train --head gaussian`, …)`` for a head that command trained (its metadata has settings)."""
    if not meta.get("settings"):
        return ""
    after = meta.get("resumed_after_epoch")
    return (" (`joulepath train --head gaussian`, resumable per epoch"
            f"{f'; resumed after epoch {after}' if after else ''})")


def model_card(model: Conv1DEnergyModel | RampModel | Any, title: str | None = None) -> str:
    """Markdown card of a fitted or loaded model (Conv1D, Conv1D ensemble or heteroscedastic head, RampModel):
    what it is, what it was trained on, how well it did, and how its uncertainty is calibrated."""
    from joulepath.models.ensemble import Conv1DEnsemble, HeteroscedasticConv1D

    lines = [f"## {title or model.name}", ""]
    if isinstance(model, Conv1DEnsemble):
        meta = dict(getattr(model, "metadata_", {}) or {})
        m0 = model.members_[0]
        n_params = sum(int(v.size) for v in m0.state().values())
        hp = m0.get_params()
        lines += [
            f"- architecture: deep ensemble of {len(model.members_)} paper Conv1D members (widths "
            f"{'-'.join(map(str, hp['widths']))}, FC {hp['fc_units']}; {n_params:,} parameters each), one batched "
            "forward; prediction = members' mean",
            f"- training: {meta.get('n_samples', '?')} samples from {', '.join(meta.get('datasets', [])) or '?'}, "
            f"member seeds {', '.join(str(m.seed) for m in model.members_)}, one split (seed {model.seed}), "
            f"{hp['epochs']} epochs, lr {hp['learning_rate']}",
            f"- rover spec: {getattr(model, 'spec_hash_', '?')}",
        ] + _calibration_lines(model)
        return "\n".join(lines) + "\n"
    if isinstance(model, HeteroscedasticConv1D):
        meta = dict(getattr(model, "metadata_", {}) or {})
        lines += [
            f"- architecture: paper Conv1D (widths {'-'.join(map(str, model.widths))}, FC {model.fc_units}) with a "
            "Gaussian head: means of E_c, E_r and log-variances of E_c, E_r, net (NLL after "
            f"{model.warmup} MSE epochs)",
            f"- training: {meta.get('n_samples', '?')} samples from {', '.join(meta.get('datasets', [])) or '?'}"
            f"{_weights_text(meta)}, {meta.get('epochs_run', model.epochs)} epochs, batch {model.batch_size}, "
            f"lr {model.learning_rate}, seed {model.seed}, {meta.get('train_seconds', '?')} s, "
            f"{meta.get('date', '?')}{_origin_text(meta)}",
            f"- rover spec: {getattr(model, 'spec_hash_', '?')}",
        ] + _calibration_lines(model)
        if meta.get("metrics"):
            lines += ["- validation split metrics (the means):", ""] + _metrics_lines(meta["metrics"])
        return "\n".join(lines) + "\n"
    if isinstance(model, Conv1DEnergyModel):
        model._check_fitted()
        meta = dict(getattr(model, "metadata_", {}) or {})
        n_params = sum(int(v.size) for v in model.state().values())
        hp = model.get_params()
        lines += [
            f"- architecture: paper Conv1D, widths {'-'.join(map(str, hp['widths']))}, FC {hp['fc_units']}, "
            f"{'grid + curvature + speed' if model.n_extra else 'grid only'}; {n_params:,} parameters",
            f"- training: {meta.get('n_samples', '?')} samples from {', '.join(meta.get('datasets', [])) or '?'}"
            f" (fraction {meta.get('fraction', 1.0)}), {meta.get('epochs_run', len(getattr(model, 'history_', [])))}"
            f" epochs, batch {hp['batch_size']}, lr {hp['learning_rate']}, seed {hp['seed']}, "
            f"{meta.get('train_seconds', '?')} s, {meta.get('date', '?')}",
            f"- rover spec: {getattr(model, 'spec_hash_', '?')}",
            "- validation split metrics:", "",
        ]
        lines += _metrics_lines(meta.get("metrics") or getattr(model, "val_metrics_", None))
    else:
        model._check_fitted()
        meta = dict(getattr(model, "metadata_", {}) or {})
        c = model.coef_
        lines += [
            f"- steady-state inclination model: a_g {c.a_g:.2f} N, a_rr {c.a_rr:.3f} N, a_k {c.a_k:.3f} N·m, "
            f"s {c.s:.3f} W; fitted on {getattr(model, 'n_samples_', '?')} samples of {meta.get('data', '?')}",
        ]
        h = getattr(model, "heuristic_", None)
        if h is not None:
            lines.append(f"- heuristic H = (G·θ + β)·d: G_up {h.G_up:.3f} J/m/°, G_down {h.G_down:.3f} J/m/°, "
                         f"β {h.beta:.3f} J/m (optimistic envelope of the fitting data)")
        lines += ["- metrics on the fitting data:", ""] + _metrics_lines(meta.get("metrics"))
    return "\n".join(lines) + "\n"
