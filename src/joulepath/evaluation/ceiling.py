"""The ground truth's repeatability, and the R² a perfect model could reach on a terrain (issue 12).

A model sees an edge as its nominal start pose and the terrain under it; the simulator's energy also depends on
details no model is given: where exactly, to a few millimetres, the rover starts, and its heading to a fraction of
a degree. Driving the same edge from slightly perturbed starts measures that part: the variance of an edge's energy
across perturbations (within-edge) is noise to every model, so a perfect model — one that predicts each edge's
expected energy — reaches at best

    R²_ceiling = 1 − σ²_within / σ²_total,

σ²_within = Σ_i Σ_j (y_ij − ȳ_i)² / (m (k − 1)) (unbiased, pooled over m edges of k drives each) and σ²_total the
variance of all m·k drives (ddof 1). It is the R² (scikit-learn's, as in `joulepath.metrics`) such a model would
score on the perturbed drives, in expectation. Reported for E_c, E_r and net = E_c − E_r (Table I's
consumption, recovery and total).

Edges are drawn as collection draws them (`joulepath.sim.collection.sample_starts`: uniform primitive, heading and
admissible position) and kept only where they pass the geometric safety check (the planner and `evaluate` never
ask a model elsewhere); an edge enters the statistics when all its k perturbed drives are fault-free.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from joulepath.errors import JoulepathError
from joulepath.lattice import Lattice
from joulepath.metrics import TARGETS
from joulepath.rover import RoverSpec, default_spec
from joulepath.terrain.heightmap import HeightMap


@dataclass(frozen=True)
class Perturbation:
    """How a start pose is perturbed: independent Gaussian offsets.

    Attributes
    ----------
    position_sigma : float
        Standard deviation [m] of the x and y offsets (each axis): 3 mm, below a 6.25 cm cell and below what a
        rover's localisation knows.
    yaw_sigma : float
        Standard deviation [rad] of the heading offset: 0.5°.
    """

    position_sigma: float = 0.003
    yaw_sigma: float = float(np.radians(0.5))

    def __post_init__(self) -> None:
        for name in ("position_sigma", "yaw_sigma"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise JoulepathError(f"perturbation {name} must be finite and ≥ 0, got {v!r}")


def perturbed_starts(poses: np.ndarray, k: int, perturbation: Perturbation, seed: int) -> np.ndarray:
    """(n, k, 3) float: k perturbed copies of each nominal start pose ``poses`` (n, 3) (x [m], y [m], yaw [rad]).

    Edge i's offsets come from ``numpy.random.default_rng([seed, i])``, so they do not depend on the other edges.
    """
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    if k < 2:
        raise JoulepathError(f"at least 2 perturbations per edge are needed for a spread, got {k}")
    sig = np.array([perturbation.position_sigma, perturbation.position_sigma, perturbation.yaw_sigma])
    offsets = np.stack([np.random.default_rng([int(seed), i]).standard_normal((k, 3)) for i in range(len(poses))]
                       ) if len(poses) else np.zeros((0, k, 3))
    out = poses[:, None, :] + offsets * sig
    out[..., 2] = (out[..., 2] + np.pi) % (2.0 * np.pi) - np.pi
    return out


def ceiling_r2(values: np.ndarray) -> float:
    """R² a perfect model reaches on m edges × k repeated drives ``values`` (m, k) [J]: 1 − σ²_within / σ²_total.

    NaN with fewer than 2 edges or 2 drives per edge; 1.0 when all values are equal (nothing to explain, nothing
    unexplained).
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 2:
        raise ValueError(f"values must be (edges, drives), got shape {v.shape}")
    m, k = v.shape
    if m < 2 or k < 2:
        return float("nan")
    within = np.sum((v - v.mean(axis=1, keepdims=True)) ** 2) / (m * (k - 1))
    total = np.var(v, ddof=1)
    if total == 0:
        return 1.0
    return float(1.0 - within / total)


def repeatability(values: np.ndarray) -> dict[str, float]:
    """Figures of one target over m edges × k drives ``values`` (m, k) [J].

    Returns ``r2_ceiling``, ``sd_within`` [J] (pooled within-edge standard deviation), ``sd_total`` [J],
    ``mean`` [J], ``mean_abs`` [J] (mean |value|), ``mae_floor`` [J] (the expected |y − E[y]| of a perfect model:
    the mean absolute deviation from each edge's mean, rescaled by √(k/(k−1)) for the estimated means) and
    ``sd_within_p95`` [J] (95th percentile of the per-edge standard deviations).
    """
    v = np.asarray(values, dtype=np.float64)
    m, k = v.shape
    dev = v - v.mean(axis=1, keepdims=True)
    per_edge_sd = np.std(v, axis=1, ddof=1) if k > 1 else np.zeros(m)
    return {
        "r2_ceiling": ceiling_r2(v),
        "sd_within": float(np.sqrt(np.sum(dev**2) / (m * (k - 1)))) if m and k > 1 else float("nan"),
        "sd_total": float(np.std(v, ddof=1)) if v.size > 1 else float("nan"),
        "mean": float(v.mean()) if v.size else float("nan"),
        "mean_abs": float(np.abs(v).mean()) if v.size else float("nan"),
        "mae_floor": float(np.abs(dev).mean() * np.sqrt(k / (k - 1))) if m and k > 1 else float("nan"),
        "sd_within_p95": float(np.percentile(per_edge_sd, 95)) if m else float("nan"),
    }


@dataclass
class CeilingResult:
    """The repeated drives of one terrain and their figures.

    Attributes
    ----------
    name : str
    energy_consumed, energy_recovered : (m, k) float64
        E_c, E_r [J] of the m edges whose k drives are all fault-free.
    nominal : (m, 3) float64
        Their nominal start poses; ``primitives`` (m,) int their primitive ids.
    n_candidates, n_traversable, n_edges_driven : int
        Edges drawn, passing the safety check, and driven (≤ the requested count).
    status_counts : dict[str, int]
        Drives per status over all driven edges.
    drive_seconds : float
        Wall time of the drives [s].
    """

    name: str
    energy_consumed: np.ndarray
    energy_recovered: np.ndarray
    nominal: np.ndarray
    primitives: np.ndarray
    n_candidates: int
    n_traversable: int
    n_edges_driven: int
    status_counts: dict[str, int] = field(default_factory=dict)
    drive_seconds: float = 0.0
    perturbation: Perturbation = field(default_factory=Perturbation)

    def figures(self) -> dict[str, dict[str, float]]:
        """Target (consumption, recovery, total) → `repeatability` figures."""
        vals = {"consumption": self.energy_consumed, "recovery": self.energy_recovered,
                "total": self.energy_consumed - self.energy_recovered}
        return {t: repeatability(vals[t]) for t in TARGETS}

    def to_json(self) -> dict:
        m, k = self.energy_consumed.shape
        return {
            "name": self.name, "edges": m, "perturbations": k, "drives": m * k,
            "edges_requested_driven": self.n_edges_driven, "candidates": self.n_candidates,
            "traversable": self.n_traversable, "status_counts": self.status_counts,
            "drive_seconds": self.drive_seconds, "perturbation": asdict(self.perturbation),
            "targets": self.figures(),
        }


def measure_ceiling(
    hm: HeightMap,
    name: str,
    n_edges: int = 100,
    n_perturbations: int = 5,
    *,
    seed: int = 0,
    perturbation: Perturbation | None = None,
    spec: RoverSpec | None = None,
    lattice: Lattice | None = None,
    density: float = 256.0,
    timestep: float | None = None,
    simulator=None,
) -> CeilingResult:
    """Drive ``n_edges`` traversable edges of ``hm`` from ``n_perturbations`` perturbed starts each.

    Parameters
    ----------
    hm : HeightMap
        The physics map (also sampled into a cloud at ``density`` pts/m² for the safety check).
    name : str
        Label of the terrain in the result.
    n_edges, n_perturbations : int
    seed : int
        Seeds the edges (`sample_starts`), the cloud and the perturbations.
    perturbation : Perturbation, optional
    spec, lattice : optional
    timestep : float, optional
        Physics step [s] (default: the spec's).
    simulator : Simulator, optional
        One built for ``hm`` (reused; else one is built and closed here).

    Returns
    -------
    CeilingResult
    """
    import time

    from joulepath.features import edge_features
    from joulepath.sim import Simulator
    from joulepath.sim.collection import PoseSampler, default_run_in, sample_starts
    from joulepath.terrain import sample_cloud

    if n_edges < 2:
        raise JoulepathError(f"at least 2 edges are needed, got {n_edges}")
    perturbation = perturbation or Perturbation()
    spec = spec or default_spec()
    lattice = lattice or Lattice()
    # A perturbed start may move 4 σ: keep that much more clearance to the map edge than collection does.
    margin = 0.25 + 4.0 * perturbation.position_sigma + lattice.length * 4.0 * perturbation.yaw_sigma
    sampler = PoseSampler.for_rover(spec, lattice, default_run_in(spec), margin=margin)
    cloud = sample_cloud(hm, density=density, seed=seed)
    chosen_p, chosen_k, drawn, ok_count, n_trav = [], [], 0, 0, 0
    while ok_count < n_edges and drawn < 50 * n_edges:
        ids = np.arange(drawn, drawn + 2 * n_edges)
        poses, prims = sample_starts(hm, sampler, seed, ids)
        feats = edge_features(cloud, poses, prims, lattice, spec)
        n_trav += int(np.count_nonzero(feats.traversable))
        keep = np.flatnonzero(feats.traversable)[: n_edges - ok_count]
        chosen_p.append(poses[keep])
        chosen_k.append(prims[keep])
        ok_count += keep.size
        drawn += ids.size
    nominal = np.concatenate(chosen_p)
    prims = np.concatenate(chosen_k)
    m = nominal.shape[0]
    if m < 2:
        raise JoulepathError(f"{name}: fewer than 2 traversable edges in {drawn} drawn")
    k = int(n_perturbations)
    starts = perturbed_starts(nominal, k, perturbation, seed)
    own = simulator is None
    sim = Simulator(hm, spec, lattice, timestep=timestep) if own else simulator
    try:
        t0 = time.perf_counter()
        res = sim.drive(starts.reshape(-1, 3), np.repeat(prims, k))
        dt = time.perf_counter() - t0
    finally:
        if own:
            sim.close()
    status = np.asarray(res.status, dtype=object).reshape(m, k)
    good = (status == "ok").all(axis=1)
    names, counts = np.unique(status.astype(str), return_counts=True)
    ec = np.asarray(res.energy_consumed, dtype=np.float64).reshape(m, k)[good]
    er = np.asarray(res.energy_recovered, dtype=np.float64).reshape(m, k)[good]
    return CeilingResult(name=name, energy_consumed=ec, energy_recovered=er, nominal=nominal[good],
                         primitives=prims[good], n_candidates=drawn, n_traversable=n_trav, n_edges_driven=m,
                         status_counts={str(a): int(b) for a, b in zip(names, counts, strict=True)},
                         drive_seconds=dt, perturbation=perturbation)
