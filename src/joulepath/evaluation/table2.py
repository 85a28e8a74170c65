"""The paper's Table II (planner integration results): the experiment (`run_table2`), its aggregation (`table2`)
and its renderings (`Table2`), and its Fig. 6.

`run_table2(terrains, models, out)` draws seeded start–goal problems on the terrains (the same for every model;
``problems.json``), plans each with every model (DynSim only on the shortest ``sim_subset``), drives every chosen
path in the simulator (`joulepath.planning.verify.verify_plan`), writes one plan.json entry per problem and model
(``results/<problem>-<model>.json``: `PlanResult.to_json` plus ``problem``, ``terrain``, ``distance``,
``settings``; kept on ``resume``), and aggregates them into ``table2.md``, ``table2.json`` and ``fig6.png``.

The comparison is made on the *common* problems — those every model ran and solved — so totals add up the same
problems for each model. Per-edge MSE, MAE and R² compare predicted and real net energy (E_c − E_r) of every edge
along the chosen paths whose simulation did not fault.

Three energies of a path, always named (DESIGN.md): *predicted* (the model's sum over the edges), *real* or
per-edge (each edge simulated alone from its nominal start pose, wheel motors: the paper's "Real") and *driven*
(the whole path in one closed-loop drive, wheels and steering motor, every curvature change paid: what a battery
pays). The driven total and the prediction error against it are taken over the *driven* problems only — common
problems on which every model's drive completed — so a faulted drive, whose energy stops at the fault, is never
summed as if complete; each model's drives are counted as ``ok`` and ``faulted`` apart.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.errors import JoulepathError, PlanningError
from joulepath.evaluation.figures import plot_paths
from joulepath.evaluation.metrics import mae, mse, r2
from joulepath.fileio import DirectoryLock, atomic_path, check_writable_dir, write_json, write_text
from joulepath.lattice import StateGrid
from joulepath.planning.problems import Problem, load_problems, sample_problems, save_problems
from joulepath.planning.result import PlanResult

Progress = Callable[[int, int, str], None]
"""``progress(done, total, what)``: ``done`` of ``total`` problem-model runs finished, ``what`` the run starting
next ("" after the last); ``total`` is 0 while the problems are being drawn."""

TABLE2_GRID = StateGrid(cell=0.5, heading_bins=16)
"""Closed-set grid of the benchmark: coarser than `plan`'s default so that rough-ground queries finish."""

TOLERANCE = 0.5
"""Goal radius [m] of every benchmark query."""

RESULT_SUFFIXES = (".ckpt", ".json", ".pt", ".pth")


def table2_label(spec: str | Path) -> str:
    """The label of a model in Table II and its result files: a model file's stem, else the name, with any
    character other than letters, digits and ``+-_`` replaced by ``_``."""
    name = str(spec)
    stem = Path(name).stem if name.endswith(RESULT_SUFFIXES) else name
    return "".join(c if c.isalnum() or c in "+-_" else "_" for c in stem) or "model"


# --------------------------------------------------------------------------------------------------- aggregation


def _edges(plan: PlanResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(predicted net (k,), real net (k,) or NaN, real ok (k,) bool) of one plan."""
    pred = np.asarray(plan.energy_net, dtype=np.float64)
    v = plan.verification
    if v is not None and pred.size:
        return pred, np.asarray(v.energy_net, dtype=np.float64), v.ok
    return pred, np.full(pred.size, np.nan), np.zeros(pred.size, dtype=bool)


def _pooled_edges(plans: Sequence[PlanResult]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Predicted net, real net and real-ok of every edge of ``plans``, concatenated."""
    parts = [_edges(e) for e in plans]
    if not parts:
        return np.zeros(0), np.zeros(0), np.zeros(0, dtype=bool)
    return (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]),
            np.concatenate([p[2] for p in parts]).astype(bool))


def _scaled(v: float | None, k: float) -> float | None:
    return None if v is None else v * k


def _cell(v: Any, fmt: str) -> str:
    return "—" if v is None else format(v, fmt)


def _pct(v: float | None) -> str:
    return "—" if v is None else f"{100 * v:+.1f} %"


def _driven_count(r: Mapping[str, Any]) -> str:
    ok, bad = r.get("driven_ok"), r.get("driven_faulted")
    return "—" if ok is None or bad is None or ok + bad == 0 else f"{ok} ok / {bad} faulted"


def _row_cells(r: Mapping[str, Any]) -> list[str]:
    """The 14 cells of one model's row (energies in kJ, node time in ms); the Rich table shows `RICH_CELLS`."""
    return [
        r["model"],
        f"{r['solved']}/{r['ran']}",
        str(r["nodes_expanded"]),
        _cell(_scaled(r["node_time_s"], 1e3), ".2f"),
        _cell(r["total_time_s"], ".1f"),
        _cell(r["mse"], ".2f"),
        _cell(r["mae"], ".2f"),
        _cell(r["r2"], ".3f"),
        _cell(_scaled(r["predicted_energy"], 1e-3), ".3f"),
        _cell(_scaled(r["real_energy"], 1e-3), ".3f"),
        "—" if r["real_vs_sim"] is None else f"{r['real_minus_sim']:+.1f} ({100 * r['real_vs_sim']:+.1f} %)",
        _cell(_scaled(r.get("driven_energy"), 1e-3), ".3f"),
        _pct(r.get("predicted_vs_driven")),
        _driven_count(r),
    ]


MARKDOWN_HEAD = ("| model | solved | nodes expanded | avg node time [ms] | total time [s] | MSE [J²] | MAE [J] | R² "
                 "| predicted [kJ] | real [kJ] | real − sim [J] (%) | driven [kJ] | predicted vs driven "
                 "| driven: ok / faulted |")
RICH_COLUMNS = ("model", "solved", "nodes", "node [ms]", "total [s]", "MSE [J²]", "MAE [J]", "R²", "predicted [kJ]",
                "real [kJ]", "driven [kJ]", "pred. vs driven", "driven ok / faulted")
RICH_CELLS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13)
"""Which of `_row_cells` the Rich table shows (all but ``real − sim``)."""


@dataclass
class Table2:
    """Table II over a set of plans (one per problem and model).

    Attributes
    ----------
    models : list of str
        Row order.
    compared : list of str
        Models that ran at least one problem (they define the common problems).
    n_problems, n_common : int
        Problems any model ran; problems every compared model ran and solved.
    common : list of str
        Ids of the common problems.
    rows : list of dict
        Per model: ``model``, ``ran``, ``solved``, ``budget_exhausted`` (over all problems the model ran), and
        over the common problems ``nodes_expanded`` (total), ``node_time_s`` (expansion time / nodes),
        ``total_time_s`` (sum of query times), ``edges``, ``faulted_edges``, ``mse`` [J²], ``mae`` [J], ``r2`` of
        per-edge net energy, ``predicted_energy`` and ``real_energy`` [J] (sums), ``real_vs_sim`` (real energy
        relative to the ``sim`` row, when present) and ``real_minus_sim`` [J] (the same as a difference,
        meaningful when the totals are near zero downhill); the closed-loop drives: ``driven_ok`` and
        ``driven_faulted`` (the model's drives over the common problems that completed / faulted; a plan not
        driven counts in neither), ``driven_faults`` ({fault name: count}), and over the `driven` problems only
        ``driven_energy`` [J] (sum of the whole-path drives, wheels and steering), ``driven_predicted_energy``
        and ``driven_real_energy`` [J] (the predicted and per-edge sums of the same paths) and
        ``predicted_vs_driven`` (predicted / driven − 1). None where a value is unknown.
    driven : list of str
        Ids of the *driven* problems: common problems on which every compared model's closed-loop drive
        completed (the only ones the driven totals add up).
    wider : Table2 or None
        When the models ran different numbers of problems (DynSim on a subset), the same table for the models
        that ran the most problems, over their (larger) common set.
    files : dict
        Paths `run_table2` wrote (``markdown``, ``json``, ``fig6`` when drawn); not part of the JSON.
    """

    models: list[str]
    compared: list[str]
    n_problems: int
    n_common: int
    common: list[str]
    rows: list[dict[str, Any]]
    driven: list[str] = field(default_factory=list)
    wider: Table2 | None = None
    files: dict[str, Path] = field(default_factory=dict, compare=False)

    def row(self, model: str) -> dict[str, Any]:
        """The row of ``model``."""
        return next(r for r in self.rows if r["model"] == model)

    def to_json(self) -> dict[str, Any]:
        """``{"models", "compared", "n_problems", "n_common", "common", "driven", "rows"[, "wider"]}``
        (``table2.json``)."""
        d: dict[str, Any] = {"models": self.models, "compared": self.compared, "n_problems": self.n_problems,
                             "n_common": self.n_common, "common": self.common, "driven": self.driven,
                             "rows": self.rows}
        if self.wider is not None:
            d["wider"] = self.wider.to_json()
        return d

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Table2:
        """The table of a ``table2.json`` document (`to_json`)."""
        return cls(list(d["models"]), list(d.get("compared", d["models"])), int(d["n_problems"]),
                   int(d["n_common"]), list(d["common"]), [dict(r) for r in d["rows"]],
                   list(d.get("driven") or []), cls.from_json(d["wider"]) if d.get("wider") else None)

    def to_markdown(self) -> str:
        """Table II as Markdown; a second table for `wider`."""
        text = self._markdown()
        if self.wider is not None:
            text += "\n" + self.wider._markdown()
        return text

    def _markdown(self) -> str:
        lines = [
            f"Table II — {self.n_common} of {self.n_problems} problems solved by every model "
            f"({', '.join(self.compared)}); per-edge metrics on predicted vs simulated net "
            "energy along the chosen paths; real = each edge simulated from its nominal start pose (wheel motors); "
            f"driven = the whole path driven closed-loop (wheels and steering motor), totalled over the "
            f"{len(self.driven)} of {self.n_common} problems on which every model's drive completed, predicted vs "
            "driven over the same paths; ok / faulted: each model's drives over the common problems.",
            "",
            MARKDOWN_HEAD,
            "|" + "---|" * 14,
        ]
        lines += ["| " + " | ".join(_row_cells(r)) + " |" for r in self.rows]
        return "\n".join(lines) + "\n"

    def rich_table(self) -> Any:
        """The main table as a Rich table (the Markdown's columns but ``real − sim``)."""
        from rich.table import Table

        t = Table(title=f"Table II — {self.n_common} problems solved by every model, driven totals over "
                        f"{len(self.driven)}")
        for c in RICH_COLUMNS:
            t.add_column(c, justify="left" if c == "model" else "right")
        for r in self.rows:
            cells = _row_cells(r)
            t.add_row(*[cells[i] for i in RICH_CELLS])
        return t

    def write(self, out_dir: str | Path) -> tuple[Path, Path]:
        """Write ``table2.md`` and ``table2.json`` into ``out_dir``, each atomically; returns their paths.
        `OutputError` when ``out_dir`` is a file or cannot be written."""
        out = Path(out_dir)
        check_writable_dir(out)
        out.mkdir(parents=True, exist_ok=True)
        md, js = out / "table2.md", out / "table2.json"
        write_text(md, self.to_markdown())
        write_text(js, json.dumps(self.to_json(), indent=1) + "\n")
        self.files.update(markdown=md, json=js)
        return md, js


def _plans(plans: Sequence[PlanResult | Mapping[str, Any]]) -> list[PlanResult]:
    return [p if isinstance(p, PlanResult) else PlanResult.from_json(p) for p in plans]


def table2(plans: Sequence[PlanResult | Mapping[str, Any]], models: Sequence[str] | None = None) -> Table2:
    """Table II of ``plans`` (`PlanResult` objects, or plan.json entries, each with its ``problem`` label) for
    ``models`` (default: in the order they first appear). See `Table2` for the rows.

    Models that ran no problem get a row but do not restrict the common set. When the models ran different
    numbers of problems (DynSim on a subset), `Table2.wider` holds the same table for the models that ran the
    most problems, over their (larger) common set.
    """
    plist = _plans(plans)
    models = list(models) if models is not None else list(dict.fromkeys(e.model for e in plist))
    by: dict[str, dict[str, PlanResult]] = {}
    for e in plist:
        by.setdefault(e.problem, {})[e.model] = e
    out = _table(by, models)
    ran = {r["model"]: r["ran"] for r in out.rows}
    most = max(ran.values(), default=0)
    wide = [m for m in models if ran[m] == most]
    if 0 < len(wide) < len([m for m in models if ran[m] > 0]):
        out.wider = _table(by, wide)
    return out


def _table(by: dict[str, dict[str, PlanResult]], models: list[str]) -> Table2:
    problems = sorted(by)
    counted = [m for m in models if any(m in by[p] for p in problems)]
    common = [p for p in problems if all(m in by[p] and by[p][m].found for m in counted)]
    rows = []
    for m in models:
        mine = [by[p][m] for p in problems if m in by[p]]
        sel = [by[p][m] for p in common if m in by[p]]
        nodes = sum(e.nodes_expanded for e in sel)
        expand = sum(e.node_time_s * e.nodes_expanded for e in sel)
        pred, real, ok = _pooled_edges(sel)
        verified = bool(sel) and all(np.all(np.isfinite(_edges(e)[1])) for e in sel)
        row = {
            "model": m,
            "ran": len(mine),
            "solved": sum(e.found for e in mine),
            "budget_exhausted": sum(e.reason == "budget_exhausted" for e in mine),
            "nodes_expanded": nodes,
            "node_time_s": expand / nodes if nodes else None,
            "total_time_s": sum(e.total_time_s for e in sel),
            "edges": int(pred.size),
            "faulted_edges": int(np.sum(~ok)) if verified else None,
            "mse": mse(real[ok], pred[ok]) if verified and ok.any() else None,
            "mae": mae(real[ok], pred[ok]) if verified and ok.any() else None,
            "r2": r2(real[ok], pred[ok]) if verified and ok.sum() > 1 else None,
            "predicted_energy": float(np.sum(pred)) if sel else None,
            "real_energy": float(np.sum(real)) if verified else None,
        }
        row.update(_driven_counts(sel))
        rows.append(row)
    driven = [p for p in common if all(_driven_ok(by[p][m]) for m in counted)]
    for r in rows:
        r.update(_driven_totals([by[p][r["model"]] for p in driven if r["model"] in by[p]]))
    sim = next((r for r in rows if r["model"] == "sim" and r["real_energy"]), None)
    for r in rows:
        known = sim is not None and r["real_energy"] is not None
        r["real_vs_sim"] = r["real_energy"] / sim["real_energy"] - 1.0 if known else None
        r["real_minus_sim"] = r["real_energy"] - sim["real_energy"] if known else None
    return Table2(models, counted, len(problems), len(common), common, rows, driven)


def _driven_ok(plan: PlanResult) -> bool:
    """Whether the plan's whole path was driven closed-loop and the drive completed."""
    return plan.verification is not None and plan.verification.driven_complete


def _driven_counts(plans: Sequence[PlanResult]) -> dict[str, Any]:
    """``driven_ok``, ``driven_faulted`` and ``driven_faults`` ({status: count}) over the plans that were driven."""
    status = [p.verification.driven_status for p in plans if p.verification is not None]
    status = [s for s in status if s is not None]
    faults: dict[str, int] = {}
    for s in status:
        if s != "ok":
            faults[s] = faults.get(s, 0) + 1
    return {"driven_ok": sum(s == "ok" for s in status), "driven_faulted": len(status) - status.count("ok"),
            "driven_faults": dict(sorted(faults.items()))}


def _driven_totals(plans: Sequence[PlanResult]) -> dict[str, Any]:
    """The driven, predicted and per-edge totals [J] over ``plans`` (every one of them driven to completion) and
    predicted / driven − 1; None when there are none."""
    if not plans or not all(_driven_ok(p) for p in plans):
        return {"driven_energy": None, "driven_predicted_energy": None, "driven_real_energy": None,
                "predicted_vs_driven": None}
    driven = float(sum(p.verification.driven_energy for p in plans))  # type: ignore[union-attr]
    pred = float(sum(np.sum(p.energy_net) for p in plans))
    real = [p.verification.real_energy for p in plans]  # type: ignore[union-attr]
    return {"driven_energy": driven, "driven_predicted_energy": pred,
            "driven_real_energy": float(sum(real)) if all(np.isfinite(real)) else None,
            "predicted_vs_driven": pred / driven - 1.0 if driven != 0.0 else None}


# --------------------------------------------------------------------------------------------------- the experiment


def _load_models(models: Mapping[str, Any]) -> dict[str, Any]:
    """{label: EnergyModel}: names and files loaded with `joulepath.models.load_model` (one rover spec for all)."""
    from joulepath.models import load_model
    from joulepath.rover import default_spec

    spec = default_spec()  # given once, so models do not re-read marcel.toml on every predict
    return {k: load_model(m, spec=spec) if isinstance(m, str | Path) else m for k, m in models.items()}


def _failed(name: str, p: Problem, reason: str) -> PlanResult:
    """The record of a query the planner refused (a problem that no longer validates)."""
    z = np.zeros(0)
    return PlanResult(model=name, found=False, reason=reason, start=np.array(p.start), goal=np.array(p.goal),
                      tolerance=TOLERANCE, poses=np.zeros((0, 3)), primitives=np.zeros(0, dtype=np.int64),
                      energy_consumed=z, energy_recovered=z.copy(), search_cost=float("nan"), nodes_expanded=0,
                      nodes_generated=0, reopened=0, reopen_skipped=0, total_time_s=0.0, expand_time_s=0.0)


# --------------------------------------------------------------------------------------------------- resuming

SETTINGS_FILE = "settings.json"
"""``OUT/settings.json``: everything that decides a result (`run_settings`), written before the first result."""

RESULT_KEYS = ("model", "found", "reason", "poses", "primitives", "edges", "nodes_expanded", "problem", "settings")
"""Keys every ``results/*.json`` file must hold to be kept on resume (else it is recomputed)."""

TIMING_KEYS = ("node_time_s", "total_time_s")
"""Row fields of ``table2.json`` that are wall-clock measurements (they differ between equal runs)."""


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _identity(spec: Any) -> Any:
    """What identifies a model or constants source across runs: a file by its name and content hash, a name as
    itself, an in-memory object by its class (its state is not compared)."""
    if spec is None:
        return None
    if isinstance(spec, str | Path):
        path = Path(spec)
        return {"file": str(spec), "sha256": file_sha256(path)} if path.is_file() else {"name": str(spec)}
    return {"object": f"{type(spec).__module__}.{type(spec).__qualname__}"}


def run_settings(terrains: Sequence[Path], **settings: Any) -> dict[str, Any]:
    """The run-wide settings of a benchmark as compared on ``resume`` (JSON-ready): the terrain files with their
    content hashes and every problem/planner setting given as keyword (``heuristic_constants`` by `_identity`)."""
    out: dict[str, Any] = {"terrains": [{"file": str(t), "sha256": file_sha256(t)} for t in terrains]}
    out.update(settings)
    if "heuristic_constants" in out:
        out["heuristic_constants"] = _identity(out["heuristic_constants"])
    return json.loads(json.dumps(out))


def model_settings(label: str, spec: Any, *, sim_subset: int | None, sim_max_nodes: int | None) -> dict[str, Any]:
    """What decides one model's results besides the run-wide settings: its `_identity` (a file by its content
    hash) and, for ``sim``, its problem subset and budget."""
    d: dict[str, Any] = {"identity": _identity(spec)}
    if label == "sim":
        d.update(sim_subset=sim_subset, sim_max_nodes=sim_max_nodes)
    return json.loads(json.dumps(d))


def settings_difference(before: Mapping[str, Any], now: Mapping[str, Any]) -> str | None:
    """None when the settings agree, else one phrase naming the first difference, e.g.
    ``"weight: 1.0 there, 2.0 now"``, ``"terrain 0 (a.npz): its content changed"`` or
    ``"model ramp (ramp.json): its file changed"``. ``models`` (label → `model_settings`) differ only where a
    label is in both: models can be added to a run one at a time."""
    for key in list(dict.fromkeys([*now, *before])):
        a, b = before.get(key, "(not set)"), now.get(key, "(not set)")
        if a == b:
            continue
        if key == "terrains" and isinstance(a, list) and isinstance(b, list) and all(
                isinstance(t, dict) for t in [*a, *b]):
            if len(a) != len(b):
                return f"terrains: {len(a)} there, {len(b)} now"
            for i, (ta, tb) in enumerate(zip(a, b, strict=True)):
                if ta.get("file") != tb.get("file"):
                    return f"terrain {i}: {ta.get('file')} there, {tb.get('file')} now"
                if ta != tb:
                    return f"terrain {i} ({tb.get('file')}): its content changed"
        if key == "models" and isinstance(a, dict) and isinstance(b, dict):
            for m in b:
                if m not in a or a[m] == b[m]:
                    continue
                if not (isinstance(a[m], dict) and isinstance(b[m], dict)):
                    return f"model {m}: {_short(a[m])} there, {_short(b[m])} now"
                ia, ib = a[m].get("identity"), b[m].get("identity")
                if ia != ib:
                    fa = ia.get("file") if isinstance(ia, dict) else None
                    fb = ib.get("file") if isinstance(ib, dict) else None
                    if fa is not None and fa == fb:
                        return f"model {m} ({fb}): its file changed"
                    return f"model {m}: {_short(ia)} there, {_short(ib)} now"
                return f"model {m}: {settings_difference(a[m], b[m])}"
            continue
        if isinstance(a, dict) and isinstance(b, dict) and "sha256" in a and a.get("file") == b.get("file"):
            return f"{key} ({b.get('file')}): its file changed"
        return f"{key}: {_short(a)} there, {_short(b)} now"
    return None


def _short(v: Any) -> str:
    if isinstance(v, dict) and len(v) <= 2 and ("file" in v or "name" in v or "object" in v):
        return str(v.get("file") or v.get("name") or v.get("object"))
    text = json.dumps(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _recorded_settings(out: Path) -> dict[str, Any] | None:
    """The settings ``out`` was run with: ``settings.json``; for a directory without a readable one, those its
    result files record (an older version's results hold the planner settings only: only those are known)."""
    before = _read_json(out / SETTINGS_FILE)
    if isinstance(before, dict):
        return before
    for f in sorted((out / "results").glob("*.json")) if (out / "results").is_dir() else []:
        got = _read_json(f)
        if isinstance(got, dict) and isinstance(got.get("settings"), dict):
            rec = dict(got["settings"])
            model = rec.pop("model", None)
            if isinstance(got.get("model"), str) and model is not None:
                rec["models"] = {got["model"]: model}
            return rec
    return None


def _check_resumable(out: Path, settings: Mapping[str, Any]) -> None:
    """`JoulepathError` (one line, nothing touched) when ``out`` holds a run made with other ``settings``
    (`settings_difference`); settings the directory does not record are not compared."""
    before = _recorded_settings(out)
    if before is None:
        return
    why = settings_difference(before, {k: v for k, v in settings.items() if k in before})
    if why is not None:
        raise JoulepathError(f"{out}: --resume with other settings than the run there ({why}); use another --out "
                             "or drop --resume to start over")


def _resumed_problems(path: Path, spec: Mapping[str, Any]) -> list[Problem] | None:
    """The problems of ``path`` to resume, None when it is missing or damaged (the same settings draw the same
    problems again); `JoulepathError` when it was drawn with another ``spec``."""
    if not path.is_file():
        return None
    try:
        return load_problems(path, spec)
    except JoulepathError:
        raise
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None


def _read_json(path: Path) -> Any:
    """The JSON document of ``path``, or None when it cannot be read or parsed."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _close(got: Any, want: Sequence[float]) -> bool:
    try:
        return bool(np.allclose(np.asarray(got, dtype=np.float64), np.asarray(want, dtype=np.float64), atol=1e-9))
    except (TypeError, ValueError):
        return False


def read_result(path: Path, problem: str, model: str, settings: Mapping[str, Any],
                start: Sequence[float] | None = None, goal: Sequence[float] | None = None) -> PlanResult | None:
    """The finished result in ``path`` for (``problem``, ``model``) made with ``settings`` (and, when given, from
    ``start`` to ``goal``), or None when the file is missing, damaged (truncated, not JSON, keys missing, edges
    and primitives disagreeing) or answers another query: such a file is recomputed."""
    d = _read_json(path)
    if not isinstance(d, dict) or any(k not in d for k in RESULT_KEYS):
        return None
    if d["problem"] != problem or d["model"] != model or d["settings"] != settings:
        return None
    if not isinstance(d["edges"], list) or not isinstance(d["primitives"], list):
        return None
    if len(d["edges"]) != len(d["primitives"]) or bool(d["found"]) != bool(d["primitives"]):
        return None
    if start is not None and not (_close(d.get("start"), start) and _close(d.get("goal"), goal)):
        return None  # the problem was edited since: its old answer does not answer it
    try:
        return PlanResult.from_json(d)
    except (KeyError, TypeError, ValueError):
        return None


def run_table2(
    terrains: Sequence[str | Path],
    models: Mapping[str, Any],
    out: str | Path,
    *,
    problems: int = 259,
    seed: int = 0,
    resume: bool = False,
    sim_subset: int | None = None,
    sim_max_nodes: int | None = None,
    heuristic: str = "paper",
    heuristic_constants: str | Path | None = None,
    max_nodes: int = 20_000,
    mode: str = "hybrid",
    weight: float = 1.0,
    max_reopen: int | None = 2,
    grid: StateGrid | None = None,
    min_distance: float = 3.0,
    max_distance: float = 15.0,
    verify: bool = True,
    transitions: bool = False,
    progress: Progress | None = None,
) -> Table2:
    """Run (or resume) the Table II benchmark into ``out`` and return the table (also written there).

    Every file is written atomically (`joulepath.fileio`), and ``out`` is locked (`DirectoryLock`) for the run,
    so a second run on it fails at once and a killed run loses at most the problem-model run it was in.

    Parameters
    ----------
    terrains : paths
        Terrain files; problems are spread round-robin over them.
    models : mapping
        Label (`table2_label`; ``"sim"`` marks DynSim) → `EnergyModel`, or a name or file for `load_model`.
    out : path
        Output directory: ``settings.json``, ``problems.json``, ``results/*.json``, ``table2.md``,
        ``table2.json``, ``fig6.png``. `OutputError` when it is a file or cannot be written.
    problems, seed, min_distance, max_distance
        `sample_problems`: how many, their seed, and the start–goal distance range [m].
    resume : bool
        Keep ``problems.json`` and every finished result. A run made with other settings (`run_settings`:
        terrain files and their content, problems, planner settings; `model_settings`: a model file's content
        under the same label, ``sim``'s subset and budget) is refused with a `JoulepathError` naming the first
        difference, before anything is written. Models may be added one run at a time (``settings.json``
        records all of them). A damaged result file, or one for an edited problem, is recomputed
        (`read_result`).
    sim_subset : int or None
        Run ``sim`` only on the ``sim_subset`` shortest problems (None: all).
    sim_max_nodes, max_nodes : int
        Expansion budgets of ``sim`` (None: ``max_nodes``) and of the other models, per problem.
    heuristic, heuristic_constants, mode, weight, max_reopen, grid
        `Planner` settings (``max_reopen`` None: unlimited; ``grid`` None: `TABLE2_GRID`).
    verify : bool
        Simulate every chosen path (per edge and continuous, `verify_plan`).
    transitions : bool
        Plan every learned model wrapped in `joulepath.models.transition.TransitionModel` (curvature changes
        priced, `plan`'s default); False: every edge from a settled start, the paper's protocol. DynSim (``sim``)
        is never wrapped.
    progress : callable(done, total, what), optional
        See `Progress`.
    """
    from joulepath.models.transition import TransitionModel
    from joulepath.planning import Planner
    from joulepath.planning.verify import make_simulator, verify_plan
    from joulepath.terrain import load_terrain

    say = progress or (lambda _d, _t, _w: None)
    grid = grid or TABLE2_GRID
    if problems < 1:
        raise PlanningError(f"--problems {problems}: must be at least 1")
    out = Path(out)
    check_writable_dir(out)
    terrain_paths = [Path(t) for t in terrains]
    terrs = [load_terrain(t) for t in terrain_paths]
    spec = {"terrains": [str(t) for t in terrain_paths], "problems": problems, "seed": seed,
            "min_distance": min_distance, "max_distance": max_distance}
    settings = {"heuristic": heuristic, "max_nodes": max_nodes, "sim_max_nodes": sim_max_nodes, "mode": mode,
                "weight": weight, "max_reopen": -1 if max_reopen is None else max_reopen, "cell": grid.cell,
                "heading_bins": grid.heading_bins, "verify": verify}
    if transitions:  # recorded only when set, so runs made before the option resume as they were
        settings["transitions"] = True
    full = run_settings(terrain_paths, problems=problems, seed=seed, min_distance=min_distance,
                        max_distance=max_distance, **settings, heuristic_constants=heuristic_constants,
                        tolerance=TOLERANCE)
    per_model = {k: model_settings(k, m, sim_subset=sim_subset, sim_max_nodes=sim_max_nodes)
                 for k, m in models.items()}
    if resume:  # before the lock file or anything else is written
        _check_resumable(out, {**full, "models": per_model})
        _resumed_problems(out / "problems.json", spec)
    with DirectoryLock(out):
        ppath = out / "problems.json"
        plist = None
        if resume:
            _check_resumable(out, {**full, "models": per_model})  # again, now that no other run can be writing
            plist = _resumed_problems(ppath, spec)
        loaded = _load_models(models)
        names = list(loaded)
        (out / "results").mkdir(parents=True, exist_ok=True)
        before = _recorded_settings(out) if resume else None
        earlier = before.get("models") if isinstance(before, dict) else None
        known = {**(earlier if isinstance(earlier, dict) else {}), **per_model}  # models added one run at a time
        write_json(out / SETTINGS_FILE, {**full, "models": known})
        if plist is None:
            say(0, 0, "drawing problems")
            plist = sample_problems(terrs, problems, seed, min_distance=min_distance, max_distance=max_distance)
            with atomic_path(ppath) as tmp:
                save_problems(tmp, plist, spec)
        shortest = sorted(plist, key=lambda p: (p.distance, p.id))
        sim_ids = {p.id for p in shortest[: sim_subset if sim_subset is not None else len(plist)]}
        jobs = [(p, name) for p in plist for name in names if not (name == "sim" and p.id not in sim_ids)]
        sims: dict[int, Any] = {}
        results: list[PlanResult] = []
        for i, (p, name) in enumerate(jobs):
            rpath = out / "results" / f"{p.id}-{table2_label(name)}.json"
            mine = {**full, "model": per_model[name]}
            kept = read_result(rpath, p.id, name, mine, p.start, p.goal) if resume else None
            if kept is not None:
                results.append(kept)
                continue
            say(i, len(jobs), f"{p.id} {name}")
            terr = terrs[p.terrain]
            budget = sim_max_nodes if name == "sim" and sim_max_nodes is not None else max_nodes
            model = TransitionModel(loaded[name]) if transitions and name != "sim" else loaded[name]
            planner = Planner(model, terr, heuristic=heuristic, heuristic_constants=heuristic_constants,
                              max_nodes=budget, mode=mode, tolerance=TOLERANCE, weight=weight,
                              max_reopen=max_reopen, grid=grid)
            try:
                res = planner.plan(np.array(p.start), np.array(p.goal))
            except PlanningError as exc:  # cannot happen for validated problems, but keep the run going
                res = _failed(name, p, f"invalid: {exc}")
            else:
                res.model = name
                if verify and res.found:
                    if p.terrain not in sims:
                        sims[p.terrain] = make_simulator(terr, list(loaded.values()))
                    res.verification = verify_plan(res, terr, sims[p.terrain])
            res.problem = p.id
            res.meta = {"terrain": str(terrain_paths[p.terrain]), "distance": p.distance, "settings": mine}
            write_text(rpath, json.dumps(res.to_json()) + "\n")
            results.append(PlanResult.from_json(json.loads(rpath.read_text())))  # as a resume will read it
        say(len(jobs), len(jobs), "")
        table = table2(results, names)
        table.write(out)
        fig = plot_fig6(results, names, terrs, [t.name for t in terrain_paths], plist, out / "fig6.png")
        if fig is not None:
            table.files["fig6"] = fig
    return table


def plot_fig6(plans: Sequence[PlanResult], models: Sequence[str], terrains: Sequence[Any],
              terrain_names: Sequence[str], problems: Sequence[Problem], path: str | Path) -> Path | None:
    """Fig. 6: the longest problem every model solved, all models' paths overlaid (`plot_paths`); None when
    there is no such problem."""
    by_problem: dict[str, dict[str, PlanResult]] = {}
    for e in plans:
        by_problem.setdefault(e.problem, {})[e.model] = e
    for p in sorted(problems, key=lambda p: -p.distance):
        got = by_problem.get(p.id, {})
        if all(n in got and got[n].found for n in models):
            return plot_paths(terrains[p.terrain].heightmap, [got[n] for n in models], path, layout="overlay",
                              title=f"{p.id} on {terrain_names[p.terrain]}: {p.distance:.1f} m")
    return None
