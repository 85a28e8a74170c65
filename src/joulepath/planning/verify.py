"""Real energy of a plan, two of the three named measures (DESIGN.md): *per-edge* and *driven*.

* Per-edge (the paper's Table II "real"): every edge ``i`` is driven alone from its nominal start pose
  ``poses[i]`` (settle, run-in, arc: exactly what `SimulatorModel` computes as a cost), all edges in one
  ``Simulator.drive`` batch; wheel motors only. For a DynSim plan this equals its prediction, so its prediction
  error is exactly zero.
* Driven (what a battery pays): the whole path in one closed-loop drive (``Simulator.drive_path``, a path tracker
  on the planned chain of arcs), every curvature change and the steering motor included; the
  `joulepath.sim.simulator.PathDriveResult.to_json` record, plan.json's ``"driven"``. A faulted drive keeps its
  status and its energy up to the fault; `PlanVerification.driven_energy` is NaN for it, so it is never totalled
  as a path's energy.

A plan stops anywhere inside the planner's goal radius (0.5 m by default); the drive then ends the way a rover
ends a mission, with a terminal approach to the goal point (brake, back up if the point is beside or behind,
drive to it: `Simulator.drive_path`), so ``goal_miss_m`` is where the rover really stopped. Its energy is
``"approach_energy"``, apart from ``"energy"`` (the planned edges, what a prediction is compared with): what the
battery paid for the whole drive is their sum.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from joulepath.planning.result import PlanResult, PlanVerification
from joulepath.terrain.bundle import Terrain

__all__ = ["PlanVerification", "drive_plan", "make_simulator", "verify_plan"]


def make_simulator(terrain: Terrain, models: Sequence[Any] = (), **kwargs: Any) -> Any:
    """A `joulepath.sim.Simulator` on the terrain's height map (imported lazily: MuJoCo is heavy).

    When ``models`` holds a `SimulatorModel`, its simulator on this terrain is returned instead, so planning
    and verification share one MuJoCo model (and the verification drives exactly what DynSim costed).
    """
    from joulepath.models import SimulatorModel
    from joulepath.sim import Simulator

    for m in models:
        if isinstance(m, SimulatorModel):
            return m.simulator(terrain.heightmap)
    return Simulator(terrain.heightmap, **kwargs)


def verify_plan(result: PlanResult, terrain: Terrain, simulator: Any = None, *, driven: bool = True
                ) -> PlanVerification:
    """Simulate a found plan's edges (one batch, per-edge) and drive the whole path closed-loop (driven).

    Parameters
    ----------
    result : PlanResult
        A found plan (an empty path gives empty arrays and no driven record).
    terrain : Terrain
    simulator : Simulator, optional
        Reused when given (build one per terrain and share it between models); else built here.
    driven : bool
        Also drive the whole path in one closed-loop drive (`drive_plan`) when the simulator provides
        ``drive_path``; the record goes to `PlanVerification.driven`.
    """
    k = len(result.primitives)
    if not result.found or k == 0:
        z = np.zeros(0)
        return PlanVerification(z, z.copy(), np.zeros(0, dtype=object), np.zeros((0, 3)))
    sim = simulator if simulator is not None else make_simulator(terrain)
    res = sim.drive(result.poses[:-1], result.primitives)
    out = PlanVerification(
        energy_consumed=np.asarray(res.energy_consumed, dtype=np.float64),
        energy_recovered=np.asarray(res.energy_recovered, dtype=np.float64),
        status=np.asarray(res.status, dtype=object),
        end_poses=np.asarray(res.end_poses, dtype=np.float64),
    )
    if driven and callable(getattr(sim, "drive_path", None)):
        out.driven = drive_plan(result, sim).to_json()
    return out


def drive_plan(result: PlanResult, simulator: Any) -> Any:
    """``simulator.drive_path(poses (k+1, 3), primitives (k,), goal=result.goal)``: one closed-loop drive of the
    found plan -> `joulepath.sim.simulator.PathDriveResult` (``goal_miss_m`` measured to the requested goal, after
    the terminal approach to it)."""
    goal = np.asarray(result.goal, dtype=np.float64)
    return simulator.drive_path(result.poses, result.primitives, goal=goal if np.all(np.isfinite(goal)) else None)
