"""Lazy A* on a complete visibility graph: edges are tested only when they matter.

Every pair of nodes is a candidate edge of length ``|x_i - x_j|``; whether the segment is
free is asked of an :class:`EdgeOracle` only when the edge would close a node (lazy
evaluation, as in LazySP / lazy weighted A*). The heuristic is the Euclidean distance to the
target, which is consistent, so every closed node has its shortest distance over the graph
and the path returned is a shortest path of the graph (ties broken by node index, so the
result is deterministic).

Bookkeeping per node ``v``: its best offer ``cand[v]`` (from the node closed most
favourably for it, edge not yet tested), and, once an offer fails, the best *tested* parent
among the closed nodes scanned so far. Closed nodes are scanned for ``v`` in closing order
and never twice, so each pair (closed node, node) is tested at most once; the scan tests the
candidates cheapest first and stops at the first free one. The open set is an array and
``argmin`` picks the next node: with thousands of nodes that is faster than a heap of
Python tuples. The relaxation, one pass over every node per closed node, is compiled
(:func:`relax_offers`, with its numpy reference beside it and the same bits).

Cost: ``O(n)`` compiled work per closed node (the relaxation) plus the edge tests of each
pop (one, and after a failure the scan of the closed nodes not yet tried for it); worst
case ``O(n^2)`` edge tests. In a city's first graph (35,000 nodes, 1,400 closed) that is
40,000 pops and 2.5 million edge tests.

:func:`lazy_astar` is the readable loop, for any :class:`EdgeOracle`. Each of its pops costs
a dozen numpy calls, so the planner runs :func:`lazy_astar_grid`: the same loop compiled
(``kernels.lazy_astar_run``), step for step, for a :class:`GridEdgeOracle`, whose edges are
the compiled grid segment test except those of a few special nodes (a relaxed waypoint).
Compiled, ``argmin`` over every node per pop would cost more than the rest, so the open set
is a binary heap of (key, node) entries, stale ones skipped, whose least valid entry is
``argmin``'s choice (ties by node); the scan's stable sort is numba's merge sort (a stable
sort's order is unique). A special node's edge goes back to the oracle: the loop returns
before it changes anything of that pop, the answer is kept, and the pop starts over. Tests
compare the two on the planner's graphs (with and without a relaxed waypoint, and without a
path): the same path, cost and closing order.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar, cast

import numba
import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.planning import kernels

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


_F = TypeVar("_F", bound=Callable[..., Any])


def _compiled(function: _F) -> _F:
    return cast(_F, numba.njit(cache=True, nogil=True)(function))


@_compiled
def relax_offers(
    points: np.ndarray,
    v: int,
    g_v: float,
    h: np.ndarray,
    closed: np.ndarray,
    cand: np.ndarray,
    parent: np.ndarray,
    verified: np.ndarray,
    key: np.ndarray,
) -> None:
    """Node ``v`` closed at cost ``g_v`` offers ``g_v + |x_j - x_v|`` to every open node
    ``j`` it beats (compiled; :func:`relax_offers_reference` is the same in numpy, bit for
    bit: the distance sums its squares in the order numpy does, x, then y, then z)."""
    px, py, pz = points[v, 0], points[v, 1], points[v, 2]
    for j in range(points.shape[0]):
        if closed[j]:
            continue
        dx = points[j, 0] - px
        dy = points[j, 1] - py
        dz = points[j, 2] - pz
        offer = g_v + np.sqrt((dx * dx + dy * dy) + dz * dz)
        if offer < cand[j]:
            cand[j] = offer
            parent[j] = v
            verified[j] = False
            key[j] = offer + h[j]


def relax_offers_reference(
    points: FloatArray,
    v: int,
    g_v: float,
    h: FloatArray,
    closed: NDArray[np.bool_],
    cand: FloatArray,
    parent: IntArray,
    verified: NDArray[np.bool_],
    key: FloatArray,
) -> None:
    """:func:`relax_offers` in numpy (the readable reference)."""
    offer = g_v + np.linalg.norm(points - points[v], axis=1)
    better = (offer < cand) & ~closed
    cand[better] = offer[better]
    parent[better] = v
    verified[better] = False
    key[better] = offer[better] + h[better]


class EdgeOracle(Protocol):
    """Answers whether straight edges between graph nodes are free."""

    def free(self, i: int, j: int) -> bool:
        """Is the segment from node ``i`` to node ``j`` free?"""
        ...

    def first_free(self, i: int, candidates: IntArray) -> int:
        """Position in ``candidates`` of the first node ``i`` sees, or -1."""
        ...


class GridEdgeOracle(EdgeOracle, Protocol):
    """An :class:`EdgeOracle` whose edges are ``not kernels.grid_segment_blocked(x_i, x_j,
    *edge_arrays())``, except the edges of its special nodes, which only :meth:`free`
    decides."""

    def special_nodes(self) -> IntArray:
        """The nodes whose edges :meth:`free` decides (distinct indices)."""
        ...

    def edge_arrays(self) -> kernels.SegmentArrays:
        """The grid test's arrays (asked again after every :meth:`free` of a special edge,
        which may reallocate them)."""
        ...


@dataclass(frozen=True, slots=True)
class SearchResult:
    """Outcome of :func:`lazy_astar`.

    Attributes:
        path: node indices from source to target, or None if the target is unreachable.
        cost: the path's length [m] (``inf`` without a path).
        closed: how many nodes were closed (the search effort).
        reached: the nodes closed, in order (the source's component when no path exists).
    """

    path: IntArray | None
    cost: float
    closed: int
    reached: IntArray


def lazy_astar(points: FloatArray, source: int, target: int, oracle: EdgeOracle) -> SearchResult:
    """Shortest path from ``source`` to ``target`` over the complete graph on ``points``
    (n, 3) [m] whose edges ``oracle`` declares free; see the module docstring."""
    n_closed = 0
    h, g, cand, key, parent, verified, closed, closed_order, scanned, best_cost, best_parent = (
        _start(points, source, target)
    )
    while True:
        v = int(np.argmin(key))
        if not np.isfinite(key[v]):
            return SearchResult(None, float("inf"), n_closed, closed_order[:n_closed].copy())
        if not verified[v]:
            u = int(parent[v])
            if oracle.free(u, v):
                verified[v] = True
            else:
                pool = closed_order[scanned[v] : n_closed]
                scanned[v] = n_closed
                pool = pool[pool != u]
                costs = g[pool] + np.linalg.norm(points[pool] - points[v], axis=1)
                cheaper = costs < best_cost[v]
                pool, costs = pool[cheaper], costs[cheaper]
                order = np.argsort(costs, kind="stable")
                j = oracle.first_free(v, pool[order]) if pool.size else -1
                if j >= 0:
                    best_cost[v] = costs[order[j]]
                    best_parent[v] = pool[order[j]]
                if best_parent[v] >= 0:
                    cand[v] = best_cost[v]
                    parent[v] = best_parent[v]
                    verified[v] = True
                    key[v] = cand[v] + h[v]
                else:
                    cand[v] = np.inf
                    parent[v] = -1
                    key[v] = np.inf
                continue
        closed[v] = True
        g[v] = cand[v]
        key[v] = np.inf
        closed_order[n_closed] = v
        n_closed += 1
        if v == target:
            break
        relax_offers(points, v, float(g[v]), h, closed, cand, parent, verified, key)
    return _result(source, target, parent, g, closed_order[:n_closed])


def lazy_astar_grid(
    points: FloatArray, source: int, target: int, oracle: GridEdgeOracle
) -> SearchResult:
    """:func:`lazy_astar` with its loop compiled (``kernels.lazy_astar_run``; see the module
    docstring): the same result, bit for bit."""
    n = points.shape[0]
    points = np.ascontiguousarray(points, dtype=float)
    h, g, cand, key, parent, verified, closed, closed_order, scanned, best_cost, best_parent = (
        _start(points, source, target)
    )
    # The open set: a heap of (key, node) entries, rebuilt from ``key`` when full.
    capacity = _heap_capacity(n)
    heap_key = np.empty(capacity)
    heap_node = np.empty(capacity, dtype=np.int64)
    heap_key[0], heap_node[0] = key[source], source
    counters = np.array([0, 1], dtype=np.int64)  # nodes closed, heap entries
    special = np.asarray(oracle.special_nodes(), dtype=np.int64)
    slot = np.full(n, -1, dtype=np.int64)
    slot[special] = np.arange(special.shape[0])
    memo_from = np.full((special.shape[0], n), -1, dtype=np.int64)  # free(special, j)
    memo_to = np.full((special.shape[0], n), -1, dtype=np.int64)  # free(i, special)
    xyz = np.ascontiguousarray(points.T)  # (3, n): the relaxation reads it by axis
    offer = np.empty(n)
    while True:
        status, i, j = kernels.lazy_astar_run(
            points, xyz, offer, target, h, g, cand, key, parent, verified, closed,
            closed_order, scanned, best_cost, best_parent, heap_key, heap_node, counters, slot,
            memo_from, memo_to, *oracle.edge_arrays(),
        )  # fmt: skip
        if status != kernels.SEARCH_ASK:
            break
        answer = int(oracle.free(int(i), int(j)))
        if slot[i] >= 0:
            memo_from[slot[i], j] = answer
        else:
            memo_to[slot[j], i] = answer
    n_closed = int(counters[0])
    if status == kernels.SEARCH_UNREACHABLE:
        return SearchResult(None, float("inf"), n_closed, closed_order[:n_closed].copy())
    return _result(source, target, parent, g, closed_order[:n_closed])


def _start(
    points: FloatArray, source: int, target: int
) -> tuple[
    FloatArray, FloatArray, FloatArray, FloatArray, IntArray, NDArray[np.bool_],
    NDArray[np.bool_], IntArray, IntArray, FloatArray, IntArray,
]:  # fmt: skip
    """A search's state before its first step, for both loops: ``h, g, cand, key, parent,
    verified, closed, closed_order, scanned, best_cost, best_parent`` (see the module
    docstring), with only ``source`` open (cost 0, verified, its own parent)."""
    n = points.shape[0]
    h = np.linalg.norm(points - points[target], axis=1)
    cand = np.full(n, np.inf)
    key = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    verified = np.zeros(n, dtype=bool)
    cand[source] = 0.0
    key[source] = h[source]
    verified[source] = True
    parent[source] = source
    return (
        h, np.full(n, np.inf), cand, key, parent, verified, np.zeros(n, dtype=bool),
        np.empty(n, dtype=np.int64), np.zeros(n, dtype=np.int64), np.full(n, np.inf),
        np.full(n, -1, dtype=np.int64),
    )  # fmt: skip


def _heap_capacity(n: int) -> int:
    """Heap entries for ``n`` nodes: room for stale entries between rebuilds (a rebuild
    keeps one entry per open node, so at least ``n + 1``)."""
    return 2 * n + 16


def _result(
    source: int, target: int, parent: IntArray, g: FloatArray, reached: IntArray
) -> SearchResult:
    """The path to ``target`` along ``parent``, from a search that closed it."""
    path = [target]
    while path[-1] != source:
        path.append(int(parent[path[-1]]))
    path.reverse()
    return SearchResult(
        np.array(path, dtype=np.int64), float(g[target]), reached.shape[0], reached.copy()
    )
