"""The one-command demo: a 25–40 m mission over rough and smooth ground, planned by Conv1D and RampModel, driven.

`run_demo` makes a mission terrain (`mission_terrain`: a procedural map whose rough, rocky parts and smooth parts
are laid out by a seeded low-frequency mask; or a window of a real survey, `real_terrain`), picks ``n_problems``
seeded start–goal missions of 25–40 m on traversable ground (`demo_problems`), plans each with every model through
the default `Planner` (lattice mode, `BoundHeuristic`, ε-weighted), and checks every plan in the simulator twice
(DESIGN.md's named measures): *per-edge* (each edge alone from its nominal start pose, `verify_plan`, the paper's
Table II "real") and *driven* (the whole path in one closed-loop drive, `Simulator.drive_path`, steering motor
metered: what the battery pays). The driven record, `PathDriveResult.to_json`, is each plan's ``"driven"``.

The simulator as a planner (DynSim, model ``sim``) costs a physics rollout of 9 primitives per expanded node
(~2 s per node on 2 free cores), so it never plans the whole mission: when asked for, it plans a short *leg*
(the first `SIM_LEG` m of the first mission, towards its goal), which every other model also plans, so that
leg is compared like with like; its node budget is ``sim_max_nodes`` ("budget_exhausted" when it runs out).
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
from joulepath.evaluation.report import (
    battery_summary,
    driven_record,
    headline_table,
    mission_summary,
    set_driven,
    write_report,
)
from joulepath.planning.result import PlanResult
from joulepath.terrain.bundle import Terrain
from joulepath.terrain.heightmap import HeightMap

DEMO_FAMILY = "met"
"""Procedural family of the rough parts of the mission terrain (`mission_terrain`)."""
DEMO_SIZE = 40.0
"""Side [m] of the demo terrain (and of the window cut from a real survey): room for a 25–40 m traverse."""
DEMO_RESOLUTION = 0.0625
"""Height-map cell [m]: the 6.25 cm of the wheel-trace grids."""
DEMO_DENSITY = 256.0
"""Points per m² of the cloud sampled from the map (the paper's clouds)."""
DEMO_MODELS = ("conv1d", "ramp")
"""Default models: the learned model and its baseline. Add ``sim`` for DynSim on the short leg."""
DEMO_DISTANCES = (30.0, 26.0, 34.0)
"""Start–goal distances [m] of the demo missions (cycled when more problems are asked for)."""
DEMO_PROBLEMS = 1
"""Default number of missions (each ~1 s of planning and ~10 s of closed-loop driving per model)."""
SIM_LEG = 3.0
"""Length [m] of the leg (from the first mission's start towards its goal) that DynSim plans."""
SIM_MAX_NODES = 40
"""Default expansion budget of the simulator planner on its leg."""
SIM_PROBLEMS = 1
"""Kept for the old call signature: DynSim plans only the leg."""
MAX_NODES = 20_000
"""Default expansion budget of the learned models per problem."""
BATTERY_WH = 0.5
"""Default battery budget [Wh] of one mission (1800 J): the usable energy allotted to one traverse."""
CONFIDENCE = 0.95
"""Default confidence P of "within budget at P" (`plan_budget`)."""

SMOOTH_PARAMS = {"slope_rms": math.radians(4.0), "rock_density": 0.0, "texture": 0.001}
"""`met` parameters of the smooth parts of the mission terrain: gentle ground, no rocks, little texture."""
MASK_SCALE = 6.0
"""Correlation length [m] (Gaussian σ) of the field that lays out rough and smooth parts."""
MASK_EDGE = 0.35
"""Width (in the field's standard deviations) of the soft transition between rough and smooth ground."""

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
    """What `run_demo` produced: ``summary`` is `mission_summary` (driven energy per model, saving), ``battery``
    `battery_summary`."""

    terrain: Terrain
    problems: list[DemoProblem]
    plans: list[PlanResult]
    headline: list[dict[str, Any]]
    files: dict[str, Path]
    timings: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    battery: dict[str, Any] = field(default_factory=dict)


# --------------------------------------------------------------------------------------------------- terrain


def rough_mask(shape: tuple[int, int], resolution: float, seed: int = 0, scale: float = MASK_SCALE,
               edge: float = MASK_EDGE) -> np.ndarray:
    """(ny, nx) float in [0, 1]: 1 where the mission terrain is rough, 0 where smooth, about half of each.

    White noise (``default_rng(seed + 1)``) smoothed by a Gaussian of σ = ``scale`` m, standardised, then a
    logistic step of width ``edge`` standard deviations: patches a few metres across with soft borders.
    """
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(seed + 1)
    f = gaussian_filter(rng.standard_normal(shape), sigma=scale / resolution, mode="reflect")
    f = (f - f.mean()) / max(float(f.std()), 1e-12)
    return 1.0 / (1.0 + np.exp(-f / edge))


def mission_heightmap(seed: int = 0, size: float = DEMO_SIZE, family: str = DEMO_FAMILY,
                      resolution: float = DEMO_RESOLUTION) -> HeightMap:
    """A ``size`` m square map with rough and smooth parts: the ``family`` map (rocks, 10° RMS slope for ``met``)
    where `rough_mask` is 1, the same family with `SMOOTH_PARAMS` (4° RMS slope, no rocks) where it is 0, blended
    across the soft border. Both share the seed, so their large-scale ground has the same shape."""
    from joulepath.terrain.families import generate

    rough = generate(family, size=size, resolution=resolution, seed=seed)
    smooth = generate(family, size=size, resolution=resolution, seed=seed, **SMOOTH_PARAMS)
    w = rough_mask(rough.shape, resolution, seed)
    return HeightMap(w * rough.z + (1.0 - w) * smooth.z, resolution, rough.origin)


def demo_terrain(seed: int = 0, size: float = DEMO_SIZE, family: str = DEMO_FAMILY,
                 resolution: float = DEMO_RESOLUTION, density: float = DEMO_DENSITY) -> Terrain:
    """The mission terrain (`mission_heightmap`, 40 m × 40 m at 6.25 cm by default) with a 256 pts/m² cloud
    sampled from it (same seed)."""
    from joulepath.terrain import sample_cloud

    hm = mission_heightmap(seed, size=size, family=family, resolution=resolution)
    return Terrain(sample_cloud(hm, density=density, seed=seed), hm, f"{family}-mixed-seed{seed}")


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


def leg_problem(planner: Any, mission: DemoProblem, length: float = SIM_LEG) -> DemoProblem | None:
    """The first ``length`` m of ``mission`` towards its goal (same start), named ``<mission>-leg``; when that goal
    fails ``planner.validate``, the lengths ``length`` ± 0.5, ± 1 m are tried; None if none passes."""
    d = mission.goal - mission.start[:2]
    u = d / max(float(np.hypot(*d)), 1e-12)
    for dl in (0.0, 0.5, -0.5, 1.0, -1.0):
        goal = np.round(mission.start[:2] + (length + dl) * u, 4)
        try:
            planner.validate(mission.start, goal)
        except PlanningError:
            continue
        return DemoProblem(f"{mission.name}-leg", mission.start.copy(), goal)
    return None


def _drive(res: PlanResult, simulator: Any) -> None:
    """Drive a verified, found plan closed-loop (`joulepath.planning.verify.drive_plan`, what ``plan --verify``
    does) and attach its `PathDriveResult.to_json` record as ``res.verification.driven`` (`set_driven`), with the
    pivot's pose at every edge end (for the drawn driven path)."""
    from joulepath.planning.verify import drive_plan

    r = drive_plan(res, simulator)
    set_driven(res, r.to_json(), path=np.vstack([res.poses[:1], r.edge_end_poses]))


def plan_budget(res: PlanResult, model: Any, source: Any, planner: Any, battery_j: float,
                confidence: float) -> None:
    """Set ``res``'s battery fields (``energy_quantile``, ``p_within_budget``, ``within_budget``, ``budget``) from
    the path-energy distribution of `joulepath.planning.budget` (what ``plan --battery-wh --confidence`` reports):
    each edge's net energy N(μ_i, σ_i²) from the model's fitted spread (`with_uncertainty`: bias-corrected mean,
    heteroscedastic σ, the spread's edge correlation), plus the measured closed-loop `DRIVE_OVERHEAD`, no hotel
    load. Nothing is set for a plan not found or a model without a fitted spread (``budget["message"]`` says so).
    """
    from joulepath.errors import ModelFileError
    from joulepath.features.edges import EdgeBatch
    from joulepath.models.uncertainty import with_uncertainty
    from joulepath.planning.budget import DEFAULT_RHO, DRIVE_OVERHEAD, path_energy

    if not res.found or not len(res.primitives):
        return
    try:
        dm = with_uncertainty(model, source)
    except ModelFileError as exc:
        res.budget = {"battery_j": battery_j, "confidence": confidence, "message": str(exc)}
        return
    batch = EdgeBatch(res.poses[:-1], res.primitives, planner.terrain, planner.lattice, planner.spec,
                      feature_path=getattr(planner, "feature_path", None) or "exact")
    pred, std = dm.predict_distribution(batch)
    rho = float(getattr(dm.spread, "edge_correlation", DEFAULT_RHO))
    dist = path_energy(np.asarray(pred.net, dtype=float), std, rho=rho,
                       curvatures=planner.lattice.curvature(res.primitives), overhead=DRIVE_OVERHEAD)
    res.energy_quantile = dist.quantile(confidence)
    res.p_within_budget = dist.prob_within(battery_j)
    res.within_budget = bool(res.p_within_budget >= confidence)
    curv = planner.lattice.curvature(res.primitives)
    lo, hi = [0.0], [0.0]  # central (2P − 1) interval of the energy after each edge, along the route
    for i in range(1, len(res.primitives) + 1):
        di = path_energy(np.asarray(pred.net, dtype=float)[:i], std[:i], rho=rho, curvatures=curv[:i],
                         overhead=DRIVE_OVERHEAD)
        lo.append(di.quantile(1.0 - confidence))
        hi.append(di.quantile(confidence))
    res.budget = {"battery_j": battery_j, "confidence": confidence, "hotel_w": 0.0, "edge_correlation": rho,
                  "energy_mean_j": dist.mean, "energy_std_j": dist.std,
                  "route_interval_j": [[round(v, 3) for v in lo], [round(v, 3) for v in hi]],
                  "drive_overhead_j": float(np.sum(DRIVE_OVERHEAD.means(planner.lattice.curvature(res.primitives))))}


def run_demo(out_dir: str | Path, *, terrain: Terrain | str | Path | None = None, seed: int = 0,
             models: Sequence[Any] = DEMO_MODELS, n_problems: int = DEMO_PROBLEMS,
             distances: Sequence[float] = DEMO_DISTANCES, max_nodes: int = MAX_NODES,
             sim_max_nodes: int = SIM_MAX_NODES, sim_problems: int = SIM_PROBLEMS, sim_leg: float = SIM_LEG,
             battery_wh: float = BATTERY_WH, confidence: float = CONFIDENCE, size: float = DEMO_SIZE,
             drive: bool = True,
             problems: Sequence[DemoProblem] | None = None, progress: Progress | None = None) -> DemoResult:
    """Make (or load) a terrain, plan ``n_problems`` missions with every model, check them in the simulator
    (per-edge and driven), write the report.

    Parameters
    ----------
    out_dir : path
        Report directory (created).
    terrain : Terrain, path or None
        None: `demo_terrain(seed)`; a path: `real_terrain(path, seed=seed)`.
    models : names or EnergyModel objects
        Default the shipped ``conv1d`` and ``ramp``; a `SimulatorModel` (``sim``) plans only the leg.
    n_problems : int
        Seeded missions (`demo_problems`, distances cycled from ``distances`` [m]).
    max_nodes, sim_max_nodes : int
        Expansion budgets of the learned models (per problem) and of the simulator planner (on the leg).
    sim_problems : int
        0 skips the leg even when ``sim`` is among the models; otherwise DynSim plans the one leg.
    sim_leg : float
        Length [m] of the leg (`leg_problem`).
    battery_wh, confidence : float
        Battery budget [Wh] of one mission and the confidence P of "within budget at P" (`plan_budget`,
        `battery_summary`).
    drive : bool
        Drive every found plan closed-loop (the *driven* energy). False only for quick tests.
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
        origin = (f"procedural mission terrain, seed {seed}: `{DEMO_FAMILY}` (10° RMS slope, rocks) where a "
                  f"seeded {MASK_SCALE:g} m mask says rough, gentle rock-free ground (4° RMS slope) elsewhere")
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
    probs = sorted(probs, key=lambda p: p.distance)
    for i, p in enumerate(probs):
        p.name = f"P{i + 1}"
    sim_model = next((m for m in loaded if _is_sim(m)), None)
    leg = None
    if sim_model is not None and sim_problems > 0:
        leg = leg_problem(planners[id(cheap)], probs[0], sim_leg)
    timings["problems_s"] = time.perf_counter() - t0
    say("problems: " + "; ".join(f"{p.name} {p.distance:.1f} m" for p in probs)
        + (f"; DynSim leg {leg.name} {leg.distance:.1f} m" if leg is not None else ""))

    simulator = sim_model.simulator(hm) if sim_model is not None else Simulator(hm, spec=spec)
    entries: list[PlanResult] = []
    t_plan = t_verify = t_drive = 0.0
    jobs = [(p, [m for m in loaded if not _is_sim(m)]) for p in probs]
    if leg is not None:
        jobs.append((leg, loaded))
    for prob, which in jobs:
        for m in which:
            name = str(getattr(m, "name", type(m).__name__))
            t0 = time.perf_counter()
            res = planners[id(m)].plan(prob.start, prob.goal)
            t_plan += time.perf_counter() - t0
            res.problem = prob.name
            t0 = time.perf_counter()
            if res.found and len(res.primitives):  # each edge from its exact nominal start pose
                res.verification = verify_plan(res, terr, simulator, driven=False)
            t_verify += time.perf_counter() - t0
            if not _is_sim(m):
                src = models[loaded.index(m)] if isinstance(models[loaded.index(m)], str | Path) else name
                plan_budget(res, m, src, planners[id(m)], 3600.0 * battery_wh, confidence)
            t0 = time.perf_counter()
            if drive and res.found and len(res.primitives):
                _drive(res, simulator)
            t_drive += time.perf_counter() - t0
            rec = driven_record(res)
            say(f"{prob.name} {name}: {res.reason}, {len(res.primitives)} edges, {res.nodes_expanded} nodes in "
                f"{res.total_time_s:.2f} s; predicted {_j(res.predicted_energy)}, per-edge {_j(res.real_energy)}"
                + (f", driven {_j(float(rec['energy']))} ({rec['status']})" if rec else ""))
            entries.append(res)
    timings["planning_s"] = t_plan
    timings["verification_s"] = t_verify
    timings["driving_s"] = t_drive
    mission_ids = [p.name for p in probs]
    missions = [e for e in entries if e.problem in mission_ids]
    head = headline_table(missions)
    summary = mission_summary(missions)
    battery = battery_summary(missions, battery_wh, confidence)
    names = [str(getattr(m, "name", type(m).__name__)) for m in loaded if not _is_sim(m)]
    notes = [f"Terrain: {origin}.",
             f"{len(probs)} mission(s) ({', '.join(f'{p.name}: {p.distance:.1f} m' for p in probs)}), seed {seed}, "
             f"planned by {', '.join(names)} with the default planner (lattice, bound heuristic, ε-weighted; "
             f"node budget {max_nodes}, goal radius {next(iter(planners.values())).tolerance:g} m).",
             "Per-edge: the simulator drives every planned edge alone from its nominal start pose (the paper's "
             "Table II). Driven: the whole path in one closed-loop drive (path tracker, steering motor metered), "
             "what the battery pays; a faulted drive is reported as faulted, never totalled."]
    if leg is not None:
        notes.append(f"DynSim (sim) plans only the leg {leg.name} ({leg.distance:.1f} m from {probs[0].name}'s "
                     f"start towards its goal; node budget {sim_max_nodes}): at ~2 s per node it cannot plan the "
                     "whole mission within the demo's time. Every model plans that leg; it is tabled separately.")
    elif sim_model is not None:
        notes.append("DynSim (sim) was asked for, but no traversable leg was found; it planned nothing.")
    t0 = time.perf_counter()
    files = write_report(out_dir, terr, entries, head, title="joulepath demo", notes=notes, summary=summary,
                         battery=battery, missions=mission_ids)
    timings["report_s"] = time.perf_counter() - t0
    timings["total_s"] = time.perf_counter() - t_all
    if sim_model is None and hasattr(simulator, "close"):
        simulator.close()
    return DemoResult(terr, probs + ([leg] if leg is not None else []), entries, head, files, timings, notes,
                      summary, battery)


def _j(v: float) -> str:
    return f"{v:.1f} J" if math.isfinite(v) else "–"
