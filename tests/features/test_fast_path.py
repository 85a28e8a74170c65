"""The sped-up feature code (issue 9) against the frozen reference (`reference_raster.py`), on held-out terrains.

The terrains here are built differently from the procedural families and from the other feature tests: uniform
random (Poisson) clouds, a sparse cloud with whole swath columns empty, a georeferenced cloud kilometres from the
origin, steps, rocks and a hole in the data. What is asserted:

* the exact path (datasets, training) is bit-identical to the reference;
* the raster path (planning) equals the reference raster path to ≤ 1e-9 m on every grid cell (the fast hole fill's
  stated bound; measured ≤ 3e-11 m), ≤ 1e-12 rad / 1e-12 m on the plane, with identical flags, counts and coverage;
* the hole fill: the exact variant bit-identical to ``numpy.interp`` per line, the fast one within 1e-9 m.
"""

from __future__ import annotations

import numpy as np
import pytest
from reference_raster import _fill_linear as reference_fill
from reference_raster import reference_assemble, reference_raster_features

import joulepath.features.grid as grid_module
from joulepath.features.grid import EdgeFeatures, _fill_lines, _fill_lines_fast, edge_features
from joulepath.features.raster import raster_features
from joulepath.lattice import Lattice
from joulepath.rover import default_spec
from joulepath.terrain import PointCloud

LAT = Lattice()
SPEC = default_spec()
FIELDS = ("pitch", "roll", "residual", "reference_z", "max_belly", "max_step")


def _poisson(rng: np.random.Generator, lo: float, hi: float, density: float) -> np.ndarray:
    n = rng.poisson(density * (hi - lo) ** 2)
    return rng.uniform(lo, hi, (n, 2))


def held_out_cloud(kind: str, seed: int) -> tuple[PointCloud, float, float]:
    """A terrain unlike the procedural families: (cloud, lo, hi) with lo, hi the xy range [m] of the poses."""
    rng = np.random.default_rng(100 + seed)
    if kind == "bumps":  # Gaussian bumps and pits on a tilted plane, Poisson-sampled at 256 pts/m²
        xy = _poisson(rng, -5, 5, 256.0)
        c = rng.uniform(-5, 5, (25, 2))
        a = rng.uniform(-0.15, 0.15, 25)
        r = rng.uniform(0.4, 1.2, 25)
        z = 0.08 * xy[:, 0] - 0.05 * xy[:, 1]
        z += (a * np.exp(-((xy[:, None, :] - c) ** 2).sum(-1) / r**2)).sum(1)
        return PointCloud(np.c_[xy, z + rng.normal(0, 0.004, len(xy))]), -2.5, 2.5
    if kind == "steps":  # terraces 0.15 m high, sharp rocks, a 1.2 m hole without points
        xy = _poisson(rng, -5, 5, 300.0)
        xy = xy[np.hypot(xy[:, 0] - 1.0, xy[:, 1] + 0.5) > 0.6]
        z = 0.15 * np.floor(xy[:, 0] / 0.9) + 0.02 * np.sin(3 * xy[:, 1])
        rocks = rng.uniform(-4, 4, (60, 2))
        near = np.hypot(*(xy[:, None, :] - rocks).transpose(2, 0, 1)).min(axis=1) < 0.05
        z[near] += 0.18
        return PointCloud(np.c_[xy, z]), -2.5, 2.5
    if kind == "sparse":  # 40 pts/m²: most raster cells empty, whole swath columns without a point
        xy = _poisson(rng, -5, 5, 40.0)
        z = 0.3 * np.sin(0.7 * xy[:, 0]) * np.cos(0.5 * xy[:, 1])
        return PointCloud(np.c_[xy, z]), -2.5, 2.5
    if kind == "georeferenced":  # UTM-like coordinates, 1.2 km above the datum
        xy = _poisson(rng, 0, 10, 256.0)
        z = 1200.0 + 0.2 * np.sin(1.3 * xy[:, 0] + 0.4) + 0.1 * np.cos(2.1 * xy[:, 1])
        off = np.array([512_345.0, 4_123_456.0])
        return PointCloud(np.c_[xy + off, z]), off[0] + 2.5, off[0] + 7.5
    raise ValueError(kind)


def edges_for(lo: float, hi: float, seed: int, n: int = 400, y_shift: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """n random edges and, as the planner's lattice mode makes them, 9 primitives from snapped poses."""
    rng = np.random.default_rng(seed)
    poses = np.c_[rng.uniform(lo, hi, n), rng.uniform(lo, hi, n) + y_shift, rng.uniform(-np.pi, np.pi, n)]
    prims = rng.integers(0, LAT.n, n)
    snapped = np.round(poses[:40] / [0.125, 0.125, 2 * np.pi / 32]) * [0.125, 0.125, 2 * np.pi / 32]
    return np.r_[poses, np.repeat(snapped, LAT.n, axis=0)], np.r_[prims, np.tile(np.arange(LAT.n), 40)]


KINDS = ("bumps", "steps", "sparse", "georeferenced")


def _case(kind: str):
    cloud, lo, hi = held_out_cloud(kind, KINDS.index(kind))
    shift = 4_123_456.0 - 512_345.0 if kind == "georeferenced" else 0.0
    return cloud, *edges_for(lo, hi, KINDS.index(kind), y_shift=shift)


@pytest.mark.parametrize("kind", KINDS)
def test_exact_path_is_bit_identical_to_the_reference(kind, monkeypatch):
    cloud, poses, prims = _case(kind)
    new = edge_features(cloud, poses, prims, LAT, SPEC)
    monkeypatch.setattr(grid_module, "assemble_features", reference_assemble)
    ref = edge_features(cloud, poses, prims, LAT, SPEC)
    assert np.array_equal(new.grids, ref.grids)
    for name in (*FIELDS, "flags", "n_points", "coverage"):
        assert np.array_equal(getattr(new, name), getattr(ref, name), equal_nan=True), name


@pytest.mark.parametrize("per_call", [9, None])
@pytest.mark.parametrize("kind", KINDS)
def test_raster_path_matches_the_reference_raster_path(kind, per_call):
    """All edges in one call (vectorised planes) and 9 per call (the planner's node: planes in Python floats)."""
    cloud, poses, prims = _case(kind)
    if per_call is None:
        new = raster_features(cloud, poses, prims, LAT, SPEC)
    else:
        parts = [raster_features(cloud, poses[i : i + per_call], prims[i : i + per_call], LAT, SPEC)
                 for i in range(0, len(prims), per_call)]
        new = EdgeFeatures.concatenate(parts)
    ref = reference_raster_features(cloud, poses, prims, LAT, SPEC)
    assert np.abs(new.grids.astype(np.float64) - ref.grids).max() <= 1e-9  # the fast fill's bound [m]
    for name in FIELDS:  # the plane, belly and steps: same arithmetic up to rounding [rad, m]
        a, b = getattr(new, name), getattr(ref, name)
        assert np.array_equal(np.isfinite(a), np.isfinite(b)), name
        assert np.abs(a - b)[np.isfinite(a)].max() <= 1e-12 * max(1.0, np.abs(b[np.isfinite(b)]).max()), name
    for name in ("flags", "n_points", "coverage"):
        assert np.array_equal(getattr(new, name), getattr(ref, name)), name
    if kind == "sparse":  # the whole-column fill across columns is exercised
        assert (new.coverage < 0.5).mean() > 0.5
    if kind == "steps":  # and the flags do fire
        assert (new.flags & grid_module.FLAG_STEP).any() and (new.flags & grid_module.FLAG_BELLY).any()


def test_raster_path_on_held_out_smooth_ground_stays_within_the_documented_distance_to_the_exact_path():
    cloud, poses, prims = _case("bumps")
    ex = edge_features(cloud, poses, prims, LAT, SPEC)
    ra = raster_features(cloud, poses, prims, LAT, SPEC)
    d = ra.grids.astype(np.float64) - ex.grids
    # docs/features.md: grid RMS < 5 mm on smooth ground at training density, every cell within 6 cm on a jittered
    # grid; on this Poisson cloud (0–4 points per cell) one point moving cell moves a cell by up to 8 cm (measured:
    # RMS 4.2 mm, max 6.1 cm, pitch ≤ 0.22°, no verdict flipped of 760).
    assert np.sqrt(np.mean(d**2)) < 0.005 and np.abs(d).max() < 0.08
    assert np.degrees(np.abs(ra.pitch - ex.pitch)).max() < 1.0
    assert np.mean(ra.traversable != ex.traversable) <= 0.01


def _masks(rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    for p_known in (0.05, 0.3, 0.63, 0.95, 1.0):
        v = rng.normal(0, 0.5, (9, 8, 32)).astype(np.float32)
        k = rng.random((9, 8, 32)) < p_known
        k[0, 0] = False  # an empty line
        k[1, 1] = False
        k[1, 1, 7] = True  # a single known entry
        k[2, 2, :] = True  # a full line
        out.append((v, k))
        k = k.copy()  # and without empty lines, the fast fill's own case
        k[..., 0] |= ~k.any(axis=-1)
        out.append((v, k))
    v, k = out[-1]
    out.append((v, np.ones_like(k)))  # no hole at all
    out.append((v, np.zeros_like(k)))  # nothing known
    return out


def test_hole_fill_exact_is_bit_identical_and_fast_is_within_its_bound():
    fast_cases = 0
    for v, k in _masks(np.random.default_rng(7)):
        ref = reference_fill(v, k)
        exact, empty = _fill_lines(v, k)
        assert np.array_equal(exact, ref, equal_nan=True)
        assert empty == bool(np.isnan(ref).any())
        fast, empty_fast = _fill_lines_fast(v, k)
        fast_cases += not empty
        assert empty_fast == empty and np.array_equal(np.isnan(fast), np.isnan(ref))
        known = ~np.isnan(ref)
        assert np.abs(fast[known].astype(np.float64) - ref[known]).max(initial=0.0) <= 1e-9
        assert np.array_equal(fast[k], v[k])  # known entries untouched
    assert fast_cases >= 5


@pytest.mark.parametrize("sub", [1, 2])
def test_node_cell_tables_give_exactly_the_general_sample_cells(sub, monkeypatch):
    """Lattice-mode nodes (0.125 m cells, 32 headings) read their samples' raster cells from a cached table: the
    cells equal the general complex-product path's on every node, and a table is refused where a sample lies on a
    cell boundary (a grid-aligned cloud: the raster's corner and the lattice share binary fractions)."""
    import joulepath.features.raster as raster_module
    from joulepath.features.raster import _node_cells, _sample_cells, _template, cloud_raster

    monkeypatch.setattr(raster_module, "_OFFSETS", {})  # fresh tables: other tests' planners may have used the cap
    monkeypatch.setattr(raster_module, "_TABLES_BUILT", [0])

    aligned = np.stack(np.meshgrid(np.arange(0, 8, 1 / 32), np.arange(0, 8, 1 / 32)), -1).reshape(-1, 2)
    clouds = [held_out_cloud("bumps", 0)[0], PointCloud(np.c_[aligned, 0.1 * np.sin(aligned[:, 0])])]
    tmpl = _template(LAT, -SPEC.geometry.wheelbase / 2.0, sub)
    rng = np.random.default_rng(3)
    used = refused = 0
    for cloud, (lo, hi) in zip(clouds, [(-2.0, 2.0), (2.5, 5.5)], strict=True):
        raster = cloud_raster(cloud, sub)
        for _ in range(2):  # the second sighting of a key builds its table
            for _ in range(150):
                cell = rng.integers(round(lo / 0.125), round(hi / 0.125), 2)
                pose = np.r_[cell * 0.125, (rng.integers(0, 32) * 2 * np.pi / 32 + np.pi) % (2 * np.pi) - np.pi]
                prims = np.arange(LAT.n)
                xy = np.repeat(pose[None, :2] - raster.lo, LAT.n, axis=0)
                heading = np.exp(1j * np.full(LAT.n, pose[2]))
                table = _node_cells(raster, tmpl, xy[0].tolist(), float(pose[2]), heading[:1], prims)
                if table is not None:
                    used += 1
                    assert np.array_equal(table, _sample_cells(raster, tmpl, xy, heading, prims))
        tables = [v for k, v in raster_module._OFFSETS.items() if k[0] == raster.shape[0]]
        refused += sum(1 for v in tables if isinstance(v, int) and v < 0)
    assert used > 100 and refused > 0
