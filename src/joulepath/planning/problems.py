"""Seeded random start–goal problems for the planner benchmark (the paper's 259 problems)."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.errors import JoulepathError, PlanningError
from joulepath.features.edges import EdgeBatch
from joulepath.models.base import EnergyPrediction
from joulepath.planning.collision import FeatureSafetyCheck, SafetyCheck
from joulepath.terrain.bundle import Terrain


@dataclass(frozen=True)
class Problem:
    """One planning problem: ``start`` (x, y, yaw) and ``goal`` (x, y) on terrain number ``terrain``."""

    id: str
    terrain: int
    start: tuple[float, float, float]
    goal: tuple[float, float]

    @property
    def distance(self) -> float:
        """Straight-line start–goal distance [m]."""
        return float(np.hypot(self.goal[0] - self.start[0], self.goal[1] - self.start[1]))

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, "terrain": self.terrain, "start": list(self.start), "goal": list(self.goal)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Problem:
        return cls(str(d["id"]), int(d["terrain"]), tuple(map(float, d["start"])), tuple(map(float, d["goal"])))


class _FlatCost:
    """Placeholder cost model used only to validate problems (its energies are never used)."""

    name = "validate"

    def predict(self, edges: EdgeBatch) -> EnergyPrediction:
        return EnergyPrediction(np.ones(len(edges)), np.zeros(len(edges)))


def sample_problems(
    terrains: Sequence[Terrain],
    n: int,
    seed: int = 0,
    *,
    min_distance: float = 3.0,
    max_distance: float = 15.0,
    margin: float = 1.5,
    safety: SafetyCheck | None = None,
    max_tries: int = 200,
) -> list[Problem]:
    """``n`` problems spread round-robin over ``terrains``, the same for a given seed whatever the models.

    Start and goal lie at least ``margin`` [m] inside the map, the goal at a uniformly drawn distance in
    [``min_distance``, ``max_distance``] m and direction from the start, the start yaw uniform. Each candidate is
    validated like a query (`Planner.validate`: on the map, start and goal traversable under ``safety``, default
    the features' check) and redrawn up to ``max_tries`` times; problem ids are ``p000``, ``p001``, ….
    """
    from joulepath.planning.planner import Planner

    rng = np.random.default_rng(seed)
    checkers = [Planner(_FlatCost(), t, heuristic="zero", safety=safety or FeatureSafetyCheck(), feature_path="exact")
                for t in terrains]
    out: list[Problem] = []
    for i in range(int(n)):
        ti = i % len(terrains)
        xmin, ymin, xmax, ymax = terrains[ti].heightmap.bounds
        lo = np.array([xmin + margin, ymin + margin])
        hi = np.array([xmax - margin, ymax - margin])
        if np.any(hi <= lo):
            raise PlanningError(f"terrain {terrains[ti].name!r} is too small for problems {margin} m inside it")
        for _ in range(max_tries):
            start = rng.uniform(lo, hi)
            d = rng.uniform(min_distance, max_distance)
            a = rng.uniform(-np.pi, np.pi)
            goal = start + d * np.array([np.cos(a), np.sin(a)])
            yaw = float(rng.uniform(-np.pi, np.pi))
            if np.any(goal < lo) or np.any(goal > hi):
                continue
            try:
                checkers[ti].validate(np.array([*start, yaw]), goal)
            except PlanningError:
                continue
            out.append(Problem(f"p{i:03d}", ti, (float(start[0]), float(start[1]), yaw),
                               (float(goal[0]), float(goal[1]))))
            break
        else:
            raise PlanningError(
                f"terrain {terrains[ti].name!r}: no valid start–goal pair {min_distance}–{max_distance} m apart "
                f"found in {max_tries} tries"
            )
    return out


def save_problems(path: str | Path, problems: Sequence[Problem], spec: Mapping[str, Any]) -> Path:
    """Write the problem file ``{"spec": spec, "problems": [...]}`` (``spec``: what drew them, JSON-ready)."""
    path = Path(path)
    path.write_text(json.dumps({"spec": dict(spec), "problems": [p.to_dict() for p in problems]}, indent=1) + "\n")
    return path


def load_problems(path: str | Path, spec: Mapping[str, Any] | None = None) -> list[Problem]:
    """The problems of a file written by `save_problems`; `JoulepathError` when ``spec`` is given and differs
    from the one they were drawn with (resuming them would mix two benchmarks)."""
    path = Path(path)
    saved = json.loads(path.read_text())
    if spec is not None and saved.get("spec") != json.loads(json.dumps(dict(spec))):
        raise JoulepathError(f"{path}: made with other terrains/problems/seed; use another --out or drop --resume")
    return [Problem.from_dict(d) for d in saved["problems"]]
