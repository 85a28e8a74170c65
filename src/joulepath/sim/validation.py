"""Physics validation runs (ramps against the analytic model): used by tests and docs/sim.md."""

from __future__ import annotations

import numpy as np

from joulepath.metrics import r2
from joulepath.rover import RoverSpec, default_spec
from joulepath.sim.analytic import plane_heightmap, ramp_energy
from joulepath.sim.simulator import Simulator


def ramp_sweep(pitches_deg: np.ndarray, rolls_deg: np.ndarray, *, timestep: float | None = None,
               spec: RoverSpec | None = None, nthread: int | None = None) -> dict[str, np.ndarray]:
    """Straight drives over planar ramps of every (pitch, roll) pair [deg]; simulated vs analytic net energy.

    One 6 m × 6 m planar map per pair, driven at heading 0 from 0.7 m before its centre.

    Returns
    -------
    dict
        ``pitch``, ``roll`` [deg], ``sim``, ``analytic`` net energies [J], ``status`` (n,) and ``r2`` (float, over
        the ``ok`` samples).
    """
    spec = default_spec() if spec is None else spec
    rows = []
    for roll in np.asarray(rolls_deg, dtype=np.float64):
        for pitch in np.asarray(pitches_deg, dtype=np.float64):
            hm = plane_heightmap(np.deg2rad(pitch), np.deg2rad(roll))
            with Simulator(hm, spec=spec, timestep=timestep, nthread=nthread) as sim:
                res = sim.drive(np.array([[-0.7, 0.0, 0.0]]), np.array([4]))
            ref = ramp_energy(np.deg2rad([pitch]), spec, sim.lattice.length).net[0]
            rows.append((pitch, roll, res.energy_net[0], ref, res.status[0]))
    pitch, roll, e_sim, e_ref, status = (np.array(c) for c in zip(*rows, strict=True))
    ok = status == "ok"
    return {"pitch": pitch, "roll": roll, "sim": e_sim, "analytic": e_ref, "status": status,
            "r2": r2(e_ref[ok], e_sim[ok])}
