"""`SimulatorModel`: the MuJoCo ground truth behind the `EnergyModel` interface (the paper's DynSim)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from joulepath.models.base import EnergyPrediction

if TYPE_CHECKING:
    from joulepath.features.edges import EdgeBatch
    from joulepath.rover import RoverSpec
    from joulepath.terrain import HeightMap, Terrain


class SimulatorModel:
    """Predicts (E_c, E_r) by simulating each edge: one ``Simulator.drive`` call per ``predict`` batch.

    Parameters
    ----------
    terrain : HeightMap or Terrain, optional
        Ground to simulate on; by default each batch's own ``edges.terrain.heightmap``.
    spec : RoverSpec, optional
        Rover (default: each batch's ``edges.spec``).
    timestep : float, optional
        Physics step [s] (default the spec's, 1 ms).
    nthread : int, optional
        Rollout threads (default: the simulator's).

    A `Simulator` is built once per height map and cached. Edges whose rollout faulted (tip-over, stall, …)
    report the energy metered until the fault; their statuses are kept in ``last_status_``.
    """

    name = "sim"

    def __init__(self, terrain: HeightMap | Terrain | None = None, spec: RoverSpec | None = None,
                 timestep: float | None = None, nthread: int | None = None) -> None:
        self.terrain = terrain
        self.spec = spec
        self.timestep = timestep
        self.nthread = nthread
        self._sims: dict[int, tuple[Any, Any]] = {}
        self._variants: dict[tuple[str, float], SimulatorModel] = {}

    def with_timestep(self, timestep: float) -> SimulatorModel:
        """This model at physics step ``timestep`` [s] (cached simulators are kept per timestep)."""
        key = ("timestep", float(timestep))
        if key not in self._variants:
            self._variants[key] = SimulatorModel(self.terrain, self.spec, float(timestep), self.nthread)
        return self._variants[key]

    def _heightmap(self, edges: EdgeBatch) -> HeightMap:
        t = self.terrain if self.terrain is not None else edges.terrain
        return getattr(t, "heightmap", t)  # type: ignore[return-value]

    def simulator(self, heightmap: HeightMap, edges: EdgeBatch | None = None) -> Any:
        """The cached Simulator of ``heightmap``."""
        from joulepath.sim import Simulator

        key = id(heightmap)
        if key not in self._sims:
            spec = self.spec or (edges.spec if edges is not None else None)
            lattice = edges.lattice if edges is not None else None
            # Keep a reference to the map so its id is not reused while the simulator lives.
            self._sims[key] = (heightmap, Simulator(heightmap, spec=spec, lattice=lattice, timestep=self.timestep,
                                                    nthread=self.nthread))
        return self._sims[key][1]

    def predict(self, edges: EdgeBatch) -> EnergyPrediction:
        if len(edges) == 0:
            return EnergyPrediction(np.zeros(0), np.zeros(0))
        sim = self.simulator(self._heightmap(edges), edges)
        res = sim.drive(edges.poses, edges.primitives)
        self.last_status_ = np.asarray(res.status)
        ec = np.nan_to_num(np.asarray(res.energy_consumed, dtype=np.float64), nan=0.0)
        er = np.nan_to_num(np.asarray(res.energy_recovered, dtype=np.float64), nan=0.0)
        return EnergyPrediction(np.maximum(ec, 0.0), np.maximum(er, 0.0))

    def close(self) -> None:
        """Release the cached simulators."""
        for _, sim in self._sims.values():
            if hasattr(sim, "close"):
                sim.close()
        self._sims.clear()
        for v in self._variants.values():
            v.close()
        self._variants.clear()
