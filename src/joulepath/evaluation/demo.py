"""The one-command demo: a terrain, a few start–goal problems, plans by several energy models, simulator check, report.

`run_demo` generates a ``met``-like terrain (or prepares a real survey, `real_terrain`), picks ``n_problems``
short start–goal problems on traversable ground (`demo_problems`), plans each with every model through the
`Planner`, drives every planned edge in the simulator from its nominal start pose (`verify_plan`: the real
energy, as in the paper's Table II, so DynSim's own error is exactly zero), and writes the report of
`joulepath.evaluation.report`.

The simulator as a planner (DynSim) costs a physics rollout of 9 primitives per expanded node, so the demo keeps
its problems short (3–5 m) and gives DynSim a node budget (``sim_max_nodes``); when DynSim runs out of budget
on a problem, the report says so ("budget_exhausted") rather than waiting.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.errors import JoulepathError, PlanningError, TerrainFileError
from joulepath.evaluation.report import headline_table, write_report
from joulepath.planning.result import PlanResult
from joulepath.terrain.bundle import Terrain
from joulepath.terrain.heightmap import HeightMap

DEMO_FAMILY = "met"
DEMO_SIZE = 16.0
"""Side [m] of the demo terrain (and of the window cut from a real survey)."""
DEMO_RESOLUTION = 0.0625
"""Height-map cell [m]: the 6.25 cm of the wheel-trace grids."""
DEMO_DENSITY = 256.0
"""Points per m² of the cloud sampled from the map (the paper's clouds)."""
DEMO_MODELS = ("conv1d", "ramp", "sim")
DEMO_DISTANCES = (3.0, 4.0, 5.0)
"""Start–goal distances [m] of the demo problems (cycled when more problems are asked for)."""
SIM_MAX_NODES = 40
"""Default expansion budget of the simulator planner per problem."""
SIM_PROBLEMS = 1
"""Default number of problems (the shortest first) the simulator planner solves; the other models solve all."""
MAX_NODES = 20_000
"""Default expansion budget of the learned models per problem."""

ROUGHNESS_RMS = 0.005
"""RMS height [m] of the seeded small-scale roughness added to a real survey resampled to 6.25 cm."""
ROUGHNESS_CORRELATION = 0.125
"""Correlation length [m] (Gaussian kernel σ) of that roughness."""
MAX_MEAN_SLOPE = math.radians(12.0)

Progress = Callable[[str], None]


@dataclass
class DemoProblem:
    """A start–goal problem: ``start`` (3,) x, y, yaw [m, m, rad], ``goal`` (2,) [m]."""

    name: str
    start: np.ndarray
    goal: np.ndarray

    @property
    def distance(self) -> float:
        return float(np.hypot(*(self.goal - self.start[:2])))


@dataclass
class DemoResult:
    """What `run_demo` produced."""

    terrain: Terrain
    problems: list[DemoProblem]
    plans: list[PlanResult]
    headline: list[dict[str, Any]]
    files: dict[str, Path]
    timings: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


# --------------------------------------------------------------------------------------------------- terrain


def demo_terrain(seed: int = 0, size: float = DEMO_SIZE, family: str = DEMO_FAMILY,
                 resolution: float = DEMO_RESOLUTION, density: float = DEMO_DENSITY) -> Terrain:
    """A procedural terrain (default ``met``, 16 m × 16 m at 6.25 cm) with a 256 pts/m² cloud sampled from it."""
    from joulepath.terrain import sample_cloud
    from joulepath.terrain.families import generate

    hm = generate(family, size=size, resolution=resolution, seed=seed)
    return Terrain(sample_cloud(hm, density=density, seed=seed), hm, f"{family}-seed{seed}")


def add_roughness(hm: HeightMap, rms: float = ROUGHNESS_RMS, correlation: float = ROUGHNESS_CORRELATION,
                  seed: int | np.random.Generator = 0) -> HeightMap:
    """The map plus seeded Gaussian-correlated noise of RMS ``rms`` [m] and correlation length ``correlation`` [m]
    (white noise smoothed by a Gaussian of σ = correlation, rescaled to exactly ``rms``). NaN cells stay NaN."""
    from scipy.ndimage import gaussian_filter

    if rms <= 0:
        return hm
    rng = np.random.default_rng(seed)
    noise = gaussian_filter(rng.standard_normal(hm.shape), sigma=max(correlation / hm.resolution, 1e-6),
                            mode="wrap")
    noise *= rms / max(float(noise.std()), 1e-12)
    return HeightMap(hm.z + noise, hm.resolution, hm.origin, crs=hm.crs, offset=hm.offset)


def choose_window(hm: HeightMap, size: float) -> tuple[float, float]:
    """(xmin, ymin) [m] of the ``size`` × ``size`` window of ``hm`` to use: among windows on a grid of stride
    size/4 whose cells all hold data, the one of least mean slope (the most drivable). `TerrainFileError` if no
    window of that size is fully covered."""
    res = hm.resolution
    k = int(round(size / res))
    ny, nx = hm.shape
    if k + 1 > nx or k + 1 > ny:
        raise TerrainFileError(
            f"terrain is {(nx - 1) * res:.1f} m × {(ny - 1) * res:.1f} m, smaller than the {size:g} m demo window")
    slope = hm.slope()
    valid = np.isfinite(hm.z)
    stride = max(k // 4, 1)
    best: tuple[float, int, int] | None = None
    for i in range(0, ny - k, stride):
        for j in range(0, nx - k, stride):
            if not valid[i : i + k + 1, j : j + k + 1].all():
                continue
            s = float(np.nanmean(slope[i : i + k + 1, j : j + k + 1]))
            if best is None or s < best[0]:
                best = (s, i, j)
    if best is None:
        raise TerrainFileError(f"no {size:g} m × {size:g} m window of the terrain is fully covered by data")
    _, i, j = best
    return float(hm.x[j]), float(hm.y[i])


def real_terrain(path: str | Path, *, size: float = DEMO_SIZE, resolution: float = DEMO_RESOLUTION,
                 roughness: float = ROUGHNESS_RMS, seed: int = 0, density: float = DEMO_DENSITY) -> Terrain:
    """A demo terrain from a real survey file (any format `joulepath.terrain.io.read` reads).

    Steps (docs/demo.md): read; a cloud is rasterised at its own auto resolution (≥ 1 point per cell), a map is
    used as is; the map is moved to local coordinates (`HeightMap.recentred`); the fully covered ``size`` m
    window of least mean slope is cropped (`choose_window`); it is resampled to ``resolution`` by bilinear
    interpolation (`HeightMap.resample`); seeded roughness of RMS ``roughness`` m (`add_roughness`) stands in for
    the sub-metre relief the survey cannot resolve; a ``density`` pts/m² cloud is sampled from the result.
    """
    from joulepath.terrain import PointCloud, auto_resolution, rasterise, sample_cloud
    from joulepath.terrain.io import read

    path = Path(path)
    obj = read(path)
    if isinstance(obj, PointCloud):
        hm = rasterise(obj, auto_resolution(obj.density()))
    else:
        hm = obj
    hm = hm.recentred()
    xmin, ymin = choose_window(hm, size)
    win = hm.crop(xmin, ymin, xmin + size, ymin + size)
    win = win.resample(resolution)
    win = HeightMap(win.z, win.resolution, (0.0, 0.0), crs=win.crs,
                    offset=(win.offset[0] + win.origin[0], win.offset[1] + win.origin[1], win.offset[2]))
    if not np.isfinite(win.z).all():
        win = win.filled("linear")
    win = add_roughness(win, roughness, seed=seed)
    return Terrain(sample_cloud(win, density=density, seed=seed), win, path.stem)


# --------------------------------------------------------------------------------------------------- problems


def demo_problems(planner: Any, *, n: int = 3, distances: Sequence[float] = DEMO_DISTANCES, seed: int = 0,
                  margin: float = 1.5, tries: int = 400) -> list[DemoProblem]:
    """``n`` random problems whose start and goal pass ``planner.validate`` (inside the map with a ``margin`` [m],
    start yaw facing the goal, goal at ``distances[i % len]`` [m]).

    ``planner`` should hold a cheap model (validation predicts the 9 edges from the start). Raises
    `PlanningError` when the terrain offers no valid problem in ``tries`` draws.
    """
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = planner.terrain.heightmap.bounds
    out: list[DemoProblem] = []
    attempts = 0
    while len(out) < n:
        d = float(distances[len(out) % len(distances)])
        attempts += 1
        if attempts > tries:
            raise PlanningError(f"found only {len(out)} of {n} traversable start–goal problems on this terrain "
                                f"after {tries} draws (too steep or rough for the rover?)")
        sx, sy = rng.uniform(xmin + margin, xmax - margin), rng.uniform(ymin + margin, ymax - margin)
        a = rng.uniform(-np.pi, np.pi)
        gx, gy = sx + d * np.cos(a), sy + d * np.sin(a)
        if not (xmin + margin <= gx <= xmax - margin and ymin + margin <= gy <= ymax - margin):
            continue
        start = np.array([sx, sy, a])
        goal = np.array([gx, gy])
        try:
            planner.validate(start, goal)
        except PlanningError:
            continue
        out.append(DemoProblem(f"P{len(out) + 1}", np.round(start, 4), np.round(goal, 4)))
    return out


# --------------------------------------------------------------------------------------------------- orchestration


def _resolve_models(models: Sequence[Any], spec: Any) -> list[Any]:
    from joulepath.models import load_model

    out = []
    for m in models:
        out.append(load_model(m, spec=spec) if isinstance(m, str | Path) else m)
    names = [str(getattr(m, "name", type(m).__name__)) for m in out]
    if len(set(names)) != len(names):
        raise JoulepathError(f"--models lists a model twice ({', '.join(names)})")
    return out


def _is_sim(model: Any) -> bool:
    from joulepath.models import SimulatorModel

    return isinstance(model, SimulatorModel)


def run_demo(out_dir: str | Path, *, terrain: Terrain | str | Path | None = None, seed: int = 0,
             models: Sequence[Any] = DEMO_MODELS, n_problems: int = 3, distances: Sequence[float] = DEMO_DISTANCES,
             max_nodes: int = MAX_NODES, sim_max_nodes: int = SIM_MAX_NODES, sim_problems: int = SIM_PROBLEMS,
             size: float = DEMO_SIZE,
             problems: Sequence[DemoProblem] | None = None, progress: Progress | None = None) -> DemoResult:
    """Generate (or load) a terrain, plan ``n_problems`` problems with every model, verify, write the report.

    Parameters
    ----------
    out_dir : path
        Report directory (created).
    terrain : Terrain, path or None
        None: `demo_terrain(seed)`; a path: `real_terrain(path, seed=seed)`.
    models : names or EnergyModel objects
        Default the shipped ``conv1d``, ``ramp`` and the simulator ``sim``.
    max_nodes, sim_max_nodes : int
        Expansion budgets of the learned models and of the simulator planner, per problem.
    sim_problems : int
        The simulator planner solves only the first ``sim_problems`` problems (the shortest; ~1–2 s per node).
    problems : optional fixed problems (else `demo_problems`).
    progress : callable(str), optional
        Told what is happening (the CLI prints it).

    Returns
    -------
    DemoResult
    """
    from joulepath.planning import Planner
    from joulepath.planning.verify import verify_plan
    from joulepath.rover import default_spec
    from joulepath.sim import Simulator

    say = progress or (lambda _msg: None)
    t_all = time.perf_counter()
    timings: dict[str, float] = {}
    spec = default_spec()
    loaded = _resolve_models(models, spec)  # first, so a missing model fails before any work
    if not loaded:
        raise JoulepathError("no models to plan with")
    t0 = time.perf_counter()
    if terrain is None:
        terr = demo_terrain(seed, size=size)
        origin = f"procedural `{DEMO_FAMILY}` terrain, seed {seed}"
    elif isinstance(terrain, Terrain):
        terr = terrain
        origin = f"terrain `{terr.name}`"
    else:
        terr = real_terrain(terrain, size=size, seed=seed)
        origin = (f"real survey `{Path(terrain).name}`: {size:g} m window of least mean slope, bilinear resample "
                  f"to {DEMO_RESOLUTION} m, seeded roughness {ROUGHNESS_RMS * 1e3:g} mm RMS (seed {seed})")
    hm = terr.heightmap
    timings["terrain_s"] = time.perf_counter() - t0
    say(f"terrain: {origin} ({hm.shape[1]}×{hm.shape[0]} cells, {len(terr.cloud)} points)")

    planners = {id(m): Planner(m, terr, spec=spec, max_nodes=sim_max_nodes if _is_sim(m) else max_nodes)
                for m in loaded}
    cheap = next((m for m in loaded if not _is_sim(m)), loaded[0])
    t0 = time.perf_counter()
    probs = list(problems) if problems is not None else demo_problems(
        planners[id(cheap)], n=n_problems, distances=distances, seed=seed)
    timings["problems_s"] = time.perf_counter() - t0
    probs = sorted(probs, key=lambda p: p.distance)
    for i, p in enumerate(probs):
        p.name = f"P{i + 1}"
    say("problems: " + "; ".join(f"{p.name} {p.distance:.1f} m" for p in probs))

    sim_model = next((m for m in loaded if _is_sim(m)), None)
    simulator = sim_model.simulator(hm) if sim_model is not None else Simulator(hm, spec=spec)
    entries: list[PlanResult] = []
    t_plan = t_verify = 0.0
    for i, prob in enumerate(probs):
        for m in loaded:
            if _is_sim(m) and i >= sim_problems:
                continue
            name = str(getattr(m, "name", type(m).__name__))
            t0 = time.perf_counter()
            res = planners[id(m)].plan(prob.start, prob.goal)
            t_plan += time.perf_counter() - t0
            res.problem = prob.name
            t0 = time.perf_counter()
            if res.found and len(res.primitives):  # each edge from its exact nominal start pose
                res.verification = verify_plan(res, terr, simulator, driven=False)
            t_verify += time.perf_counter() - t0
            say(f"{prob.name} {name}: {res.reason}, {len(res.primitives)} edges, {res.nodes_expanded} nodes in "
                f"{res.total_time_s:.2f} s; predicted {_j(res.predicted_energy)}, real {_j(res.real_energy)}")
            entries.append(res)
    timings["planning_s"] = t_plan
    timings["verification_s"] = t_verify
    head = headline_table(entries)
    notes = [f"Terrain: {origin}.",
             f"{len(probs)} problems ({', '.join(f'{p.name}: {p.distance:.1f} m' for p in probs)}); node budget "
             f"{max_nodes} per problem ({sim_max_nodes} for the simulator planner); goal radius "
             f"{next(iter(planners.values())).tolerance:g} m."
             + (f" The simulator planner (sim) solves only the {min(sim_problems, len(probs))} shortest "
                "problem(s): it simulates 9 primitives per expanded node." if sim_model is not None
                and sim_problems < len(probs) else ""),
             "Real energy: the MuJoCo simulator drives every planned edge from its nominal start pose."]
    t0 = time.perf_counter()
    files = write_report(out_dir, terr, entries, head, title="joulepath demo", notes=notes)
    timings["report_s"] = time.perf_counter() - t0
    timings["total_s"] = time.perf_counter() - t_all
    if sim_model is None and hasattr(simulator, "close"):
        simulator.close()
    return DemoResult(terr, probs, entries, head, files, timings, notes)


def _j(v: float) -> str:
    return f"{v:.1f} J" if math.isfinite(v) else "–"
