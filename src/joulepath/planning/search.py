"""Generic best-first (A*) search with injected expansion, heuristic and goal test (Nav2 smac_planner style).

The core knows nothing about energy, terrain or models: it sees states as hashable keys with a pose, an
``expand`` callable that returns the (already collision-checked) successors of a state with their edge costs,
a vectorised ``heuristic`` and an ``is_goal`` test. Costs may be negative.

Search-tree nodes are append-only records; ``best[key]`` points at the cheapest node found so far for a state.
A cheaper arrival at a state creates a new node (the old one is left stale in the heap and skipped when
popped). If the state had already been expanded this is a *re-opening*; each state may be re-opened at most
``max_reopen`` times (``None``: unlimited), so every state is expanded at most ``1 + max_reopen`` times and the
search terminates on a finite state space even when a learned model predicts negative cycles.

Goal states may have a *negative* heuristic (`BoundHeuristic` where the goal region's height varies: a goal state
above its lowest may still descend and recover energy): popping such a goal state v then pushes a terminal entry
of priority g(v) (a virtual edge v → T of cost 0), and the search ends when a terminal entry is popped, on the
goal's g. With ``batch`` = K > 1 a step expands up to K nodes with one ``expand_many`` call (goal tests only on the
least entry of a step; docs/planning.md, "Batching"). With an optional admissible
``lower_bound`` heuristic the search also certifies a lower bound on the optimum (`SearchOutcome.lower_bound`).
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Successors:
    """The surviving successors of one expanded state.

    Attributes
    ----------
    poses : (m, 3) float
        Successor poses (x, y, yaw).
    keys : list of m hashable
        Discretised state of each successor.
    primitives : (m,) int
        Primitive id of each edge.
    costs : (m,) float
        Edge cost [J] (net energy; may be negative).
    """

    poses: np.ndarray
    keys: list[Hashable]
    primitives: np.ndarray
    costs: np.ndarray


@dataclass
class SearchOutcome:
    """What the search core returns: the node chain to the goal (or nothing) and counters."""

    reason: str
    """"found", "no_path" or "budget_exhausted"."""
    node_chain: list[int]
    """Node ids from the start to the goal node (empty unless found)."""
    poses: list[np.ndarray]
    parents: list[int]
    primitives: list[int]
    g: list[float]
    nodes_expanded: int = 0
    nodes_generated: int = 0
    reopened: int = 0
    reopen_skipped: int = 0
    max_expansions_per_state: int = 0
    expand_time_s: float = 0.0
    expansions: dict[Hashable, int] = field(default_factory=dict)
    lower_bound: float = float("nan")
    """Certified lower bound [J] on the least cost to a goal state (NaN without ``lower_bound``): the least
    g + lower_bound(pose) over the live OPEN nodes, the improvements dropped by the re-open cap and the found
    goal (docs/planning.md)."""

    @property
    def cost(self) -> float:
        """g of the goal node [J] (NaN when not found)."""
        return self.g[self.node_chain[-1]] if self.node_chain else float("nan")


def astar(
    start_pose: np.ndarray,
    start_key: Hashable,
    expand: Callable[[np.ndarray, Hashable], Successors],
    heuristic: Callable[[np.ndarray], np.ndarray],
    is_goal: Callable[[np.ndarray], bool],
    *,
    max_nodes: int = 50_000,
    max_reopen: int | None = 2,
    lower_bound: Callable[[np.ndarray], np.ndarray] | None = None,
    deadline: float | None = None,
    batch: int = 1,
    expand_many: Callable[[list[np.ndarray], list[Hashable]], list[Successors]] | None = None,
) -> SearchOutcome:
    """Best-first search on P = g + H from ``start_pose`` until a goal state is *popped*.

    Parameters
    ----------
    start_pose : (3,) float
    start_key : hashable
        Discretised start state.
    expand : callable(pose (3,), key) -> Successors
    heuristic : callable(poses (m, 3)) -> (m,) float [J]
    is_goal : callable(pose (3,)) -> bool
    max_nodes : int
        Expansion budget; reaching it ends the search with reason "budget_exhausted".
    max_reopen : int or None
        Most re-openings of one state (None: unlimited). Improvements beyond it are dropped and counted in
        ``reopen_skipped`` (then the optimality guarantee of docs/planning.md no longer holds).
    lower_bound : callable(poses (m, 3)) -> (m,) float [J], optional
        An admissible heuristic (≤ the least cost from the pose to a goal state); when given, the outcome's
        ``lower_bound`` is certified for any ``heuristic`` (the search order does not matter).
    deadline : float, optional
        ``time.perf_counter()`` value after which the search stops with reason "budget_exhausted".
    batch : int
        Most nodes expanded per step (≥ 1). The step pops the least-P live node as today (a goal state or
        terminal entry there ends or continues the search exactly as with 1), then up to ``batch − 1`` further
        live non-goal nodes in P order (it stops at the first goal state or terminal entry, which stays on OPEN,
        and at the budget), closes them all, expands them in one ``expand_many`` call and pushes the successors
        node by node in pop order. 1 (default) is plain one-node-per-step A*, expansion for expansion.
    expand_many : callable(poses list of (3,), keys list) -> list of Successors, optional
        Batched ``expand`` (one result per node, in order); None: ``expand`` node by node.

    Returns
    -------
    SearchOutcome
        Ties in P are broken by smaller H, then by insertion order, so the search is deterministic.
    """
    poses: list[np.ndarray] = [np.asarray(start_pose, dtype=np.float64)]
    parents: list[int] = [-1]
    prims: list[int] = [-1]
    g: list[float] = [0.0]
    node_key: list[Hashable] = [start_key]
    best: dict[Hashable, int] = {start_key: 0}
    expansions: dict[Hashable, int] = {}
    reopen_count: dict[Hashable, int] = {}
    h0 = float(heuristic(poses[0].reshape(1, 3))[0])
    hval: list[float] = [h0]
    closed: list[bool] = [False]
    # heap entries (P, H, terminal, node id): terminal entries (1) stand for the virtual edge goal → T
    heap: list[tuple[float, float, int, int]] = [(h0, h0, 0, 0)]
    out = SearchOutcome("no_path", [], poses, parents, prims, g, expansions=expansions)
    expanded = 0
    expand_time = 0.0
    reopened = skipped = 0
    dropped: list[tuple[float, np.ndarray]] = []  # (g, pose) of improvements dropped by the re-open cap
    goal_nid = -1
    if batch < 1:
        raise ValueError(f"batch must be >= 1, got {batch}")
    while heap:
        _, _, terminal, nid = heapq.heappop(heap)
        if terminal:
            goal_nid = nid
            break
        key = node_key[nid]
        if best[key] != nid or closed[nid]:
            continue  # stale: a cheaper node for this state was found after this one was pushed
        if is_goal(poses[nid]):
            if hval[nid] >= 0.0:  # terminal entry would have the same priority: end now
                goal_nid = nid
                break
            heapq.heappush(heap, (g[nid], 0.0, 1, nid))
        if expanded >= max_nodes or (deadline is not None and time.perf_counter() > deadline):
            out.reason = "budget_exhausted"
            break
        t0 = time.perf_counter()
        closed[nid] = True
        expanded += 1
        expansions[key] = expansions.get(key, 0) + 1
        step = [nid]
        while len(step) < batch and heap and expanded < max_nodes:
            _, _, terminal, nb = heap[0]
            if terminal:
                break  # a terminal entry ends the search only as the least entry of a step
            kb = node_key[nb]
            if best[kb] != nb or closed[nb]:
                heapq.heappop(heap)  # stale
                continue
            if is_goal(poses[nb]):
                break  # a goal state is tested only as the least entry of a step; it stays on OPEN
            heapq.heappop(heap)
            closed[nb] = True
            expanded += 1
            expansions[kb] = expansions.get(kb, 0) + 1
            step.append(nb)
        if len(step) == 1 or expand_many is None:
            results = [expand(poses[nb], node_key[nb]) for nb in step]
        else:
            results = expand_many([poses[nb] for nb in step], [node_key[nb] for nb in step])
        for nid, succ in zip(step, results, strict=True):
            m = len(succ.keys)
            if not m:
                continue
            hs = np.asarray(heuristic(succ.poses), dtype=np.float64)
            g_new = g[nid] + np.asarray(succ.costs, dtype=np.float64)
            for j in range(m):
                k = succ.keys[j]
                gj = float(g_new[j])
                b = best.get(k)
                if b is not None:
                    gb = g[b]
                    if not gj < gb - 1e-9 * max(1.0, abs(gb)):
                        continue
                    if k in expansions:
                        used = reopen_count.get(k, 0)
                        if max_reopen is not None and used >= max_reopen:
                            skipped += 1
                            if lower_bound is not None:
                                dropped.append((gj, succ.poses[j]))
                            continue
                        reopen_count[k] = used + 1
                        reopened += 1
                new = len(g)
                poses.append(succ.poses[j])
                parents.append(nid)
                prims.append(int(succ.primitives[j]))
                g.append(gj)
                node_key.append(k)
                best[k] = new
                hj = float(hs[j])
                hval.append(hj)
                closed.append(False)
                heapq.heappush(heap, (gj + hj, hj, 0, new))
        expand_time += time.perf_counter() - t0
    if goal_nid >= 0:
        chain = [goal_nid]
        while parents[chain[-1]] >= 0:
            chain.append(parents[chain[-1]])
        out.reason, out.node_chain = "found", chain[::-1]
    if lower_bound is not None:
        live = [nid for nid in best.values() if not closed[nid]]
        cand = [g[nid] for nid in live] + [gd for gd, _ in dropped]
        lb = float("inf")  # the reachable graph is exhausted: nothing cheaper than the found goal exists
        if cand:
            pts = np.array([poses[nid] for nid in live] + [p for _, p in dropped]).reshape(-1, 3)
            lb = float(np.min(np.asarray(cand) + np.asarray(lower_bound(pts), dtype=np.float64)))
        lb = min([lb] + [g[nid] for _, _, t, nid in heap if t])  # goal states whose terminal is still queued
        out.lower_bound = min(lb, out.cost) if goal_nid >= 0 else lb
    out.nodes_expanded = expanded
    out.nodes_generated = len(g) - 1
    out.reopened = reopened
    out.reopen_skipped = skipped
    out.max_expansions_per_state = max(expansions.values(), default=0)
    out.expand_time_s = expand_time
    return out

