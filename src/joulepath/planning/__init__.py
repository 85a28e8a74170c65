"""Energy-aware A* over the state lattice, generic over the energy model and the heuristic."""

from joulepath.planning.collision import FeatureSafetyCheck, NoSafetyCheck, SafetyCheck, SwathBounds
from joulepath.planning.heuristics import (
    BetaHeuristic,
    BoundHeuristic,
    CostGridHeuristic,
    Heuristic,
    PaperHeuristic,
    ZeroHeuristic,
    heuristic_constants,
    make_heuristic,
)
from joulepath.planning.planner import (
    DEFAULT_GRID,
    DEFAULT_HEURISTIC,
    DEFAULT_MODE,
    DEFAULT_TOLERANCE,
    DEFAULT_WEIGHT,
    HYBRID_GRID,
    LATTICE_GRID,
    Planner,
)
from joulepath.planning.result import PlanResult
from joulepath.planning.search import SearchOutcome, Successors, astar

__all__ = [
    "DEFAULT_GRID",
    "DEFAULT_HEURISTIC",
    "DEFAULT_MODE",
    "DEFAULT_TOLERANCE",
    "DEFAULT_WEIGHT",
    "BetaHeuristic",
    "BoundHeuristic",
    "CostGridHeuristic",
    "FeatureSafetyCheck",
    "HYBRID_GRID",
    "Heuristic",
    "LATTICE_GRID",
    "NoSafetyCheck",
    "PaperHeuristic",
    "PlanResult",
    "Planner",
    "SafetyCheck",
    "SearchOutcome",
    "Successors",
    "SwathBounds",
    "ZeroHeuristic",
    "astar",
    "heuristic_constants",
    "make_heuristic",
]
