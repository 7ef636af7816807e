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
(:func:`lazy_astar_run`), step for step, for a :class:`GridEdgeOracle`, whose edges are
the compiled grid segment test (``kernels.grid_segment_blocker``) except those of a few
special nodes (a relaxed waypoint).
Compiled, ``argmin`` over every node per pop would cost more than the rest, so the open set
is a binary heap of (key, node) entries, stale ones skipped, whose least valid entry is
``argmin``'s choice (ties by node); the scan's stable sort is numba's merge sort (a stable
sort's order is unique). A special node's edge goes back to the oracle: the loop returns
before it changes anything of that pop, the answer is kept, and the pop starts over (a
scan for a cheaper parent goes on from the entry that asked: its pool is the same, and the
entries before it would answer the same). Tests
compare the two on the planner's graphs (with and without a relaxed waypoint, and without a
path): the same path, cost and closing order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.compilation import compiled, inlined
from waypoint_mpc.planning.kernels import (
    SegmentArrays,
    grid_segment_blocker,
    segment_enters,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@compiled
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
    edge_arrays())``, except the edges of its special nodes, which only :meth:`free`
    decides."""

    def special_nodes(self) -> IntArray:
        """The nodes whose edges :meth:`free` decides (distinct indices)."""
        ...

    def edge_arrays(self) -> SegmentArrays:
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
    """:func:`lazy_astar` with its loop compiled (:func:`lazy_astar_run`; see the module
    docstring): the same result, bit for bit."""
    n = points.shape[0]
    points = np.ascontiguousarray(points, dtype=float)
    state = _start(points, source, target)
    # The open set: a heap of (key, node) entries, rebuilt from ``key`` when full.
    capacity = _heap_capacity(n)
    heap = OpenHeap(
        np.empty(capacity),
        np.empty(capacity, dtype=np.int64),
        np.array([0, 1, -1, 0, -1], dtype=np.int64),
    )
    heap.keys[0], heap.nodes[0] = state.key[source], source
    special_nodes = np.asarray(oracle.special_nodes(), dtype=np.int64)
    slot = np.full(n, -1, dtype=np.int64)
    slot[special_nodes] = np.arange(special_nodes.shape[0])
    special = SpecialEdges(
        slot,
        np.full((special_nodes.shape[0], n), -1, dtype=np.int64),
        np.full((special_nodes.shape[0], n), -1, dtype=np.int64),
    )
    xyz = np.ascontiguousarray(points.T)  # (3, n): the relaxation reads it by axis
    offer = np.empty(n)
    while True:
        status, i, j = lazy_astar_run(
            points, xyz, offer, target, state, heap, special, oracle.edge_arrays()
        )
        if status != SEARCH_ASK:
            break
        answer = int(oracle.free(int(i), int(j)))
        if slot[i] >= 0:
            special.from_special[slot[i], j] = answer
        else:
            special.to_special[slot[j], i] = answer
    n_closed = int(heap.counters[0])
    if status == SEARCH_UNREACHABLE:
        return SearchResult(None, float("inf"), n_closed, state.closed_order[:n_closed].copy())
    return _result(source, target, state.parent, state.g, state.closed_order[:n_closed])


class SearchState(NamedTuple):
    """A search's state per node (n,), shared by both loops (module docstring): the
    heuristic ``h``, the closed cost ``g``, the best offer ``cand``, the open key ``key``
    (``cand + h``, ``inf`` when not open), the offer's ``parent`` and whether its edge is
    ``verified``, ``closed`` and the ``closed_order``, how many closed nodes were
    ``scanned`` for a node, its best tested ``best_cost`` and ``best_parent``."""

    h: FloatArray
    g: FloatArray
    cand: FloatArray
    key: FloatArray
    parent: IntArray
    verified: NDArray[np.bool_]
    closed: NDArray[np.bool_]
    closed_order: IntArray
    scanned: IntArray
    best_cost: FloatArray
    best_parent: IntArray


class OpenHeap(NamedTuple):
    """The compiled loop's open set: a binary heap of (``keys``, ``nodes``) entries (stale
    ones skipped), and ``counters = [nodes closed, heap entries, resume node, resume
    position, resume blocker]`` kept between calls (the last three: where a scan for a
    cheaper parent paused to ask the oracle, -1 for none; :func:`lazy_astar_run`)."""

    keys: FloatArray
    nodes: IntArray
    counters: IntArray


class SpecialEdges(NamedTuple):
    """The oracle's answers for edges of the special nodes (1 free, 0 blocked, -1 not asked):
    ``slot[i]`` is node ``i``'s row (-1 for other nodes); ``from_special[slot[i], j]``
    answers ``i -> j`` from special ``i``, else ``to_special[slot[j], i]``."""

    slot: IntArray
    from_special: IntArray
    to_special: IntArray


def _start(points: FloatArray, source: int, target: int) -> SearchState:
    """A search's state before its first step, for both loops, with only ``source`` open
    (cost 0, verified, its own parent)."""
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
    return SearchState(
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


# --- the compiled loop ----------------------------------------------------------------------

SEARCH_DONE = 0
""":func:`lazy_astar_run` closed the target."""
SEARCH_UNREACHABLE = 1
""":func:`lazy_astar_run` ran out of open nodes."""
SEARCH_ASK = 2
""":func:`lazy_astar_run` needs the oracle's answer for one edge of a special node."""


@compiled
def _heap_less(hkey: np.ndarray, hnode: np.ndarray, x: int, y: int) -> bool:
    """Entry ``x`` before entry ``y``: smaller key, ties by smaller node (numpy's argmin)."""
    return hkey[x] < hkey[y] or (hkey[x] == hkey[y] and hnode[x] < hnode[y])


@compiled
def _heap_swap(hkey: np.ndarray, hnode: np.ndarray, x: int, y: int) -> None:
    hkey[x], hkey[y] = hkey[y], hkey[x]
    hnode[x], hnode[y] = hnode[y], hnode[x]


@compiled
def _heap_down(hkey: np.ndarray, hnode: np.ndarray, size: int, x: int) -> None:
    while True:
        least = x
        for child in (2 * x + 1, 2 * x + 2):
            if child < size and _heap_less(hkey, hnode, child, least):
                least = child
        if least == x:
            return
        _heap_swap(hkey, hnode, x, least)
        x = least


@compiled
def _heap_push(
    hkey: np.ndarray, hnode: np.ndarray, size: int, key: np.ndarray, value: float, node: int
) -> int:
    """Push ``(value, node)``; return the new size. A full heap is first rebuilt from
    ``key`` (one entry per node with a finite key: what the stale entries stood for)."""
    if size == hkey.shape[0]:
        size = 0
        for j in range(key.shape[0]):
            if key[j] < np.inf:
                hkey[size] = key[j]
                hnode[size] = j
                size += 1
        for x in range(size // 2 - 1, -1, -1):
            _heap_down(hkey, hnode, size, x)
    x = size
    hkey[x] = value
    hnode[x] = node
    while x > 0:
        up = (x - 1) // 2
        if not _heap_less(hkey, hnode, x, up):
            break
        _heap_swap(hkey, hnode, x, up)
        x = up
    return size + 1


@compiled
def _heap_pop(hkey: np.ndarray, hnode: np.ndarray, size: int) -> int:
    """Drop the top entry; return the new size."""
    size -= 1
    hkey[0] = hkey[size]
    hnode[0] = hnode[size]
    _heap_down(hkey, hnode, size, 0)
    return size


@inlined
def _asked(i: int, j: int, special: SpecialEdges) -> int:
    """The oracle's answer for edge ``i -> j`` of a special node: 1 free, 0 blocked, -1 not
    asked yet (:class:`SpecialEdges`)."""
    slot = special.slot
    if slot[i] >= 0:
        return int(special.from_special[slot[i], j])
    return int(special.to_special[slot[j], i])


@inlined
def _drop_stale(heap_keys: np.ndarray, heap_nodes: np.ndarray, key: np.ndarray, size: int) -> int:
    """Pop the top entries whose key is no longer their node's; return the new size."""
    while size > 0 and heap_keys[0] != key[heap_nodes[0]]:
        size = _heap_pop(heap_keys, heap_nodes, size)
    return size


@inlined
def _edge_answer(
    u: int, v: int, points: np.ndarray, special: SpecialEdges, arrays: SegmentArrays
) -> int:
    """Is edge ``u -> v`` free: 1 free, 0 blocked, -1 the oracle must answer (a special
    node's edge not asked yet); the grid test decides the others."""
    if special.slot[u] >= 0 or special.slot[v] >= 0:
        return _asked(u, v, special)
    k = grid_segment_blocker(points[u], points[v], arrays)
    return 1 if k < 0 else 0


@inlined
def _cheaper_closed(
    points: np.ndarray, state: SearchState, v: int, u: int, n_closed: int
) -> tuple[np.ndarray, np.ndarray]:
    """The closed nodes not yet scanned for ``v`` (``u`` aside) that would give it a cheaper
    parent than its best so far, and those costs, cheapest first (a stable sort, as
    numpy's)."""
    # The fields once, outside the loops (each read of a field costs a refcount pair).
    g, closed_order, best_cost = state.g, state.closed_order, state.best_cost
    px, py, pz = points[v, 0], points[v, 1], points[v, 2]
    first = state.scanned[v]
    pool = np.empty(n_closed - first, dtype=np.int64)
    costs = np.empty(n_closed - first)
    m = 0
    for e in range(first, n_closed):
        w = closed_order[e]
        if w == u:
            continue
        dx = points[w, 0] - px
        dy = points[w, 1] - py
        dz = points[w, 2] - pz
        cost = g[w] + np.sqrt((dx * dx + dy * dy) + dz * dz)
        if cost < best_cost[v]:
            pool[m] = w
            costs[m] = cost
            m += 1
    order = np.argsort(costs[:m], kind="mergesort")
    return pool[order], costs[order]


@inlined
def _first_free_parent(
    points: np.ndarray,
    v: int,
    pool: np.ndarray,
    special: SpecialEdges,
    arrays: SegmentArrays,
    begin: int,
    last: int,
) -> tuple[int, int, int, int]:
    """``(r, -1, ., .)``: the position ``r`` in ``pool`` of the first node from ``begin`` on
    whose edge to ``v`` is free (-1 if none); or ``(-1, w, r, last)`` when the oracle must
    answer edge ``v -> w`` (at position ``r``) first, ``last`` the blocker then. As
    ``kernels.grid_first_free``: the obstacle that blocked the last edge (``last`` on entry,
    -1 at the pool's start) is tried first."""
    slot, planes = special.slot, arrays.planes
    for r in range(begin, pool.shape[0]):
        w = pool[r]
        if slot[v] >= 0 or slot[w] >= 0:
            free = _asked(v, w, special)
            if free < 0:
                return -1, w, r, last
            if free == 1:
                return r, -1, -1, -1
            continue
        if last >= 0 and segment_enters(points[v], points[w], last, planes):
            continue
        last = grid_segment_blocker(points[v], points[w], arrays)
        if last < 0:
            return r, -1, -1, -1
    return -1, -1, -1, -1


@inlined
def _reparent(state: SearchState, v: int, pool: np.ndarray, costs: np.ndarray, hit: int) -> bool:
    """After ``v``'s offered edge failed and ``pool`` (cheapest first) was scanned up to its
    first free edge ``hit`` (-1: none): ``v`` takes its best tested parent, if it has one.
    Returns whether ``v`` is open again (its key to push)."""
    if hit >= 0:
        state.best_cost[v] = costs[hit]
        state.best_parent[v] = pool[hit]
    if state.best_parent[v] >= 0:
        state.cand[v] = state.best_cost[v]
        state.parent[v] = state.best_parent[v]
        state.verified[v] = True
        state.key[v] = state.cand[v] + state.h[v]
        return True
    state.cand[v] = np.inf
    state.parent[v] = -1
    state.key[v] = np.inf
    return False


@inlined
def _relax(
    xyz: np.ndarray,
    offer: np.ndarray,
    state: SearchState,
    v: int,
    heap_keys: np.ndarray,
    heap_nodes: np.ndarray,
    size: int,
) -> int:
    """:func:`relax_offers` for the node ``v`` just closed, pushing every improved key;
    returns the heap's size. The offers first, in one pass over the coordinates by axis
    (``xyz`` (3, n)) that the compiler vectorises (the same operations, so the same bits)."""
    h, cand, key, parent, verified, closed = (
        state.h,
        state.cand,
        state.key,
        state.parent,
        state.verified,
        state.closed,
    )
    px, py, pz = xyz[0, v], xyz[1, v], xyz[2, v]
    g_v = state.g[v]
    for j in range(offer.shape[0]):
        dx = xyz[0, j] - px
        dy = xyz[1, j] - py
        dz = xyz[2, j] - pz
        offer[j] = g_v + np.sqrt((dx * dx + dy * dy) + dz * dz)
    for j in range(offer.shape[0]):
        if offer[j] < cand[j] and not closed[j]:
            cand[j] = offer[j]
            parent[j] = v
            verified[j] = False
            key[j] = offer[j] + h[j]
            size = _heap_push(heap_keys, heap_nodes, size, key, key[j], j)
    return size


@inlined
def _pause(counters: np.ndarray, n_closed: int, size: int) -> None:
    """Keep the loop's counters for the next call."""
    counters[0] = n_closed
    counters[1] = size


@compiled
def lazy_astar_run(
    points: np.ndarray,
    xyz: np.ndarray,
    offer: np.ndarray,
    target: int,
    state: SearchState,
    heap: OpenHeap,
    special: SpecialEdges,
    arrays: SegmentArrays,
) -> tuple[int, int, int]:
    """The loop of :func:`lazy_astar` (its reference, step for step), compiled, with the
    edges decided by the grid test (``kernels.grid_segment_blocker`` over ``arrays``) except
    those of special nodes, which the oracle answers (:func:`lazy_astar_grid` drives this).

    ``points`` (n, 3) and ``xyz`` (its transpose) are the nodes, ``offer`` (n,) scratch; the
    open set is the binary heap ``heap``, stale entries skipped, whose least valid entry is
    ``argmin(key)`` (ties by node). Returns ``(SEARCH_DONE, -1, -1)``,
    ``(SEARCH_UNREACHABLE, -1, -1)``, or ``(SEARCH_ASK, i, j)`` when edge ``i -> j`` of a
    special node is not yet in ``special``: nothing of that pop has been changed, so the
    caller writes the oracle's answer there and calls again, and the pop starts over (a
    scan of cheaper parents from the entry that asked, ``heap.counters[2:5]``).
    """
    keys, nodes, counters = heap
    # The fields once, outside the loop (each read of a field costs a refcount pair).
    g, cand, key, parent, verified, closed, closed_order, scanned = (
        state.g, state.cand, state.key, state.parent, state.verified, state.closed,
        state.closed_order, state.scanned,
    )  # fmt: skip
    n_closed = counters[0]
    size = counters[1]
    while True:
        size = _drop_stale(keys, nodes, key, size)
        if size == 0:
            _pause(counters, n_closed, size)
            return SEARCH_UNREACHABLE, -1, -1
        v = nodes[0]
        if not verified[v]:
            u = parent[v]
            free = _edge_answer(u, v, points, special, arrays)
            if free < 0:
                _pause(counters, n_closed, size)
                return SEARCH_ASK, u, v
            if free == 0:
                # The closed nodes not yet scanned for v, cheaper than its best so far,
                # tested cheapest first until one is free.
                pool, costs = _cheaper_closed(points, state, v, u, n_closed)
                # A scan that paused to ask goes on where it stopped: nothing it read has
                # changed since (the same pool; the entries before gave the same answers).
                begin, last = (counters[3], counters[4]) if counters[2] == v else (0, -1)
                hit, ask, at, last = _first_free_parent(
                    points, v, pool, special, arrays, begin, last
                )
                if ask >= 0:
                    counters[2], counters[3], counters[4] = v, at, last
                    _pause(counters, n_closed, size)
                    return SEARCH_ASK, v, ask
                counters[2] = -1
                size = _heap_pop(keys, nodes, size)
                scanned[v] = n_closed
                if _reparent(state, v, pool, costs, hit):
                    size = _heap_push(keys, nodes, size, key, key[v], v)
                continue
            verified[v] = True
        size = _heap_pop(keys, nodes, size)
        closed[v] = True
        g[v] = cand[v]
        key[v] = np.inf
        closed_order[n_closed] = v
        n_closed += 1
        if v == target:
            _pause(counters, n_closed, size)
            return SEARCH_DONE, -1, -1
        size = _relax(xyz, offer, state, v, keys, nodes, size)
