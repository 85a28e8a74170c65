"""Consecutive primitive pairs: what an edge costs when the rover comes from another curvature.

`drive_pairs` drives, for each sample, the previous primitive and then the metered one in **one closed-loop
drive** (`Simulator.drive_path` on the two-edge chain: no settling between them, the steering swings from the old
to the new articulation as the path tracker asks, the steering motor metered with the wheels). Each edge of the
pair is also driven alone from a settled start (`Simulator.drive`, the paper's per-edge protocol), so a
transition term can be fitted as the difference (docs/sim.md, "Transitions").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from joulepath.sim import faults
from joulepath.sim.simulator import Simulator


@dataclass
class PairDriveResult:
    """Outcome of n pair drives (`drive_pairs`).

    Attributes
    ----------
    energy_consumed, energy_recovered : (n,) float64
        E_c, E_r [J] (≥ 0) of the four wheel motors over the metered (second) edge of the pair drive.
    steering_energy : (n,) float64
        Net energy [J] of the steering motor over the metered edge.
    prev_energy : (n,) float64
        Net energy [J] of the previous edge in the same drive, wheels and steering (NaN if it was not completed).
    status : (n,) object
        ``"ok"`` or the pair drive's first fault (`joulepath.sim.faults`).
    end_poses : (n, 3) float64
        Pivot pose at the metered edge's end line (the drive's end pose for a faulted drive).
    settled_energy, prev_settled_energy : (n,) float64
        Net wheel energy [J] of the metered and of the previous edge each driven alone from a settled start
        (`Simulator.drive`), NaN where that drive faulted.
    """

    energy_consumed: np.ndarray
    energy_recovered: np.ndarray
    steering_energy: np.ndarray
    prev_energy: np.ndarray
    status: np.ndarray
    end_poses: np.ndarray
    settled_energy: np.ndarray
    prev_settled_energy: np.ndarray

    @property
    def transition_energy(self) -> np.ndarray:
        """(n,) [J]: pair drive (both edges, wheels and steering) minus the two settled per-edge drives."""
        pair = self.prev_energy + self.energy_consumed - self.energy_recovered + self.steering_energy
        return pair - self.settled_energy - self.prev_settled_energy


def previous_starts(sim: Simulator, poses: np.ndarray, prev_primitives: np.ndarray) -> np.ndarray:
    """(n, 3) start poses of primitives ``prev_primitives`` (n,) that end exactly at ``poses`` (n, 3).

    The previous arc is the same circle (line) traced backwards: the pose at arc length −length on it.
    """
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    back = sim.lattice.sample(poses, np.asarray(prev_primitives), np.array([-sim.lattice.length]))[:, 0, :]
    back[:, 2] = np.pi - np.mod(np.pi - back[:, 2], 2.0 * np.pi)
    return back


def drive_pairs(sim: Simulator, poses: np.ndarray, prev_primitives: np.ndarray,
                primitives: np.ndarray) -> PairDriveResult:
    """Drive ``prev_primitives`` (n,) into ``primitives`` (n,), the latter starting at ``poses`` (n, 3).

    Each pair is one `Simulator.drive_path` of the chain (previous start, ``poses``): placement, settle and run-in
    before the previous edge as in `Simulator.drive`, then both edges closed loop; the metered edge's energy is
    the drive's second edge. The settled baselines are one batched `Simulator.drive` of the 2n single edges.
    """
    poses, prims = sim._check(poses, primitives)
    _, prev = sim._check(poses, prev_primitives)
    n = poses.shape[0]
    starts = previous_starts(sim, poses, prev)
    out = {k: np.full(n, np.nan) for k in ("ec", "er", "steer", "prev")}
    status = np.empty(n, dtype=object)
    end = np.full((n, 3), np.nan)
    for i in range(n):
        drv = sim.drive_path(np.stack([starts[i], poses[i]]), np.array([prev[i], prims[i]]))
        status[i] = drv.status
        out["ec"][i], out["er"][i] = drv.wheel_consumed[1], drv.wheel_recovered[1]
        out["steer"][i] = drv.steering_consumed[1] - drv.steering_recovered[1]
        if drv.edges_completed >= 1:
            out["prev"][i] = drv.per_edge[0]
        end[i] = drv.edge_end_poses[1] if drv.complete else drv.end_pose
    alone = sim.drive(np.concatenate([poses, starts]), np.concatenate([prims, prev]))
    settled = np.where(alone.status == faults.OK, alone.energy_net, np.nan)
    return PairDriveResult(
        energy_consumed=out["ec"], energy_recovered=out["er"], steering_energy=out["steer"],
        prev_energy=out["prev"], status=status, end_poses=end,
        settled_energy=settled[:n], prev_settled_energy=settled[n:],
    )
