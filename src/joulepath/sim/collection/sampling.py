"""Where a collected sample starts: admissible start poses and the seeded draw of each sample's pose and primitive.

Sample ``i``'s primitive, heading and position depend only on ``(seed, i)`` (its own
``numpy.random.default_rng([seed, i])``), so a shard's samples do not depend on which worker, batch or shard
size drew them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from joulepath.dataset.schema import SETTLED
from joulepath.errors import DatasetError
from joulepath.lattice import Lattice
from joulepath.rover import RoverSpec
from joulepath.sim.simulator import Protocol
from joulepath.terrain.heightmap import HeightMap


@dataclass(frozen=True)
class PoseSampler:
    """Admissible start poses: the run-in, the arc and the full swath stay on finite map cells with a margin.

    The footprint checked for a start pose is the primitive's arc extended backwards by ``run_in`` (the rover
    is placed that far behind the start and accelerates along the same arc), from ``rear`` behind the
    reference point at the run-in start to ``front`` ahead of it at the arc's end, widened by ``half_width``
    on both sides. Every footprint point must lie at least ``margin`` inside the map's cell-centre bounds and
    on a cell whose four bilinear neighbours are finite.

    Attributes
    ----------
    lattice : Lattice
    run_in : float
        Arc length driven before the primitive starts [m].
    rear, front : float
        Reach of the rover behind / ahead of its reference point [m] (wheelbase/2 plus the wheel radius).
    half_width : float
        Lateral half-width of the checked swath [m] (≥ the wheel-trace grid's 0.375 m).
    margin : float
        Extra clearance to the map edge [m].
    step : float
        Spacing of the checked footprint points [m].
    """

    lattice: Lattice
    run_in: float
    rear: float
    front: float
    half_width: float
    margin: float = 0.25
    step: float = 0.0625

    @classmethod
    def for_rover(cls, spec: RoverSpec, lattice: Lattice, run_in: float, margin: float = 0.25) -> PoseSampler:
        """Footprint of ``spec``'s rover: ± (wheelbase/2 + wheel radius) along, ± track across."""
        g = spec.geometry
        reach = 0.5 * g.wheelbase + g.wheel_radius
        return cls(lattice=lattice, run_in=float(run_in), rear=reach, front=reach, half_width=g.track,
                   margin=float(margin))

    def footprint(self, poses: np.ndarray, primitives: np.ndarray, *, outline: bool = False) -> np.ndarray:
        """(n, k, m, 2) float: footprint points [m] of n start poses (n, 3) with primitives (n,) int.

        k points along the (extended) arc, m across it; with ``outline`` only the two lateral edges (m = 2)
        and the two ends (at k points each) are returned: enough to test containment in a rectangle.
        """
        s0 = -self.run_in - self.rear
        s1 = self.lattice.length + self.front
        s = np.linspace(s0, s1, int(np.ceil((s1 - s0) / self.step)) + 1)
        lat = np.linspace(-self.half_width, self.half_width, int(np.ceil(2 * self.half_width / self.step)) + 1)
        if outline:
            s = np.concatenate([s, np.full(lat.size, s0), np.full(lat.size, s1)])
        along = self.lattice.sample(poses, primitives, s)  # (n, k, 3)
        normal = np.stack([-np.sin(along[..., 2]), np.cos(along[..., 2])], axis=-1)  # (n, k, 2)
        if outline:
            k = s.size - 2 * lat.size
            edges = along[:, :k, None, :2] + np.array([-1.0, 1.0])[None, None, :, None] * self.half_width * normal[
                :, :k, None, :]
            ends = along[:, k:, :2] + np.concatenate([lat, lat])[None, :, None] * normal[:, k:, :]
            return np.concatenate([edges.reshape(len(along), -1, 2), ends], axis=1)[:, :, None, :]
        return along[..., None, :2] + lat[None, None, :, None] * normal[..., None, :]

    def admissible(self, hm: HeightMap, poses: np.ndarray, primitives: np.ndarray) -> np.ndarray:
        """(n,) bool: whether each start pose's footprint lies on the map (see class docstring)."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        primitives = np.asarray(primitives).reshape(-1)
        # The footprint is a band between two concentric arcs: it lies in the (convex) shrunk bounds iff its
        # outline does.
        pts = self.footprint(poses, primitives, outline=True).reshape(len(poses), -1, 2)
        xmin, ymin, xmax, ymax = hm.bounds
        m = self.margin
        x, y = pts[..., 0], pts[..., 1]
        ok = ((x >= xmin + m) & (x <= xmax - m) & (y >= ymin + m) & (y <= ymax - m)).all(axis=1)
        finite = np.isfinite(hm.z)
        if ok.any() and not finite.all():
            p = self.footprint(poses[ok], primitives[ok]).reshape(int(ok.sum()), -1, 2)
            ny, nx = hm.z.shape
            fj = (p[..., 0] - hm.origin[0]) / hm.resolution
            fi = (p[..., 1] - hm.origin[1]) / hm.resolution
            j0 = np.clip(np.floor(fj).astype(np.int64), 0, nx - 2)
            i0 = np.clip(np.floor(fi).astype(np.int64), 0, ny - 2)
            cells = finite[i0, j0] & finite[i0 + 1, j0] & finite[i0, j0 + 1] & finite[i0 + 1, j0 + 1]
            ok[ok] = cells.all(axis=1)
        return ok


def sample_starts(
    hm: HeightMap, sampler: PoseSampler, seed: int, sample_ids: np.ndarray, *, batch: int = 16, max_tries: int = 4096
) -> tuple[np.ndarray, np.ndarray]:
    """Start poses and primitives of the samples ``sample_ids``, each a function of ``(seed, id)`` alone.

    Sample ``i`` draws, from ``numpy.random.default_rng([seed, i])``: its primitive (uniform over the
    lattice's ids), its heading (uniform in [-π, π)), then positions uniform over the map's bounds in batches
    of ``batch`` until one is admissible for that primitive and heading (rejection sampling, so positions are
    uniform over the admissible set and primitive and heading are exactly uniform).

    Parameters
    ----------
    hm : HeightMap
    sampler : PoseSampler
    seed : int
    sample_ids : (n,) int
    batch, max_tries : int
        Candidates drawn per round, and the most tried per sample before giving up.

    Returns
    -------
    poses : (n, 3) float64
        (x [m], y [m], yaw [rad]).
    primitives : (n,) int64

    Raises
    ------
    DatasetError
        If some sample finds no admissible position in ``max_tries`` (map too small or mostly no-data).
    """
    poses, primitives, _ = _draw(hm, sampler, seed, sample_ids, False, batch, max_tries)
    return poses, primitives


def sample_pairs(
    hm: HeightMap, sampler: PoseSampler, seed: int, sample_ids: np.ndarray, *, batch: int = 16, max_tries: int = 4096
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start poses, primitives and previous primitives of pair samples ``sample_ids``, each from ``(seed, id)``.

    As `sample_starts`, except that sample ``i`` draws its previous primitive (uniform over the lattice's ids)
    right after its primitive, and a position is admissible only when the previous arc ending at it (with its own
    run-in and the rover's reach) is admissible too.

    Returns
    -------
    poses : (n, 3) float64
        Nominal start pose of the metered (second) edge.
    primitives, prev_primitives : (n,) int64
    """
    return _draw(hm, sampler, seed, sample_ids, True, batch, max_tries)


def _draw(
    hm: HeightMap, sampler: PoseSampler, seed: int, sample_ids: np.ndarray, pairs: bool, batch: int, max_tries: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`sample_starts` (``pairs`` False: previous primitives all `SETTLED`) or `sample_pairs`."""
    ids = np.asarray(sample_ids, dtype=np.int64).reshape(-1)
    n = ids.shape[0]
    rngs = [np.random.default_rng([int(seed), int(i)]) for i in ids]
    primitives = np.array([r.integers(0, sampler.lattice.n) for r in rngs], dtype=np.int64)
    prev = (np.array([r.integers(0, sampler.lattice.n) for r in rngs], dtype=np.int64) if pairs
            else np.full(n, SETTLED, dtype=np.int64))
    yaw = np.array([-np.pi + 2.0 * np.pi * r.random() for r in rngs], dtype=np.float64)
    poses = np.full((n, 3), np.nan)
    poses[:, 2] = yaw
    xmin, ymin, xmax, ymax = hm.bounds
    lo = np.array([xmin, ymin])
    span = np.array([xmax - xmin, ymax - ymin])
    pending = np.arange(n)
    tries = 0
    while pending.size:
        if tries >= max_tries:
            raise DatasetError(
                f"no admissible start pose in {max_tries} tries for {pending.size} sample(s): the terrain is too small "
                f"or has too little data for the rover's swath ({sampler.half_width * 2:.2f} m wide, run-in "
                f"{sampler.run_in:.2f} m, margin {sampler.margin:.2f} m)"
            )
        xy = lo + span * np.stack([rngs[p].random((batch, 2)) for p in pending])  # (m, batch, 2)
        cand = np.concatenate([xy, np.broadcast_to(yaw[pending, None, None], (pending.size, batch, 1))], axis=-1)
        flat = cand.reshape(-1, 3)
        ok = sampler.admissible(hm, flat, np.repeat(primitives[pending], batch))
        if pairs:  # the previous arc, its run-in and the rover's reach behind it stay on the map too
            before = np.repeat(prev[pending], batch)
            back = sampler.lattice.sample(flat, before, np.array([-sampler.lattice.length]))[:, 0, :]
            ok &= sampler.admissible(hm, back, before)
        ok = ok.reshape(-1, batch)
        found = ok.any(axis=1)
        first = ok.argmax(axis=1)
        hit = pending[found]
        poses[hit] = cand[found, first[found]]
        pending = pending[~found]
        tries += batch
    return poses, primitives, prev


def default_run_in(spec: RoverSpec) -> float:
    """Arc length [m] the simulator drives before each primitive starts (its default `Protocol`'s run-in)."""
    return float(Protocol().run_in_distance(spec.control.speed))
