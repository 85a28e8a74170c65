"""Pluggable A* heuristics: an estimate H [J] of the net energy still needed from a pose to the goal.

A heuristic is any callable ``h(poses (n, 3), goal (2,), tolerance) -> (n,) float [J]``. Distances are measured
to the goal *disc* (radius ``tolerance``), not its centre, so every heuristic here is 0 on goal states — needed
for the optimality argument in docs/planning.md.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from joulepath.errors import ModelFileError
from joulepath.planning.terrain_query import height_at
from joulepath.terrain.heightmap import HeightMap

PAPER_CONSTANTS = {"G_up": 6.13, "G_down": 1.18, "beta": 1.90}
"""The paper's constants for the real MARCEL [J/m per degree, J/m per degree, J/m]; only a last-resort fallback."""


class Heuristic(Protocol):
    """Estimate of the remaining net energy [J].

    A heuristic may also offer ``prepare(goal, tolerance) -> callable(poses) -> (n,)``, which the planner calls
    once per query to precompute what depends only on the goal.
    """

    name: str

    def __call__(self, poses: np.ndarray, goal: np.ndarray, tolerance: float) -> np.ndarray: ...


def disc_distance(poses: np.ndarray, goal: np.ndarray, tolerance: float) -> np.ndarray:
    """(n,) horizontal distance [m] from poses (n, 3) to the goal disc of radius ``tolerance`` around goal (2,)."""
    d = np.hypot(poses[:, 0] - goal[0], poses[:, 1] - goal[1])
    return np.maximum(d - tolerance, 0.0)


@dataclass(frozen=True)
class ZeroHeuristic:
    """H = 0: A* becomes Dijkstra's algorithm (uniform-cost search)."""

    name: str = "zero"

    def __call__(self, poses: np.ndarray, goal: np.ndarray, tolerance: float) -> np.ndarray:
        return np.zeros(np.asarray(poses).reshape(-1, 3).shape[0])


@dataclass(frozen=True)
class BetaHeuristic:
    """H = β·d: flat-ground cost per metre ``beta`` [J/m] times the horizontal distance d [m] to the goal disc."""

    beta: float
    name: str = "beta"

    def __call__(self, poses: np.ndarray, goal: np.ndarray, tolerance: float) -> np.ndarray:
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        return self.beta * disc_distance(poses, goal, tolerance)


@dataclass(frozen=True)
class PaperHeuristic:
    """The paper's eq. (5): H = (G·θ + β)·d.

    θ [degrees] is the inclination of the straight line from the node to the goal, ``atan2(z_goal − z_node, d_h)``
    with heights from ``heightmap`` at the node's pivot and at the goal centre and d_h the horizontal distance;
    G = ``G_up`` when θ > 0 and ``G_down`` when θ < 0 (both given as positive magnitudes, so the downhill term is
    negative and H < 0 on descents steeper than β/G_down degrees). d [m] is the length of that straight line from
    the node to the goal disc: the 3-D line length scaled by ``max(d_h − tolerance, 0) / d_h``.
    """

    G_up: float
    G_down: float
    beta: float
    heightmap: HeightMap
    name: str = "paper"

    def __call__(self, poses: np.ndarray, goal: np.ndarray, tolerance: float) -> np.ndarray:
        return self.prepare(goal, tolerance)(poses)

    def prepare(self, goal: np.ndarray, tolerance: float):  # noqa: ANN201 - returns a closure
        """``h(poses (n, 3)) -> (n,)`` for this goal, with the goal's height looked up once."""
        gx, gy = float(goal[0]), float(goal[1])
        z_goal = float(height_at(self.heightmap, np.array([gx]), np.array([gy]))[0])
        hm, g_up, g_down, beta, tol = self.heightmap, self.G_up, self.G_down, self.beta, float(tolerance)

        def h(poses: np.ndarray) -> np.ndarray:
            poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
            dh = np.hypot(poses[:, 0] - gx, poses[:, 1] - gy)
            dz = z_goal - height_at(hm, poses[:, 0], poses[:, 1])
            dz[~np.isfinite(dz)] = 0.0
            theta = np.degrees(np.arctan2(dz, dh))
            g = np.where(theta > 0, g_up, g_down)
            with np.errstate(invalid="ignore", divide="ignore"):
                scale = np.where(dh > 0, np.maximum(dh - tol, 0.0) / dh, 0.0)
            return (g * theta + beta) * (np.hypot(dh, dz) * scale)

        return h


def heuristic_constants(source: Any = None) -> tuple[dict[str, float], str]:
    """The paper heuristic's constants ``{"G_up", "G_down", "beta"}`` and a description of where they came from.

    ``source`` may be a dict with those keys, a RampModel JSON path (top-level keys or a ``"heuristic"`` object),
    an object with a ``heuristic`` / ``heuristic_`` attribute (dict or attributes), or None: the shipped ``ramp``
    model's fitted constants, falling back to the paper's values (reported as such) when no ramp model ships.
    """
    if source is None:
        try:
            from joulepath.models import load_model

            model = load_model("ramp")
        except Exception:  # no shipped ramp model yet: the caller sees the fallback in the description
            return dict(PAPER_CONSTANTS), "paper constants (no fitted ramp model available)"
        return heuristic_constants(model)[0], "shipped ramp model"
    if isinstance(source, (str, Path)):
        path = Path(source)
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ModelFileError(f"{path}: cannot read heuristic constants ({exc})") from exc
        return _constants_from(data.get("heuristic", data), str(path)), str(path)
    if isinstance(source, dict):
        return _constants_from(source.get("heuristic", source), "dict"), "given"
    for attr in ("heuristic_", "heuristic", "heuristic_constants_"):
        value = getattr(source, attr, None)
        if isinstance(value, dict) or all(hasattr(value, k) for k in ("G_up", "G_down", "beta")):
            name = getattr(source, "name", type(source).__name__)
            return _constants_from(value, name), f"model {name}"
    raise ModelFileError(f"{type(source).__name__}: has no heuristic constants (G_up, G_down, beta)")


def _constants_from(value: Any, where: str) -> dict[str, float]:
    get = value.get if isinstance(value, dict) else lambda k: getattr(value, k, None)
    out = {}
    for key in ("G_up", "G_down", "beta"):
        v = get(key)
        if v is None or not np.isfinite(float(v)):
            raise ModelFileError(f"{where}: heuristic constant {key!r} missing or not finite")
        out[key] = float(v)
    return out


def make_heuristic(
    name: str, heightmap: HeightMap, constants: Any = None
) -> tuple[ZeroHeuristic | BetaHeuristic | PaperHeuristic, str]:
    """Heuristic ``name`` ("zero", "beta" or "paper") on ``heightmap`` and where its constants came from."""
    if name == "zero":
        return ZeroHeuristic(), "none"
    c, origin = heuristic_constants(constants)
    if name == "beta":
        return BetaHeuristic(beta=c["beta"]), origin
    if name == "paper":
        return PaperHeuristic(G_up=c["G_up"], G_down=c["G_down"], beta=c["beta"], heightmap=heightmap), origin
    raise ValueError(f"unknown heuristic {name!r}; choose zero, beta or paper")
