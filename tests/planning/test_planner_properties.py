"""Property: any path the planner finds is a chain of primitives from the start to the goal, and its cost is the
sum of its edges' costs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from joulepath.features.edges import EdgeBatch
from joulepath.lattice import Lattice
from joulepath.models.base import EnergyPrediction
from joulepath.planning import NoSafetyCheck, Planner
from joulepath.terrain import Terrain, sample_cloud
from joulepath.terrain.families import generate

SIZE = 10.0
HM = generate("met", size=SIZE, seed=3, rock_density=0.0)
TERRAIN = Terrain(sample_cloud(HM, density=16.0, seed=3), HM, "met-3")
MG = 25.0 * 9.81


@dataclass
class ClimbModel:
    """Steady-state energy on the height map: W = m·g·(Δz + C_rr·L), E_c = W⁺/0.83, E_r = 0.3·W⁻."""

    name: str = "climb"

    def predict(self, edges: EdgeBatch) -> EnergyPrediction:
        end = edges.lattice.end_poses(edges.poses, edges.primitives)
        dz = HM.height(end[:, 0], end[:, 1]) - HM.height(edges.poses[:, 0], edges.poses[:, 1])
        w = MG * (np.nan_to_num(dz) + 0.03 * edges.lattice.length)
        return EnergyPrediction(np.maximum(w, 0.0) / 0.83, 0.3 * np.maximum(-w, 0.0))


CONSTANTS = {"G_up": 0.0, "G_down": 0.0, "beta": 0.8 * 0.03 * MG / 0.83}
"""β·d: 80 % of the rolling-resistance energy per metre (informed, so most searches finish within the budget)."""
# start (x, y), heading offset from the goal direction [rad], distance [m], direction to the goal [rad]
problem = st.tuples(st.floats(2.0, SIZE - 2.0), st.floats(2.0, SIZE - 2.0), st.floats(-1.2, 1.2),
                    st.floats(1.5, 3.5), st.floats(-np.pi, np.pi))


def _planner(mode: str) -> Planner:
    return Planner(ClimbModel(), TERRAIN, heuristic="beta", heuristic_constants=CONSTANTS, mode=mode,
                   weight=1.0, clamp=False,
                   safety=NoSafetyCheck(), max_nodes=2000)


PLANNERS = {m: _planner(m) for m in ("lattice", "hybrid")}


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problem, st.sampled_from(["lattice", "hybrid"]))
@example((4.0, 5.0, 0.2, 3.0, 0.3), "lattice")
@example((4.0, 5.0, 0.2, 3.0, 0.3), "hybrid")
def test_found_path_is_a_chain_whose_cost_is_the_sum_of_its_edges(prob, mode):
    sx, sy, dyaw0, dist, ang = prob
    yaw = float(np.angle(np.exp(1j * (ang + dyaw0))))
    gx, gy = sx + dist * np.cos(ang), sy + dist * np.sin(ang)
    assume(1.0 <= gx <= SIZE - 1.0 and 1.0 <= gy <= SIZE - 1.0)
    planner = PLANNERS[mode]
    res = planner.plan((sx, sy, yaw), (gx, gy))
    if not res.found:
        assert res.reason in ("no_path", "budget_exhausted") and len(res.primitives) == 0
        return
    lat, grid = Lattice(), planner.grid
    poses, prims = res.poses, res.primitives
    assert len(poses) == len(prims) + 1 and len(prims) >= 1
    np.testing.assert_allclose(poses[0], (sx, sy, yaw), atol=1e-12)
    assert np.hypot(poses[-1, 0] - gx, poses[-1, 1] - gy) <= planner.tolerance + 1e-9
    ends = lat.end_poses(poses[:-1], prims)
    dyaw = np.angle(np.exp(1j * (ends[:, 2] - poses[1:, 2])))
    if mode == "hybrid":  # continuous poses: an exact chain of arcs
        np.testing.assert_allclose(ends[:, :2], poses[1:, :2], atol=1e-9)
        assert np.abs(dyaw).max() < 1e-9
    else:  # lattice: each arc ends in the cell and heading bin of the next (snapped) pose
        assert np.abs(ends[:, :2] - poses[1:, :2]).max() <= grid.cell / 2 + 1e-9
        assert np.abs(dyaw).max() <= np.pi / grid.heading_bins + 1e-9
    # the edge costs are the model's energies of these edges, and the path's cost is their sum
    again = ClimbModel().predict(EdgeBatch(poses[:-1], prims, TERRAIN))
    np.testing.assert_allclose(res.energy_consumed, again.energy_consumed, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(res.energy_recovered, again.energy_recovered, rtol=1e-9, atol=1e-9)
    assert res.predicted_energy == np.sum(res.energy_consumed - res.energy_recovered)
    if mode == "lattice":
        assert res.search_cost == np.float64(res.predicted_energy) or np.isclose(
            res.search_cost, res.predicted_energy, rtol=1e-12, atol=1e-9)
