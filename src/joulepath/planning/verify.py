"""Real energy of a plan: the simulator's energy of each edge from its nominal start pose, and a continuous drive.

* Per-edge (the Table II number): every edge ``i`` is driven alone from its nominal start pose ``poses[i]``
  (settle, run-in, arc: exactly what `SimulatorModel` computes as a cost), all edges in one ``Simulator.drive``
  batch. For a DynSim plan this equals its prediction, so its prediction error is exactly zero.
* Continuous (stricter, reported separately): the whole primitive sequence driven in one go (``Simulator.drive_path``,
  when the simulator offers it); the rover carries its speed and its tracking errors from edge to edge, and
  ``goal_error_m`` says how far from the goal the achieved end pose is.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from joulepath.planning.result import PlanResult, PlanVerification
from joulepath.terrain.bundle import Terrain

__all__ = ["PlanVerification", "make_simulator", "verify_plan"]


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


def verify_plan(result: PlanResult, terrain: Terrain, simulator: Any = None, *, continuous: bool = True
                ) -> PlanVerification:
    """Simulate a found plan's edges (one batch) and, if available, its continuous drive.

    Parameters
    ----------
    result : PlanResult
        A found plan (an empty path gives empty arrays).
    terrain : Terrain
    simulator : Simulator, optional
        Reused when given (build one per terrain and share it between models); else built here.
    continuous : bool
        Also drive the whole path in one go when the simulator provides ``drive_path``.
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
    drive_path = getattr(sim, "drive_path", None)
    if continuous and callable(drive_path):
        out.continuous = _continuous(drive_path, result)
    return out


def _continuous(drive_path: Any, result: PlanResult) -> dict[str, Any]:
    """Summarise ``Simulator.drive_path(poses (k, 3), primitives (k,)) -> DriveResult`` (per edge, one drive)."""
    r = drive_path(result.poses, result.primitives, goal=result.goal)  # -> PathDriveResult (closed loop)
    return {
        "energy_consumed": r.energy_consumed,
        "energy_recovered": r.energy_recovered,
        "real_energy": r.energy,
        "status": r.status,
        "edge_energy": [float(v) for v in r.per_edge],
        "end_pose": [float(v) for v in r.end_pose] if r.complete else None,
        "goal_error_m": r.goal_miss_m if r.complete else None,
    }
