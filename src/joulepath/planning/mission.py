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
the edge was planned, before it is driven; ``measured_energy`` is what the drive metered for it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from joulepath.errors import PlanningError
from joulepath.models.base import EnergyModel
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
    """

    pose: np.ndarray
    primitive: int
    predicted_energy: float
    measured_energy: float
    status: str
    end_pose: np.ndarray
    plan: int

    def to_json(self) -> dict[str, Any]:
        return {"pose": _list(self.pose), "primitive": int(self.primitive),
                "predicted_energy": float(self.predicted_energy), "measured_energy": float(self.measured_energy),
                "status": self.status, "end_pose": _list(self.end_pose), "plan": int(self.plan)}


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
        """Horizontal distance [m] from the last pose reached to the goal."""
        return float(np.hypot(*(self.driven_path[-1, :2] - self.goal)))

    def to_json(self) -> dict[str, Any]:
        """mission.json: ``{"reached", "reason", "edges", "total_predicted_energy", "total_measured_energy",
        "replans", "driven_path"}`` then ``fault``, ``message``, ``start``, ``goal``, ``tolerance``, ``model``,
        ``goal_miss_m`` and ``plans`` (per plan: ``at_edge``, the mission edge it starts at, ``reason``,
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
            "plans": plans,
        }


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
    planner = Planner(model, terrain, **opts)
    say = progress or (lambda _e, _m: None)
    mission = Mission(start=start, goal=goal, tolerance=float(tolerance), model=planner.model_name)
    own = simulator is None
    if own:
        from joulepath.sim import Simulator

        simulator = Simulator(terrain.heightmap, spec=rover)
    try:
        _drive(mission, planner, simulator, replan_every, max_edges, say)
    finally:
        if own:
            simulator.close()
    return mission


def _drive(mission: Mission, planner: Planner, simulator: Any, replan_every: int, max_edges: int,
           say: MissionProgress) -> None:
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
        drive = simulator.drive_path(plan.poses[: n + 1], plan.primitives[:n], goal=goal)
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
                plan=index))
            say("edge", mission)
        if not drive.complete:
            mission.reason, mission.fault = "fault", str(drive.status)
            break
        pose = np.asarray(drive.end_pose, dtype=np.float64).reshape(3)


def _list(a: Any) -> list[Any]:
    return np.asarray(a, dtype=np.float64).tolist()


def _num(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None
