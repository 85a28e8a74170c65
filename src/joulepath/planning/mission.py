"""A receding-horizon mission in the simulator: plan, drive a few edges closed-loop, re-plan from where the rover
really is, until the goal (`run_mission` -> `Mission`, ``joulepath drive``).

Each step plans from the current pose with a `Planner` (its defaults unless told otherwise), drives the first
``replan_every`` edges of the plan in one closed-loop drive (`Simulator.drive_path`: the path tracker, wheels and
steering motor metered per edge) and takes the pivot pose the drive ended at as the next start. The mission ends

* ``"reached"``: the pose reached is within the goal tolerance,
* ``"fault"``: a drive faulted (``Mission.fault`` names it: ``off_path``, ``stall``, ``tipover``, …),
* ``"no_path"`` / ``"budget_exhausted"``: a re-plan found no path,
* ``"refused"``: the planner refused the pose reached (off the map, untraversable; ``Mission.message``),
* ``"max_edges"``: ``max_edges`` edges were driven.

What the simulator drives is the truth (its own `RoverSpec`, which may differ from the one the model was made for):
the model and the planner keep theirs. Each drive starts the way `Simulator.drive_path` starts one: the rover is
placed at rest on the first arc extended backwards, run in to speed and metered from the pose reached; so at a
re-plan the position and heading carry over exactly, the speed and the steering state do not, and the run-in is
not metered (docs/planning.md). ``predicted_energy`` of an edge is the model's net energy for it, recorded when
the edge was planned, before it is driven; ``measured_energy`` is what the drive metered for it. With a
`ResidualSpread` (or an adaptive model) each edge also records, at the same moment, its predictive distribution
(``predicted_mean``, ``predicted_std``), from which `Mission.energy_band` gives the predicted mission energy with
its interval along the route (the edges' AR(1)-correlated errors plus the `DriveOverhead` of driving them in one
drive) and `Mission.battery_wh` the battery state for a starting charge (docs/battery.md).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from joulepath.errors import PlanningError
from joulepath.models.adaptive import AdaptiveEnergyModel
from joulepath.models.base import EnergyModel
from joulepath.models.uncertainty import ResidualSpread, UncertainEnergyModel
from joulepath.planning.budget import DRIVE_OVERHEAD, NO_OVERHEAD, WH, DriveOverhead
from joulepath.planning.planner import DEFAULT_TOLERANCE, Planner
from joulepath.planning.result import PlanResult
from joulepath.rover import RoverSpec
from joulepath.terrain.bundle import Terrain

REASONS = ("reached", "fault", "no_path", "budget_exhausted", "refused", "max_edges")
"""Why a mission ended (`Mission.reason`)."""

DEFAULT_REPLAN_EVERY = 4
"""Edges driven per plan before re-planning: long enough that curvature changes inside a drive are paid as in
a whole-path drive (each re-plan restarts the drive from rest), short enough to correct drift every ~5.5 m."""

DEFAULT_MAX_EDGES = 40
"""Most edges a mission drives (55 m of arcs) before it gives up with ``"max_edges"``."""

GOAL_MARGIN = 0.1
"""How much closer [m] than the goal tolerance each plan aims (its goal radius is ``tolerance − GOAL_MARGIN``, at
least half the tolerance): plans end anywhere inside their radius, and a drive that ends a few centimetres off a
plan ending on the rim would otherwise leave the rover just outside, to re-plan 1.375 m arcs around the goal."""

MissionProgress = Callable[[str, "Mission"], None]
"""``progress(event, mission)``: ``event`` is ``"plan"`` after each planning query (`Mission.plans` grew) and
``"edge"`` after each edge driven (`Mission.edges` grew); ``mission`` is the record so far."""


@dataclass
class MissionEdge:
    """One edge as planned and driven.

    Attributes
    ----------
    pose : (3,) float
        The edge's nominal start pose (x, y, yaw) in its plan [m, m, rad].
    primitive : int
    predicted_energy : float
        The model's net energy E_c − E_r of the edge [J], from its plan (before it was driven).
    measured_energy : float
        Net energy [J] the closed-loop drive metered for the edge, wheels and steering motor (up to the fault for
        a faulted edge).
    status : str
        ``"ok"`` or the fault of the drive in which this edge was being driven.
    end_pose : (3,) float
        Pivot pose where the edge ended (its end-line crossing, or where the drive stopped at a fault).
    plan : int
        Index of the plan (`Mission.plans`) the edge came from.
    predicted_mean, predicted_std : float
        The model's predictive distribution of the edge's net energy driven alone [J] (the spread's bias included;
        an adaptive model's posterior predictive), recorded with ``predicted_energy`` before the edge was driven;
        NaN when the model gives no distribution.
    curvature : float
        The primitive's curvature [1/m] (the drive overhead's turning term).
    """

    pose: np.ndarray
    primitive: int
    predicted_energy: float
    measured_energy: float
    status: str
    end_pose: np.ndarray
    plan: int
    predicted_mean: float = math.nan
    predicted_std: float = math.nan
    curvature: float = 0.0

    def to_json(self) -> dict[str, Any]:
        return {"pose": _list(self.pose), "primitive": int(self.primitive),
                "predicted_energy": float(self.predicted_energy), "measured_energy": float(self.measured_energy),
                "status": self.status, "end_pose": _list(self.end_pose), "plan": int(self.plan),
                "predicted_mean": _num(self.predicted_mean), "predicted_std": _num(self.predicted_std)}


@dataclass
class Mission:
    """A receding-horizon mission (`run_mission`).

    Attributes
    ----------
    start : (3,) float
    goal : (2,) float
    tolerance : float
        Goal radius [m].
    model : str
    reached : bool
    reason : str
        One of `REASONS`.
    edges : list of MissionEdge
        Every edge driven, in order (a faulted edge last, with its status).
    plans : list of PlanResult
        Every planning query, in order (the first from ``start``, each later one from the pose reached).
    fault : str or None
        The fault of the drive that ended the mission (reason ``"fault"``).
    message : str
        Why the planner refused a pose (reason ``"refused"``), else "".
    edge_correlation : float
        AR(1) correlation ρ of consecutive edges' errors used by `energy_band` (the spread's).
    edge_time_s : float
        Driving time of one edge [s] (arc length / speed), for the hotel load.
    hotel_w : float
        Avionics load [W] paid over the driving time (in `energy_band` and `battery_wh`).
    battery_j : float or None
        Starting charge [J] of `battery_wh` (None: no battery state).
    adaptation : dict or None
        The adaptive model's posterior at the end (`AdaptiveEnergyModel.state`) and the rovers, with ``adapt``.
    approach_energy : float
        Net energy [J] of the terminal approach that ends the last drive at the goal point (`Simulator.drive_path`;
        0 when there was none). Not part of ``total_measured_energy``, which stays comparable with the predicted
        total edge for edge; the battery pays both.
    approach_duration_s : float
        Time [s] of that approach (the hotel load runs during it too).
    final_pose : (3,) float64 or None
        Pivot pose after the last drive, its terminal approach included (None until a last stretch is driven).
    overhead : DriveOverhead
        What an edge costs inside one drive on top of its predictive distribution (`energy_band`):
        `DRIVE_OVERHEAD` for a model of edges driven alone; `NO_OVERHEAD` with ``adapt``, whose posterior learns
        from the drives themselves (its offset absorbs the overhead, its noise includes τ).
    """

    start: np.ndarray
    goal: np.ndarray
    tolerance: float
    model: str
    reached: bool = False
    reason: str = ""
    edges: list[MissionEdge] = field(default_factory=list)
    plans: list[PlanResult] = field(default_factory=list)
    fault: str | None = None
    message: str = ""
    edge_correlation: float = 0.0
    edge_time_s: float = 6.875
    hotel_w: float = 0.0
    battery_j: float | None = None
    adaptation: dict[str, Any] | None = None
    overhead: DriveOverhead = DRIVE_OVERHEAD
    approach_energy: float = 0.0
    approach_duration_s: float = 0.0
    final_pose: np.ndarray | None = None

    @property
    def replans(self) -> int:
        """Planning queries after the first (each from a pose the rover reached)."""
        return max(len(self.plans) - 1, 0)

    @property
    def completed(self) -> list[MissionEdge]:
        """The edges driven to their end line (status ``"ok"``)."""
        return [e for e in self.edges if e.status == "ok"]

    @property
    def total_predicted_energy(self) -> float:
        """Σ predicted net energy [J] of the completed edges (a faulted edge is left out of both totals)."""
        return float(sum(e.predicted_energy for e in self.completed))

    @property
    def total_measured_energy(self) -> float:
        """Σ measured net energy [J] of the completed edges, wheels and steering (what the battery paid for
        them; a faulted edge's energy up to the fault stays in its edge record)."""
        return float(sum(e.measured_energy for e in self.completed))

    @property
    def driven_path(self) -> np.ndarray:
        """(m+1, 3) pivot poses of the drive: the start, then where each edge driven ended."""
        return np.array([self.start, *(e.end_pose for e in self.edges)], dtype=np.float64).reshape(-1, 3)

    @property
    def goal_miss_m(self) -> float:
        """Horizontal distance [m] from the last pose reached (after the terminal approach) to the goal."""
        last = self.driven_path[-1] if self.final_pose is None else self.final_pose
        return float(np.hypot(*(last[:2] - self.goal)))

    @property
    def has_distribution(self) -> bool:
        """Whether every edge recorded a predictive distribution (finite ``predicted_std``)."""
        return bool(self.edges) and all(math.isfinite(e.predicted_std) for e in self.edges)

    def energy_band(self, overhead: DriveOverhead | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Predicted cumulative energy [J] after each edge, mean (m,) and std (m,), hotel load included.

        Edge i costs N(predicted_mean_i, predicted_std_i²) (``predicted_energy`` and σ = 0 where no distribution
        was recorded) plus its drive overhead o_i ~ N(a + c·|κ_i − κ_{i−1}|, τ²) (κ_{−1} = 0 at the first edge of
        each plan: every drive restarts from rest) plus ``hotel_w · edge_time_s``; the edges' errors are AR(1)-
        correlated with ``edge_correlation`` *within* a mission, the overheads independent
        (`joulepath.planning.budget.path_energy`, cumulatively). ``overhead`` None: the mission's own.
        """
        overhead = self.overhead if overhead is None else overhead
        m = len(self.edges)
        if m == 0:
            return np.zeros(0), np.zeros(0)
        mu = np.array([e.predicted_mean if math.isfinite(e.predicted_mean) else e.predicted_energy
                       for e in self.edges])
        sd = np.array([e.predicted_std if math.isfinite(e.predicted_std) else 0.0 for e in self.edges])
        prev = np.array([0.0] + [e.curvature for e in self.edges[:-1]])
        first = np.array([i == 0 or self.edges[i].plan != self.edges[i - 1].plan for i in range(m)])
        prev[first] = 0.0
        o = overhead.offset_j + overhead.per_turn_j * np.abs(np.array([e.curvature for e in self.edges]) - prev)
        mean = np.cumsum(mu + o + self.hotel_w * self.edge_time_s)
        lag = np.abs(np.subtract.outer(np.arange(m), np.arange(m)))
        cov = np.outer(sd, sd) * float(self.edge_correlation) ** lag
        var = np.array([cov[: k + 1, : k + 1].sum() for k in range(m)]) + overhead.std_j**2 * np.arange(1, m + 1)
        return mean, np.sqrt(np.maximum(var, 0.0))

    def battery_wh(self) -> np.ndarray:
        """(m+1,) charge [Wh] left at the start and after each edge: ``battery_j`` less the measured energy and the
        hotel load (a recovered edge charges it back); empty without ``battery_j``."""
        if self.battery_j is None:
            return np.zeros(0)
        used = np.cumsum([e.measured_energy + self.hotel_w * self.edge_time_s for e in self.edges])
        return (self.battery_j - np.concatenate([[0.0], used])) / WH

    def to_json(self) -> dict[str, Any]:
        """mission.json: ``{"reached", "reason", "edges", "total_predicted_energy", "total_measured_energy",
        "replans", "driven_path"}`` then ``fault``, ``message``, ``start``, ``goal``, ``tolerance``, ``model``,
        ``goal_miss_m`` (after the terminal approach), ``approach_energy``, ``approach_duration_s`` and
        ``plans`` (per plan: ``at_edge``, the mission edge it starts at, ``reason``,
        ``poses``, ``primitives``, ``predicted_energy``). Strict JSON: no NaN."""
        at = 0
        plans = []
        for i, p in enumerate(self.plans):
            plans.append({"at_edge": at, "reason": p.reason, "poses": _list(np.round(p.poses, 6)),
                          "primitives": [int(v) for v in p.primitives],
                          "predicted_energy": _num(p.predicted_energy)})
            at += sum(e.plan == i for e in self.edges)
        return {
            "reached": bool(self.reached),
            "reason": self.reason,
            "edges": [e.to_json() for e in self.edges],
            "total_predicted_energy": self.total_predicted_energy,
            "total_measured_energy": self.total_measured_energy,
            "replans": self.replans,
            "driven_path": _list(np.round(self.driven_path, 6)),
            "fault": self.fault,
            "message": self.message,
            "start": _list(self.start),
            "goal": _list(self.goal),
            "tolerance": float(self.tolerance),
            "model": self.model,
            "goal_miss_m": self.goal_miss_m,
            "approach_energy": float(self.approach_energy),
            "approach_duration_s": float(self.approach_duration_s),
            "plans": plans,
            **self._battery_json(),
        }

    def _battery_json(self) -> dict[str, Any]:
        """mission.json's ``predicted_band`` (cumulative mean and std [J] after each edge, with the ρ, hotel load and
        edge time used), ``battery`` (start Wh, Wh left after each edge, end Wh) and ``adaptation``."""
        out: dict[str, Any] = {}
        if self.has_distribution:
            mean, std = self.energy_band()
            out["predicted_band"] = {"mean_j": _list(mean), "std_j": _list(std),
                                     "edge_correlation": float(self.edge_correlation), "hotel_w": self.hotel_w,
                                     "edge_time_s": self.edge_time_s,
                                     "drive_overhead": dataclasses.asdict(self.overhead)}
        if self.battery_j is not None:
            left = self.battery_wh()
            approach_wh = (self.approach_energy + self.hotel_w * self.approach_duration_s) / WH
            out["battery"] = {"start_wh": self.battery_j / WH, "hotel_w": self.hotel_w,
                              "remaining_wh": _list(left), "end_wh": float(left[-1] - approach_wh)}
        if self.adaptation is not None:
            out["adaptation"] = self.adaptation
        return out


def run_mission(
    model: EnergyModel,
    terrain: Terrain,
    start: Any,
    goal: Any,
    simulator: Any = None,
    *,
    rover: RoverSpec | None = None,
    replan_every: int = DEFAULT_REPLAN_EVERY,
    max_edges: int = DEFAULT_MAX_EDGES,
    tolerance: float = DEFAULT_TOLERANCE,
    planner_options: Mapping[str, Any] | None = None,
    progress: MissionProgress | None = None,
    adapt: bool | AdaptiveEnergyModel = False,
    spread: ResidualSpread | None = None,
    battery_j: float | None = None,
    hotel_w: float = 0.0,
    transitions: bool = False,
) -> Mission:
    """Drive from ``start`` to ``goal`` in the simulator, re-planning every ``replan_every`` edges.

    Parameters
    ----------
    model : EnergyModel
        Edge costs of the planner (and the predicted energies).
    terrain : Terrain
    start : (3,) float
        Start pose (x, y, yaw) [m, m, rad].
    goal : (2,) float
        Goal (x, y) [m].
    simulator : Simulator, optional
        The truth: ``drive_path(poses (n+1, 3), primitives (n,), goal=(2,)) -> PathDriveResult`` on this
        terrain; default a `joulepath.sim.Simulator` of the terrain's height map for ``rover``.
    rover : RoverSpec, optional
        The simulated rover when ``simulator`` is not given (default `default_spec()`); the model and the
        planner keep their own spec.
    replan_every : int
        Edges of each plan driven before re-planning (≥ 1).
    max_edges : int
        Most edges driven (≥ 1).
    tolerance : float
        Goal radius [m] of "reached"; the planner aims within ``tolerance − GOAL_MARGIN`` (`GOAL_MARGIN`).
    planner_options : mapping, optional
        Keyword arguments of `Planner` (its defaults otherwise; ``tolerance`` is this function's).
    progress : callable(event, mission), optional
        See `MissionProgress`.
    adapt : bool or AdaptiveEnergyModel
        Online adaptation: the model is wrapped in an `AdaptiveEnergyModel` (a closed-form Bayesian correction of
        its net energy, `joulepath.models.adaptive`; its measurement noise is the spread's σ, or 5 J without one,
        with the drive overhead's τ in quadrature, since what it learns from are closed-loop drives), every
        completed edge's measured energy updates it, and the next plan is made with the updated model (the
        planner's edge-cost cache is cleared after each update). Each edge's ``predicted_energy`` is still the one
        its plan recorded before the edge was driven. An `AdaptiveEnergyModel` itself (``model`` is then ignored)
        continues from its posterior: a campaign of missions with one rover.
    spread : ResidualSpread, optional
        The model's residual spread: each edge's predictive σ (``predicted_std``), ``edge_correlation``, and the
        adaptive model's noise.
    battery_j : float, optional
        Starting charge [J] for `Mission.battery_wh`.
    hotel_w : float
        Avionics load [W] (≥ 0) paid over the driving time, in the battery state and the predicted band.
    transitions : bool
        Plan with the model wrapped in `joulepath.models.transition.TransitionModel` (curvature changes priced,
        `plan`'s default; outside the adaptive model, which then learns from each edge's measured energy less
        its transition term). False: every edge priced from a settled start.

    Raises
    ------
    PlanningError
        The first query is refused (start or goal off the map or untraversable), or a count is < 1.
    """
    if replan_every < 1 or max_edges < 1:
        raise PlanningError(f"replan_every {replan_every} and max_edges {max_edges} must be at least 1")
    start = np.asarray(start, dtype=np.float64).reshape(3)
    goal = np.asarray(goal, dtype=np.float64).reshape(-1)[:2]
    opts = dict(planner_options or {})
    opts["tolerance"] = max(float(tolerance) - GOAL_MARGIN, 0.5 * float(tolerance))
    if not (hotel_w >= 0 and math.isfinite(hotel_w)):
        raise PlanningError(f"hotel_w must be ≥ 0, got {hotel_w}")
    if isinstance(adapt, AdaptiveEnergyModel):
        model = adapt
    elif adapt:
        model = AdaptiveEnergyModel(model, spread=spread, extra_std=DRIVE_OVERHEAD.std_j)
    adaptive = model if isinstance(model, AdaptiveEnergyModel) else None
    if transitions:
        from joulepath.models.transition import TransitionModel

        model = TransitionModel(model)
    planner = Planner(model, terrain, **opts)
    say = progress or (lambda _e, _m: None)
    sp = spread if spread is not None else getattr(model, "spread", None)
    mission = Mission(start=start, goal=goal, tolerance=float(tolerance), model=planner.model_name,
                      edge_correlation=float(getattr(sp, "edge_correlation", 0.0) or 0.0),
                      edge_time_s=float(planner.lattice.length) / float(planner.spec.control.speed),
                      hotel_w=float(hotel_w), battery_j=None if battery_j is None else float(battery_j),
                      overhead=NO_OVERHEAD if adaptive is not None else DRIVE_OVERHEAD)
    dist = _distribution_model(planner.model, spread)
    own = simulator is None
    if own:
        from joulepath.sim import Simulator

        simulator = Simulator(terrain.heightmap, spec=rover)
    try:
        _drive(mission, planner, simulator, replan_every, max_edges, say, dist)
    finally:
        if own:
            simulator.close()
    if adaptive is not None:
        mission.adaptation = {"posterior": adaptive.state(), "model_rover": planner.spec.name,
                              "model_rover_hash": planner.spec.hash}
    return mission


def _distribution_model(model: Any, spread: ResidualSpread | None) -> Any:
    """What gives each planned edge its predictive distribution: the model itself when it has one (an adaptive
    model), else the model with ``spread``; None without either."""
    if hasattr(model, "predict_distribution"):
        return model
    return None if spread is None else UncertainEnergyModel(model, spread)


def _drive(mission: Mission, planner: Planner, simulator: Any, replan_every: int, max_edges: int,
           say: MissionProgress, dist: Any = None) -> None:
    """The mission loop of `run_mission`: fills ``mission`` in place."""
    goal, tolerance = mission.goal, mission.tolerance
    pose = mission.start
    while True:
        if np.hypot(*(pose[:2] - goal)) <= tolerance:
            mission.reached, mission.reason = True, "reached"
            break
        if len(mission.edges) >= max_edges:
            mission.reason = "max_edges"
            break
        try:
            plan = planner.plan(pose, goal)
        except PlanningError as exc:
            if not mission.plans:
                raise
            mission.reason, mission.message = "refused", str(exc)
            break
        mission.plans.append(plan)
        say("plan", mission)
        if not plan.found or len(plan.primitives) == 0:
            mission.reason = plan.reason if plan.reason in REASONS else "no_path"
            break
        n = min(replan_every, len(plan.primitives), max_edges - len(mission.edges))
        mean, std = _predictive(dist, planner, plan, n)  # before the drive (and before any update from it)
        curv = planner.lattice.curvature(plan.primitives[:n])
        final = n == len(plan.primitives)  # the plan's last stretch: the drive ends with the terminal approach
        drive = simulator.drive_path(plan.poses[: n + 1], plan.primitives[:n], goal=goal if final else None)
        index = len(mission.plans) - 1
        for j in range(n):
            done = j < drive.edges_completed
            if not done and j > drive.edges_completed:
                break  # never reached: the drive stopped at a fault on an earlier edge
            end = drive.edge_end_poses[j] if done else drive.end_pose
            mission.edges.append(MissionEdge(
                pose=plan.poses[j].copy(), primitive=int(plan.primitives[j]),
                predicted_energy=float(plan.energy_net[j]), measured_energy=float(drive.per_edge[j]),
                status="ok" if done else str(drive.status), end_pose=np.asarray(end, dtype=np.float64).copy(),
                plan=index, predicted_mean=float(mean[j]), predicted_std=float(std[j]), curvature=float(curv[j])))
            say("edge", mission)
        if not drive.complete:
            mission.reason, mission.fault = "fault", str(drive.status)
            break
        _adapt(planner, plan, drive, n)
        pose = np.asarray(drive.end_pose, dtype=np.float64).reshape(3)
        if final:
            mission.approach_energy += float(getattr(drive, "approach_energy", 0.0))
            mission.approach_duration_s += float(getattr(drive, "approach_duration_s", 0.0))
            mission.final_pose = pose.copy()


def _predictive(dist: Any, planner: Planner, plan: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Predictive mean and std (n,) [J] of the plan's first ``n`` edges (NaN without a distribution model)."""
    if dist is None:
        return np.full(n, math.nan), np.full(n, math.nan)
    from joulepath.features.edges import EdgeBatch

    edges = EdgeBatch(plan.poses[:n], plan.primitives[:n], planner.terrain, planner.lattice, planner.spec)
    pred, std = dist.predict_distribution(edges)
    return (np.asarray(pred.net, dtype=np.float64).reshape(n), np.asarray(std, dtype=np.float64).reshape(n))


def _adapt(planner: Planner, plan: Any, drive: Any, n: int) -> None:
    """Feed the ``n`` edges just driven (their measured energies [J], less the transition term the planner
    priced on top of the adaptive model, `Planner.path_transitions`) to an adaptive model, then forget the
    planner's cached costs, which the update made stale. No-op for other models."""
    update = getattr(planner.model, "update", None)
    if update is None or n == 0:
        return
    from joulepath.features.edges import EdgeBatch

    edges = EdgeBatch(plan.poses[:n], plan.primitives[:n], planner.terrain, planner.lattice, planner.spec)
    transitions = np.asarray(planner.path_transitions(np.asarray(plan.primitives)), dtype=np.float64)[:n]
    update(edges, np.asarray(drive.per_edge[:n], dtype=np.float64) - transitions)
    planner.clear_cache()


def _list(a: Any) -> list[Any]:
    return np.asarray(a, dtype=np.float64).tolist()


def _num(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None
