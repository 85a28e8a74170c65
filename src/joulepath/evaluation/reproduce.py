"""The paper end to end, as resumable stages: terrains → collection → training → ramp fit → Table I → Table II → report.

`reproduce(out, scale)` runs, in order (each stage calls the other stages' functions in-process):

==================  =====================================================================================
``terrains``        the procedural maps (`joulepath.terrain.families.generate`): ``met`` for training (seeds
                    0…), ``ramps`` and the four test families with seeds 1000+ (never used in training)
``collect-<set>``   `joulepath.sim.collection.collect` per dataset (``met-<i>``, ``ramps``, ``utias``, ``seeker``,
                    ``quarry``, ``gravelpit``); its own shard-level resume keeps every finished shard
``train-100``       ``joulepath train`` on all ``met`` datasets → ``models/conv1d.ckpt``
``train-25``        the same on a 25 % random subset → ``models/conv1d-25.ckpt``
``fit-ramp``        ``joulepath fit-ramp`` on ``ramps`` → ``models/ramp.json`` (model + heuristic constants)
``table1``          ``joulepath evaluate``: Table I on MET (validation split of conv1d), ramps and the test sets
``table2``          `joulepath.evaluation.table2.run_table2` on the test terrains (seeded problems, DynSim
                    on a subset; per-problem results resume)
``report``          `joulepath.evaluation.report.write_report` + ``REPRODUCTION.md`` (Tables I and II, figures)
==================  =====================================================================================

Every finished stage writes a stamp ``stamps/<stage>.json`` holding its configuration (scale sizes, seeds, and
the digests of the stamps it depends on) and the size of each output file. On ``resume`` a stage is skipped when
its stamp matches the configuration and all outputs are present with those sizes; otherwise it runs again (the
collection and the benchmark then keep their valid partial work). Without ``resume`` the output directory must
be empty or absent, so a run is never silently mixed with another.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from joulepath.errors import JoulepathError
from joulepath.fileio import DirectoryLock, write_text

Progress = Callable[[str], None]

STAMP_VERSION = 1
TEST_FAMILIES = ("utias", "seeker", "quarry", "gravelpit")
TEST_SEED_BASE = 1000
"""Seeds of the ramps and test terrains start here; training terrains use seeds 0, 1, …"""


@dataclass(frozen=True)
class Scale:
    """Sizes of one reproduction. Trajectory counts are per dataset; ``n_train`` is split over ``train_maps``."""

    name: str
    map_size: float
    train_maps: int
    n_train: int
    n_ramps: int
    n_test: int
    epochs: int
    patience: int | None
    problems: int
    sim_subset: int
    min_distance: float
    max_distance: float
    max_nodes: int
    shard_size: int
    test_sizes: dict[str, int] = field(default_factory=dict)

    def n_for(self, family: str) -> int:
        return int(self.test_sizes.get(family, self.n_test))


SCALES: dict[str, Scale] = {
    # ~1 minute: every stage on toy sizes (tests).
    "tiny": Scale("tiny", map_size=8.0, train_maps=1, n_train=40, n_ramps=24, n_test=8, epochs=2, patience=None,
                  problems=2, sim_subset=0, min_distance=2.5, max_distance=3.5, max_nodes=2000, shard_size=16),
    # ~30 minutes on 2 cores: 3,600 trajectories (~3.4/s measured), 100 epochs (~1 min), 12 problems (DynSim on 2).
    "small": Scale("small", map_size=20.0, train_maps=1, n_train=2400, n_ramps=400, n_test=200, epochs=100,
                   patience=15, problems=12, sim_subset=2, min_distance=3.0, max_distance=5.0, max_nodes=20_000,
                   shard_size=128),
    # The paper's sizes (Table I sample counts, 107,606 training trajectories, 259 problems): for Ray.
    "paper": Scale("paper", map_size=40.0, train_maps=8, n_train=107_606, n_ramps=1881, n_test=4699,
                   epochs=100, patience=None, problems=259, sim_subset=259, min_distance=3.0, max_distance=15.0,
                   max_nodes=50_000, shard_size=256,
                   test_sizes={"utias": 11_668, "seeker": 33_673, "quarry": 4_699, "gravelpit": 790}),
}


@dataclass
class StageResult:
    name: str
    skipped: bool
    elapsed_s: float
    outputs: list[str]


@dataclass
class ReproduceSummary:
    out: Path
    scale: str
    stages: list[StageResult]
    files: dict[str, Path]

    @property
    def elapsed_s(self) -> float:
        return float(sum(s.elapsed_s for s in self.stages))


# --------------------------------------------------------------------------------------------------- stamps


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def stamp_path(out: Path, stage: str) -> Path:
    return out / "stamps" / f"{stage}.json"


def _files_of(out: Path, outputs: list[Path]) -> dict[str, int]:
    """{relative path: size in bytes} of every file in ``outputs`` (directories recursively)."""
    sizes: dict[str, int] = {}
    for p in outputs:
        if p.is_dir():
            for f in sorted(p.rglob("*")):
                if f.is_file() and ".features-cache" not in f.parts and not f.name.startswith("."):
                    sizes[str(f.relative_to(out))] = f.stat().st_size
        elif p.is_file():
            sizes[str(p.relative_to(out))] = p.stat().st_size
    return sizes


def read_stamp(out: Path, stage: str) -> dict[str, Any] | None:
    p = stamp_path(out, stage)
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return None


def stage_valid(out: Path, stage: str, config: dict[str, Any], outputs: list[Path]) -> bool:
    """True when the stage's stamp matches ``config`` and every recorded output file exists with its size."""
    st = read_stamp(out, stage)
    if not st or st.get("version") != STAMP_VERSION or st.get("config") != json.loads(json.dumps(config)):
        return False
    files = st.get("files", {})
    if not files or any(not p.exists() for p in outputs):
        return False
    for rel, size in files.items():
        f = out / rel
        if not f.is_file() or f.stat().st_size != size:
            return False
    return True


def write_stamp(out: Path, stage: str, config: dict[str, Any], outputs: list[Path], elapsed_s: float) -> dict:
    """Atomically write the stage's stamp (after its outputs are complete)."""
    files = _files_of(out, outputs)
    if not files:
        raise JoulepathError(f"stage {stage} produced no output files in {out}")
    st = {"version": STAMP_VERSION, "stage": stage, "config": config, "files": files,
          "elapsed_s": round(elapsed_s, 3), "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    st["digest"] = _digest({"config": config, "files": files})
    p = stamp_path(out, stage)
    p.parent.mkdir(parents=True, exist_ok=True)
    write_text(p, json.dumps(st, indent=1) + "\n")
    return st


class Runner:
    """Runs stages in order, skipping the valid ones when resuming."""

    def __init__(self, out: Path, resume: bool, progress: Progress) -> None:
        self.out = out
        self.resume = resume
        self.say = progress
        self.results: list[StageResult] = []

    def digest(self, stage: str) -> str:
        st = read_stamp(self.out, stage)
        if not st:
            raise JoulepathError(f"stage {stage} has not finished (no stamp in {self.out / 'stamps'})")
        return str(st["digest"])

    def stage(self, name: str, config: dict[str, Any], outputs: list[Path], fn: Callable[[], None]) -> None:
        if self.resume and stage_valid(self.out, name, config, outputs):
            self.say(f"[skip] {name}: done and valid")
            self.results.append(StageResult(name, True, 0.0, [str(p) for p in outputs]))
            return
        stale = stamp_path(self.out, name)
        if stale.exists():
            stale.unlink()
        started = self.out / "stamps" / f"{name}.started"
        conf = json.loads(json.dumps(config))
        try:
            before = json.loads(started.read_text()).get("config")
        except (OSError, ValueError):
            before = None
        if before is not None and before != conf:
            # partial outputs of another configuration: drop them so they are not resumed into this one
            self.say(f"[reset] {name}: configuration changed, removing its partial outputs")
            for p in outputs:
                if p.is_dir():
                    shutil.rmtree(p)
                elif p.exists():
                    p.unlink()
        started.parent.mkdir(parents=True, exist_ok=True)
        write_text(started, json.dumps({"config": conf}) + "\n")
        self.say(f"[run] {name}")
        t0 = time.perf_counter()
        fn()
        dt = time.perf_counter() - t0
        write_stamp(self.out, name, config, outputs, dt)
        started.unlink(missing_ok=True)
        self.say(f"[done] {name} ({dt:.1f} s)")
        self.results.append(StageResult(name, False, dt, [str(p) for p in outputs]))


# --------------------------------------------------------------------------------------------------- the stages


def datasets_of(scale: Scale) -> list[tuple[str, str, int, int]]:
    """(dataset name, family, terrain seed, trajectories) of every dataset of ``scale``."""
    sets = []
    per_map = -(-scale.n_train // scale.train_maps)
    left = scale.n_train
    for i in range(scale.train_maps):
        n = min(per_map, left)
        left -= n
        sets.append((f"met-{i}", "met", i, n))
    sets.append(("ramps", "ramps", TEST_SEED_BASE, scale.n_ramps))
    for k, fam in enumerate(TEST_FAMILIES):
        sets.append((fam, fam, TEST_SEED_BASE + 1 + k, scale.n_for(fam)))
    return sets


def reproduce(out: str | Path, scale: str | Scale = "small", *, resume: bool = False, backend: str = "local",
              workers: int | None = 1, seed: int = 0, progress: Progress | None = None) -> ReproduceSummary:
    """Run (or resume) the whole reproduction into ``out``; see the module docstring for the stages.

    Parameters
    ----------
    out : path
        Output directory; must be empty or absent unless ``resume``.
    scale : "tiny", "small", "paper" or a `Scale`
    backend : "local" or "ray"
        Collection backend (`joulepath.sim.collection.collect`).
    workers : int or None
        Collection processes / Ray actors (None: all CPUs).
    seed : int
        Offset added to every collection, training and problem seed.
    progress : callable(str)

    ``out`` is locked for the run (`joulepath.fileio.DirectoryLock`): a second run on it fails at once.
    """
    sc = SCALES[scale] if isinstance(scale, str) else scale
    if isinstance(scale, str) and scale not in SCALES:
        raise JoulepathError(f"--scale must be one of {', '.join(SCALES)}, got {scale!r}")
    if backend not in ("local", "ray"):
        raise JoulepathError(f"--backend must be local or ray, got {backend!r}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise JoulepathError(f"--out {out}: exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not resume:
        raise JoulepathError(f"--out {out} is not empty: pass --resume to continue that run, or use a new directory")
    out.mkdir(parents=True, exist_ok=True)
    with DirectoryLock(out):
        return _reproduce(out, sc, resume=resume, backend=backend, workers=workers, seed=seed, progress=progress)


def _reproduce(out: Path, sc: Scale, *, resume: bool, backend: str, workers: int | None, seed: int,
               progress: Progress | None) -> ReproduceSummary:
    """The stages of `reproduce`, run with ``out`` locked."""
    from joulepath.evaluation.table2 import run_table2, table2_label
    from joulepath.models.training import fit_ramp, train_conv1d
    from joulepath.sim.collection import collect
    from joulepath.terrain.families import generate
    from joulepath.terrain.io import write

    say = progress or (lambda _m: None)
    meta = out / "reproduce.json"
    if meta.is_file():
        try:
            old = json.loads(meta.read_text())
            if not isinstance(old, dict):
                raise ValueError("not a JSON object")
        except (OSError, ValueError) as exc:
            raise JoulepathError(f"--out {out}: {meta.name} is damaged ({exc}); use a new directory") from None
        if old.get("scale") != asdict(sc) or old.get("seed") != seed:
            was = old.get("scale", {}).get("name")
            what = (f"a {was} run with seed {old.get('seed')}" if was != sc.name or old.get("seed") != seed
                    else f"a {was} run with other sizes (made by another joulepath version)")
            raise JoulepathError(f"--out {out} holds {what}; use a new directory for scale {sc.name}, seed {seed}")
    else:
        write_text(meta, json.dumps({"scale": asdict(sc), "seed": seed}, indent=1) + "\n")
    run = Runner(out, resume, say)
    sets = datasets_of(sc)
    terr_dir, data_dir, model_dir = out / "terrains", out / "data", out / "models"

    # terrains ------------------------------------------------------------------------------------------------
    tfiles = {name: terr_dir / f"{fam}-seed{s}.npz" for name, fam, s, _ in sets}

    def make_terrains() -> None:
        terr_dir.mkdir(parents=True, exist_ok=True)
        for name, fam, s, _ in sets:
            write(generate(fam, size=sc.map_size, seed=s), tfiles[name])

    tconf = {"sets": [(n, f, s) for n, f, s, _ in sets], "size": sc.map_size}
    run.stage("terrains", tconf, list(tfiles.values()), make_terrains)

    # collection ----------------------------------------------------------------------------------------------
    for name, _fam, s, n in sets:
        d = data_dir / name

        def do_collect(name: str = name, d: Path = d, n: int = n, s: int = s) -> None:
            shown: list[float] = [-1, -1.0, 0.0]  # last decile shown, samples and time at the first report

            def prog(done: int, total: int, name: str = name) -> None:
                if shown[1] < 0:  # the first report counts the shards a resumed run kept
                    shown[1], shown[2] = done, time.perf_counter()
                decile = (10 * done) // max(total, 1)
                if decile > shown[0]:  # every 10 %
                    shown[0] = decile
                    dt = time.perf_counter() - shown[2]
                    rate = f" ({(done - shown[1]) / dt:.1f}/s)" if dt > 0 and done > shown[1] else ""
                    say(f"  collect {name}: {done}/{total}{rate}")

            collect(tfiles[name], d, n, seed + s, workers=workers, backend=backend,
                    resume=d.exists() and any(d.iterdir()), shard_size=sc.shard_size, progress=prog)

        run.stage(f"collect-{name}", {"n": n, "seed": seed + s, "terrain": run.digest("terrains"),
                                      "shard_size": sc.shard_size}, [d], do_collect)

    met_dirs = [data_dir / name for name, fam, _, _ in sets if fam == "met"]
    met_digests = [run.digest(f"collect-{d.name}") for d in met_dirs]

    # training ------------------------------------------------------------------------------------------------
    model_dir.mkdir(parents=True, exist_ok=True)
    ck100, ck25, ramp = model_dir / "conv1d.ckpt", model_dir / "conv1d-25.ckpt", model_dir / "ramp.json"
    for stage, path, frac in (("train-100", ck100, 1.0), ("train-25", ck25, 0.25)):
        def do_train(path: Path = path, frac: float = frac) -> None:
            train_conv1d(met_dirs, path, fraction=frac, epochs=sc.epochs, variant="conv1d", seed=seed,
                         patience=sc.patience, batch_size=64, learning_rate=1e-4, threads=1, resume="matching")

        run.stage(stage, {"data": met_digests, "fraction": frac, "epochs": sc.epochs, "patience": sc.patience,
                          "seed": seed}, [path], do_train)

    run.stage("fit-ramp", {"data": run.digest("collect-ramps")}, [ramp],
              lambda: fit_ramp(data_dir / "ramps", ramp))

    # Table I -------------------------------------------------------------------------------------------------
    t1 = out / "table1"
    eval_dirs = [*met_dirs, data_dir / "ramps", *(data_dir / f for f in TEST_FAMILIES)]

    def do_table1() -> None:
        from joulepath.errors import DatasetError
        from joulepath.models.data import load_dataset

        usable, skipped = [], {}
        for d in eval_dirs:  # features are cached next to each dataset, so this costs nothing later
            try:
                load_dataset(d)
            except DatasetError as exc:
                skipped[d.name] = str(exc)
                say(f"  table1: skipping {d.name}: {exc}")
            else:
                usable.append(d)
        t1.mkdir(parents=True, exist_ok=True)
        write_text(t1 / "skipped.json", json.dumps(skipped, indent=1) + "\n")
        from joulepath.evaluation.table1 import evaluate_table1
        from joulepath.models import load_models
        from joulepath.models.data import load_datasets
        from joulepath.models.training import validation_rows

        table = evaluate_table1(load_models([str(ck100), str(ramp), str(ck25)]),
                                validation_rows(load_datasets(usable), ck100))
        table.write_json(t1 / "table1.json")
        table.write_markdown(t1 / "table1.md")
        table.plot(t1 / "plots")

    run.stage("table1", {"models": [run.digest(s) for s in ("train-100", "train-25", "fit-ramp")],
                         "data": [run.digest(f"collect-{d.name}") for d in eval_dirs]},
              [t1], do_table1)

    # Table II ------------------------------------------------------------------------------------------------
    t2 = out / "table2"
    test_terrains = [tfiles[f] for f in TEST_FAMILIES]

    def do_table2() -> None:
        specs = [str(ck100), str(ramp)] + (["sim"] if sc.sim_subset > 0 else [])
        shown = [-1]  # last decile reported

        def prog(done: int, total: int, _what: str) -> None:
            decile = (10 * done) // total if total else -1
            if decile > shown[0]:  # every 10 %
                shown[0] = decile
                say(f"  table2: {done}/{total}")

        run_table2(test_terrains, {table2_label(m): m for m in specs}, t2, problems=sc.problems, seed=seed,
                   resume=t2.exists(), sim_subset=sc.sim_subset, heuristic="paper", heuristic_constants=ramp,
                   max_nodes=sc.max_nodes, mode="hybrid", weight=1.0, min_distance=sc.min_distance,
                   max_distance=sc.max_distance, verify=True, progress=prog)

    run.stage("table2", {"models": [run.digest(s) for s in ("train-100", "fit-ramp")],
                         "terrains": run.digest("terrains"), "problems": sc.problems, "sim_subset": sc.sim_subset,
                         "max_nodes": sc.max_nodes, "distance": [sc.min_distance, sc.max_distance], "seed": seed},
              [t2], do_table2)

    # report --------------------------------------------------------------------------------------------------
    rep = out / "report"
    files: dict[str, Path] = {}

    def do_report() -> None:
        files.update(write_reproduction_report(out, sc, test_terrains))

    run.stage("report", {"table1": run.digest("table1"), "table2": run.digest("table2")},
              [rep, out / "REPRODUCTION.md"], do_report)
    files.setdefault("reproduction", out / "REPRODUCTION.md")
    files.setdefault("html", rep / "report.html")
    return ReproduceSummary(out, sc.name, run.results, files)


def write_reproduction_report(out: Path, sc: Scale, test_terrains: list[Path]) -> dict[str, Path]:
    """The report of the first planning problem's terrain (all models' paths there) and ``REPRODUCTION.md``."""
    from joulepath.evaluation.report import headline_table, markdown_table, write_report
    from joulepath.planning.problems import load_problems
    from joulepath.planning.result import PlanResult
    from joulepath.terrain import load_terrain

    t2 = out / "table2"
    problems = load_problems(t2 / "problems.json")
    entries = [PlanResult.from_json(json.loads(f.read_text())) for f in sorted((t2 / "results").glob("*.json"))]
    ids = {p.id for p in problems}
    entries = [e for e in entries if e.problem in ids]
    first = problems[0].terrain if problems else 0
    on_first = {p.id for p in problems if p.terrain == first}
    shown = [e for e in entries if e.problem in on_first]
    terrain = load_terrain(test_terrains[first])
    head = headline_table(entries)
    files = write_report(out / "report", terrain, shown, head, title=f"joulepath reproduction ({sc.name})",
                         notes=[f"Paths drawn: the {len(on_first)} problems on {test_terrains[first].name}; "
                                f"headline over all {len(ids)} problems ({sc.sim_subset} with the simulator)."])
    t1md = (out / "table1" / "table1.md").read_text()
    t2md = (t2 / "table2.md").read_text()
    stamps = sorted((out / "stamps").glob("*.json"))
    times = []
    for s in stamps:
        st = json.loads(s.read_text())
        if "stage" not in st:
            continue
        times.append(f"| {st['stage']} | {st['elapsed_s']:.1f} |")
    plots = sorted((out / "table1" / "plots").glob("*.png")) if (out / "table1" / "plots").is_dir() else []
    lines = [f"# Reproduction of the paper ({sc.name} scale)", "",
             f"Training: {sc.n_train} trajectories on {sc.train_maps} `met` map(s) of {sc.map_size:g} m; test sets "
             f"ramps ({sc.n_ramps}) and {', '.join(f'{f} ({sc.n_for(f)})' for f in TEST_FAMILIES)} on unseen seeds; "
             f"{sc.epochs} epochs; {sc.problems} planning problems ({sc.sim_subset} with DynSim).", "",
             "## Table I — energy prediction", "", t1md, "",
             "## Table II — planning", "", t2md, "",
             "## Headline (all problems)", "", markdown_table(head), "",
             "## Figures", "", "![paths](report/paths.png)", "", "![energy](report/energy.png)", ""]
    if (t2 / "fig6.png").is_file():
        lines += ["![fig6](table2/fig6.png)", ""]
    lines += [f"![{p.stem}](table1/plots/{p.name})" for p in plots[:6]]
    lines += ["", "## Stage times [s]", "", "| stage | s |", "| --- | --- |", *times, ""]
    md = out / "REPRODUCTION.md"
    write_text(md, "\n".join(lines))
    files["reproduction"] = md
    return files
