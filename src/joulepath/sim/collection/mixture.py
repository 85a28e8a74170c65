"""The generalist's training mixture: many seeded terrains of many families, collected terrain by terrain.

A mixture is a list of `Component` s (a terrain family, its share of the trajectories, the terrain seeds it draws
from and the ranges its parameters are drawn from). `plan_mixture(mixture, samples)` turns it into terrains: each
component gets ``round(weight · samples)`` trajectories, filled terrain by terrain (``per_terrain`` each, the last
one the remainder), terrain j of a component using terrain seed ``seed_start + j`` and parameters drawn uniformly
from the component's ranges by ``default_rng([MIXTURE_STREAM, component index, terrain seed])``. A terrain's
parameters and its first trajectories therefore do not depend on ``samples``: a larger mixture grows the same
terrains and adds new ones.

`collect_mixture(mixture, out, samples)` collects each planned terrain with the ordinary collector
(`joulepath.sim.collection.collect`) into its own dataset directory ``out/<terrain>/`` (manifest, shards, terrain
copy), so every directory is a plain dataset for ``joulepath train --data``. It is resumable at two levels: a
terrain whose dataset is complete with the planned size is skipped, an interrupted one is resumed shard by shard
(`collect(..., resume=True)`). ``out/mixture.json`` records the mixture, the plan and what is done.

Terrains regenerate from their seeds byte for byte (`joulepath.terrain.families.generate` + the ``.npz`` writer's
fixed zip timestamps), so the terrain copies need not be kept: ``out/.gitignore`` ignores every ``.npz`` (terrain
copies and feature caches), the shards and manifests (~25 kB per 256 trajectories) are what to commit, and
`restore_terrains(out)` rewrites the copies a fresh checkout lacks, checking each against its manifest's SHA-256.

`GENERALIST` is issue 12's mixture at the paper's scale (`GENERALIST_SAMPLES` = 107,520 ≈ the paper's 107,606).
Terrain seeds below `TEST_SEED_START` are for training; evaluation terrains use seeds from it on. The family
`joulepath.terrain.heldout.LEFT_OUT_FAMILY` (``quarry``) is in no component.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.dataset import MANIFEST, file_sha256, read_manifest
from joulepath.errors import DatasetError
from joulepath.fileio import DirectoryLock, write_json, write_text
from joulepath.sim.collection.collector import collect
from joulepath.terrain import io as terrain_io
from joulepath.terrain.families import generate
from joulepath.terrain.heldout import LEFT_OUT_FAMILY

_DEG = math.pi / 180.0
MIXTURE_STREAM = 0x4D4958
"""First word of the seed sequence of every terrain's parameter draw."""
TEST_SEED_START = 9000
"""Terrain seeds from here on are reserved for evaluation (Table I test sets, the ceiling benchmark)."""
MIXTURE_FILE = "mixture.json"
TERRAIN_CACHE = ".terrains"


@dataclass(frozen=True)
class Component:
    """One family's part of a mixture.

    Attributes
    ----------
    name : str
        Prefix of its terrains' names (``<name>-<seed:04d>``).
    family : str
        A `joulepath.terrain.families` family.
    weight : float
        Share of the mixture's trajectories (weights are normalised).
    seed_start : int
        Terrain seed of its first terrain; terrain j uses ``seed_start + j`` (must stay below `TEST_SEED_START`).
    ranges : dict[str, (float, float)]
        Scalar parameters drawn uniformly in [lo, hi] per terrain (SI units, radians).
    fixed : dict[str, Any]
        Parameters set the same for every terrain.
    size : float
        Side of each terrain [m].
    resolution : float
        Cell of each terrain [m] (the physics map; the features rasterise at 6.25 cm whatever it is).
    """

    name: str
    family: str
    weight: float
    seed_start: int = 0
    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    fixed: dict[str, Any] = field(default_factory=dict)
    size: float = 20.0
    resolution: float = 0.0625


@dataclass(frozen=True)
class Mixture:
    """A named list of components; ``per_terrain`` trajectories at most per terrain (one 256-sample shard)."""

    name: str
    components: tuple[Component, ...]
    per_terrain: int = 256

    def __post_init__(self) -> None:
        names = [c.name for c in self.components]
        if len(set(names)) != len(names):
            raise DatasetError(f"mixture {self.name!r}: component names repeat")
        if not self.components or any(not (c.weight > 0 and math.isfinite(c.weight)) for c in self.components):
            raise DatasetError(f"mixture {self.name!r}: every weight must be finite and > 0")
        if self.per_terrain < 1:
            raise DatasetError(f"mixture {self.name!r}: per_terrain must be ≥ 1")

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "per_terrain": self.per_terrain,
                "components": [asdict(c) for c in self.components]}


@dataclass(frozen=True)
class PlannedTerrain:
    """One terrain of a plan: its dataset directory name, generator call and trajectory count."""

    name: str
    component: str
    family: str
    seed: int
    params: dict[str, Any]
    size: float
    resolution: float
    n_trajectories: int

    def heightmap(self):
        """The terrain's `HeightMap` (regenerated from its seed and parameters)."""
        return generate(self.family, size=self.size, resolution=self.resolution, seed=self.seed, **self.params)


GENERALIST_SAMPLES = 107_520
"""Trajectories of the full generalist mixture (= 420 × 256; 424 terrains of ≤ 256; the paper collected 107,606)."""

GENERALIST = Mixture(
    name="generalist",
    components=(
        # The paper's training family, its generator settings varied around the defaults.
        Component("met", "met", 0.20, ranges={"slope_rms": (6 * _DEG, 14 * _DEG), "rock_density": (0.2, 1.0),
                                              "texture": (0.002, 0.006)}),
        # Flat ground, exactly: the case the MET-only model got most wrong (issue 12).
        Component("flat", "smooth", 0.02, fixed={"tilt": (0.0, 0.0), "slope_rms": 0.0, "texture": 0.0}),
        Component("smooth", "smooth", 0.12, ranges={"slope_rms": (0.5 * _DEG, 5 * _DEG), "texture": (0.0, 0.002)},
                  fixed={"tilt": (0.0, 6 * _DEG)}),
        # One plane per terrain, pitch and roll within ±25° (driven at every heading).
        Component("ramps", "ramps", 0.10),
        Component("slopes", "slopes", 0.10, ranges={"slope_rms": (0.5 * _DEG, 3 * _DEG),
                                                    "rock_density": (0.0, 0.1)}),
        # Grains and stones at and below the 6.25 cm cell: generated at 3.125 cm.
        Component("gravel", "gravel", 0.08, resolution=0.03125,
                  ranges={"grain": (0.002, 0.006), "rock_density": (4.0, 20.0), "slope_rms": (1 * _DEG, 5 * _DEG)}),
        Component("steps", "steps", 0.08, ranges={"down_fraction": (0.3, 0.7), "warp": (0.0, 1.5)}),
        Component("survey-hirise", "survey", 0.05, fixed={"source": 0}, ranges={"relief_scale": (0.2, 0.6)}),
        Component("survey-pozo", "survey", 0.05, fixed={"source": 1}, ranges={"relief_scale": (0.3, 0.8)}),
        # Three of the test kinds at other seeds and other settings (the test sets use the defaults, seeds ≥ 9000).
        Component("utias", "utias", 0.07, ranges={"rock_density": (0.1, 0.6), "mound_density": (0.005, 0.02),
                                                  "crater_density": (0.004, 0.012)}),
        Component("seeker", "seeker", 0.07, ranges={"slope_rms": (5 * _DEG, 12 * _DEG),
                                                     "rock_density": (0.02, 0.2)}),
        Component("gravelpit", "gravelpit", 0.06, ranges={"rock_density": (2.0, 6.0), "pile_density": (0.003, 0.01),
                                                          "texture": (0.003, 0.009)}),
    ),
)
"""Issue 12's broad mixture. Shares: MET 20 %, smooth 12 % + flat 2 %, planar ramps 10 %, long slopes to the
safety limits 10 %, gravel 8 %, steps and terraces 8 %, real survey windows 10 % (HiRISE and Pozo halves),
UTIAS 7 %, SEEKER 7 %, Gravelpit 6 %; ``quarry`` is left out entirely (`LEFT_OUT_FAMILY`)."""

MIXTURES = {"generalist": GENERALIST}


def get_mixture(name: str) -> Mixture:
    """The registered mixture ``name`` (DatasetError naming the choices otherwise)."""
    if name not in MIXTURES:
        raise DatasetError(f"unknown mixture {name!r} (choose from {', '.join(MIXTURES)})")
    return MIXTURES[name]


def _terrain_params(index: int, comp: Component, seed: int) -> dict[str, Any]:
    rng = np.random.default_rng([MIXTURE_STREAM, index, seed])
    drawn = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in sorted(comp.ranges.items())}
    return {**comp.fixed, **drawn}


def plan_mixture(mixture: Mixture, samples: int) -> list[PlannedTerrain]:
    """The terrains of ``mixture`` at ``samples`` trajectories (see the module doc), components in order.

    Each component gets ``max(1, round(weight / Σ weights · samples))`` trajectories, so the total can differ
    from ``samples`` by a few; a component's terrain j holds ``min(per_terrain, remaining)`` of them.
    """
    if not (isinstance(samples, int | np.integer) and samples >= 1):
        raise DatasetError(f"--samples must be a positive integer, got {samples!r}")
    total_w = sum(c.weight for c in mixture.components)
    plan = []
    for i, comp in enumerate(mixture.components):
        if comp.family == LEFT_OUT_FAMILY:
            raise DatasetError(f"mixture {mixture.name!r} uses {LEFT_OUT_FAMILY!r}, the family held out entirely")
        left = max(1, int(round(comp.weight / total_w * samples)))
        j = 0
        while left > 0:
            seed = comp.seed_start + j
            if seed >= TEST_SEED_START:
                raise DatasetError(f"component {comp.name!r} needs terrain seed {seed} ≥ {TEST_SEED_START} "
                                   "(reserved for evaluation)")
            n = min(mixture.per_terrain, left)
            plan.append(PlannedTerrain(f"{comp.name}-{seed:04d}", comp.name, comp.family, seed,
                                       _terrain_params(i, comp, seed), comp.size, comp.resolution, n))
            left -= n
            j += 1
    return plan


@dataclass
class MixtureSummary:
    """What `collect_mixture` did: terrains planned / collected now / kept, trajectories, wall time [s]."""

    out: Path
    terrains: int
    terrains_run: int
    terrains_kept: int
    n_trajectories: int
    samples_run: int
    status_counts: dict[str, int]
    elapsed_s: float

    @property
    def samples_per_s(self) -> float:
        return self.samples_run / self.elapsed_s if self.elapsed_s > 0 else float("nan")


def _complete(d: Path, n: int) -> bool:
    """Whether dataset directory ``d`` holds a complete collection of ``n`` trajectories (manifest only)."""
    if not (d / MANIFEST).is_file():
        return False
    try:
        m = json.loads((d / MANIFEST).read_text())
    except (OSError, ValueError):
        return False
    return bool(m.get("complete")) and m.get("config", {}).get("n_trajectories") == n


def _write_terrain(t: PlannedTerrain, path: Path) -> Path:
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        terrain_io.write(t.heightmap(), path)  # atomic; fixed zip timestamps: same terrain, same bytes
    return path


def collect_mixture(
    mixture: Mixture | str,
    out: str | os.PathLike,
    samples: int = GENERALIST_SAMPLES,
    *,
    workers: int | None = 1,
    timestep: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_terrain: Callable[[PlannedTerrain, bool], None] | None = None,
) -> MixtureSummary:
    """Collect ``mixture`` at ``samples`` trajectories into ``out`` (one dataset directory per terrain), resumably.

    Parameters
    ----------
    mixture : Mixture or str
        A mixture or the name of a registered one (``"generalist"``).
    out : path
        Mixture directory (created). Holding an earlier run of the same mixture, it is completed or grown.
    samples : int
    workers, timestep : optional
        Passed to `collect` for every terrain.
    progress : callable, optional
        ``progress(done, total)`` over the whole mixture's trajectories.
    on_terrain : callable, optional
        ``on_terrain(terrain, kept)`` before each terrain is collected (``kept``: already complete, skipped).

    Raises
    ------
    DatasetError
        ``out`` holds another mixture, or a terrain's dataset disagrees with its plan (the collector's checks).
    """
    t0 = time.perf_counter()
    mix = get_mixture(mixture) if isinstance(mixture, str) else mixture
    plan = plan_mixture(mix, int(samples))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    record = out / MIXTURE_FILE
    if record.is_file():
        old = json.loads(record.read_text())
        if old.get("mixture") != json.loads(json.dumps(mix.to_json())):
            raise DatasetError(f"--out {out} holds another mixture ({old.get('mixture', {}).get('name')!r} with other "
                               "settings); choose another --out")
    total = sum(t.n_trajectories for t in plan)
    done = 0
    run = kept = samples_run = 0
    counts: dict[str, int] = {}
    with DirectoryLock(out):
        write_text(out / ".gitignore", "# terrains regenerate from their seeds (restore_terrains)\n*.npz\n"
                   f"{TERRAIN_CACHE}/\n.joulepath.lock\n")
        for t in plan:
            d = out / t.name
            is_done = _complete(d, t.n_trajectories)
            if on_terrain is not None:
                on_terrain(t, is_done)
            if not is_done:
                cache = out / TERRAIN_CACHE / f"{t.name}.npz"
                path = _restore_copy(t, d) if (d / MANIFEST).is_file() else _write_terrain(t, cache)
                base = done

                def step(k: int, _n: int, base: int = base) -> None:
                    if progress is not None:
                        progress(base + k, total)

                s = collect(path, d, t.n_trajectories, t.seed, workers=workers, timestep=timestep,
                            resume=(d / MANIFEST).is_file(), progress=step)
                samples_run += s.samples_run
                run += 1
                if cache.is_file():
                    cache.unlink()
            else:
                kept += 1
            m = read_manifest(d)
            for k, v in m.get("status_counts", {}).items():
                counts[k] = counts.get(k, 0) + int(v)
            done += t.n_trajectories
            if progress is not None:
                progress(done, total)
            write_json(record, {"format": "joulepath-mixture", "version": 1, "mixture": mix.to_json(),
                                "samples": int(samples), "n_trajectories": total,
                                "terrains": [{**asdict(p), "complete": _complete(out / p.name, p.n_trajectories)}
                                             for p in plan]})
        shutil.rmtree(out / TERRAIN_CACHE, ignore_errors=True)
    return MixtureSummary(out=out, terrains=len(plan), terrains_run=run, terrains_kept=kept, n_trajectories=total,
                          samples_run=samples_run, status_counts=counts, elapsed_s=time.perf_counter() - t0)


def _restore_copy(t: PlannedTerrain, d: Path) -> Path:
    """The terrain copy inside dataset directory ``d``, regenerated if absent and checked against the manifest."""
    m = read_manifest(d)
    cfg = m.get("config", {})
    if cfg.get("terrain") != f"{t.name}.npz":
        raise DatasetError(f"{d}: its manifest names terrain {cfg.get('terrain')!r}, the mixture plans {t.name}.npz")
    copy = d / cfg["terrain"]
    if not copy.is_file():
        _write_terrain(t, copy)
    if file_sha256(copy) != cfg.get("terrain_sha256"):
        raise DatasetError(f"{copy}: the regenerated terrain's SHA-256 differs from the manifest's (other numpy or "
                           "scipy version?); collect it again in a new --out")
    return copy


def restore_terrains(out: str | os.PathLike) -> list[Path]:
    """Regenerate the terrain copies of a mixture directory that are missing (a fresh checkout of the shards).

    Returns the files written. DatasetError if a regenerated terrain's bytes differ from its manifest's record.
    """
    out = Path(out)
    if not (out / MIXTURE_FILE).is_file():
        raise DatasetError(f"{out}: no {MIXTURE_FILE}; not a mixture directory")
    rec = json.loads((out / MIXTURE_FILE).read_text())
    written = []
    for row in rec.get("terrains", []):
        t = PlannedTerrain(**{k: v for k, v in row.items() if k != "complete"})
        t = PlannedTerrain(**{**asdict(t), "params": {k: tuple(v) if isinstance(v, list) else v
                                                      for k, v in t.params.items()}})
        d = out / t.name
        if (d / MANIFEST).is_file() and not (d / f"{t.name}.npz").is_file():
            _restore_copy(t, d)
            written.append(d / f"{t.name}.npz")
    return written
