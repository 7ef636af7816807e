"""Compiled segment and point tests against many inflated obstacles at once (numba).

The planner asks "does this segment enter the interior of any inflated obstacle?" tens of
thousands of times per route; in numpy each question costs a dozen array calls, compiled it
costs a few hundred floating-point operations. Every function takes the obstacles as one
stacked H-form, :class:`ObstaclePlanes`: rows ``A[start[k]:stop[k]]`` with right-hand sides
``rhs`` (already offset by the radius) belong to obstacle ``k``, whose axis-aligned bounding
box is ``lo[k], hi[k]`` (a cheap first rejection), and a list ``candidates`` of the obstacle
indices to test. The grid tests take all they need after the segment as one
:class:`SegmentArrays` (the planes, the candidates and their mask, the grid's
:class:`GridArrays`, a scratch), built once per candidate set.

:func:`edge_nodes` walks the edges of one obstacle's node polytope and writes the graph
nodes along them (``scene.Scene.nodes_of``; its reference is
``scene.Scene.edge_nodes_reference``).

The interior test is Cyrus-Beck clipping with strict inequalities: the segment meets the
open polytope iff the clipped parameter interval ``(t0, t1)`` is non-empty. A segment that
runs along a face, or touches an edge or a vertex, does not enter the interior. Arithmetic is
plain IEEE (no fastmath), so results are reproducible bit for bit.

**Through the grid.** :func:`segment_hit`, :func:`segment_hits_all`, :func:`first_free` and
:func:`points_inside` scan every candidate (a box rejection each): they are the readable
references. A leg's candidates in a city are thousands and a segment meets a few of them,
so the planner calls their ``grid_`` twins, which visit only the obstacles listed in the
cells of the scene's grid (``world.spatial_index.ObstacleGrid``: CSR cells over x-y,
obstacle ``k`` listed in every cell its padded box overlaps) that the segment passes
through, each once (a stamp per obstacle), and test those that are candidates
(``member[k]``, a mask built once per candidate set) with the scan's two tests.

:func:`segment_cells` is the traversal: a supercover of the segment's x-y projection, column
by column from ``a``'s end (each column's rows computed from the column's borders, so that
rounding does not accumulate along the segment as it can when stepping from crossing to
crossing, as Amanatides-Woo do; the cells are the same). It visits every cell within
:data:`GRID_MARGIN` cells of the closed segment: every cell the segment touches, both
neighbours of a border it runs along, all four cells at a corner it passes; a vertical
segment away from a border visits one cell; a segment beyond the grid's extent visits the
border cells it is clamped onto (where the grid clamps obstacles too). A segment that
enters an obstacle's interior has points inside that obstacle's box, padded twice (by the
scene and by the grid) against rounding, so it touches a cell that lists the obstacle.

So the twins answer what the scans answer over the same candidates in ascending order, bit
for bit: :func:`grid_segment_hit` the least index hit (the first hit of such a scan),
:func:`grid_segment_hits_all` the hits sorted with their intervals. Where only "blocked or
not" matters (:func:`grid_segment_blocked`, :func:`grid_first_free`), any hit will do: they
stop at the first one, and try the obstacle that blocked the previous segment from the same
point first. The decision ``t0 < t1`` is computed without branches (:func:`_meets`, the
same quotients as :func:`_clip`). A segment that would cross more cells than there are
candidates (or has non-finite coordinates) takes the scan.

The compiled search loop (``search.lazy_astar_grid``) decides its edges with
:func:`grid_segment_blocker` and :func:`segment_enters`. Everything here is compiled with
``waypoint_mpc.compilation`` (its disk cache follows the modules a function imports).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from waypoint_mpc.compilation import compiled


class ObstaclePlanes(NamedTuple):
    """The obstacles inflated by one radius, stacked: planes ``A`` (rows, 3) and right-hand
    sides ``rhs`` (rows,), obstacle ``k``'s rows ``start[k]:stop[k]`` and its box ``lo[k],
    hi[k]`` (n, 3) [m]."""

    A: np.ndarray
    rhs: np.ndarray
    start: np.ndarray
    stop: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


class GridArrays(NamedTuple):
    """``world.spatial_index.ObstacleGrid``'s arrays: ``params`` (origin, cell size, cell
    counts), the CSR cells ``starts, items`` and the ``stamps`` scratch (n + 1,)."""

    params: np.ndarray
    starts: np.ndarray
    items: np.ndarray
    stamps: np.ndarray


class SegmentArrays(NamedTuple):
    """What the grid tests take after the segment (``grid_segment_blocked(a, b, arrays)``):
    the ``planes``, the ``candidates`` (ascending) and their mask ``member`` (n,), the
    ``grid`` and a scratch ``found`` (n,)."""

    planes: ObstaclePlanes
    candidates: np.ndarray
    member: np.ndarray
    grid: GridArrays
    found: np.ndarray


GRID_MARGIN = 1e-6
"""[cells] :func:`segment_cells` visits every cell within this of the segment's projection
(in cell units): far above the rounding of the cell coordinates (about 1e-13 cells for a
few thousand cells), so no cell the segment touches is missed."""


@compiled
def _clip(
    a: np.ndarray,
    b: np.ndarray,
    A: np.ndarray,
    rhs: np.ndarray,
    start: int,
    stop: int,
) -> tuple[float, float]:
    """Parameter interval (t0, t1) of ``a -> b`` inside the open polytope; empty if t0 >= t1."""
    t0 = 0.0
    t1 = 1.0
    d0 = b[0] - a[0]
    d1 = b[1] - a[1]
    d2 = b[2] - a[2]
    for f in range(start, stop):
        num = rhs[f] - (A[f, 0] * a[0] + A[f, 1] * a[1] + A[f, 2] * a[2])
        den = A[f, 0] * d0 + A[f, 1] * d1 + A[f, 2] * d2
        if den == 0.0:
            if num <= 0.0:
                return 1.0, 0.0
        elif den > 0.0:
            r = num / den
            if r < t1:
                t1 = r
        else:
            r = num / den
            if r > t0:
                t0 = r
        if t0 >= t1:
            return t0, t1
    return t0, t1


@compiled
def _box_misses(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray, k: int) -> bool:
    for i in range(3):  # noqa: SIM110 - numba compiles loops, not generators
        if max(a[i], b[i]) <= lo[k, i] or min(a[i], b[i]) >= hi[k, i]:
            return True
    return False


@compiled
def segment_hit(
    a: np.ndarray, b: np.ndarray, planes: ObstaclePlanes, candidates: np.ndarray
) -> int:
    """First obstacle of ``candidates`` whose interior ``a -> b`` enters, or -1."""
    A, rhs, start, stop, lo, hi = planes  # once: a field read in a loop costs a refcount
    for j in range(candidates.shape[0]):
        k = candidates[j]
        if _box_misses(a, b, lo, hi, k):
            continue
        t0, t1 = _clip(a, b, A, rhs, start[k], stop[k])
        if t0 < t1:
            return k
    return -1


@compiled
def segment_hits_all(
    a: np.ndarray,
    b: np.ndarray,
    planes: ObstaclePlanes,
    candidates: np.ndarray,
    intervals: np.ndarray,
    hit: np.ndarray,
) -> int:
    """Every obstacle of ``candidates`` whose interior ``a -> b`` enters: writes the ids to
    ``hit`` and their (t0, t1) to ``intervals`` (rows), returns how many."""
    A, rhs, start, stop, lo, hi = planes
    n = 0
    for j in range(candidates.shape[0]):
        k = candidates[j]
        if _box_misses(a, b, lo, hi, k):
            continue
        t0, t1 = _clip(a, b, A, rhs, start[k], stop[k])
        if t0 < t1:
            hit[n] = k
            intervals[n, 0] = t0
            intervals[n, 1] = t1
            n += 1
    return n


@compiled
def first_free(
    origin: np.ndarray, targets: np.ndarray, planes: ObstaclePlanes, candidates: np.ndarray
) -> int:
    """Index of the first row of ``targets`` (n, 3) that ``origin`` sees, or -1."""
    for i in range(targets.shape[0]):
        if segment_hit(origin, targets[i], planes, candidates) < 0:
            return i
    return -1


@compiled
def points_inside(points: np.ndarray, planes: ObstaclePlanes, candidates: np.ndarray) -> np.ndarray:
    """For each point (n, 3): does it lie in the interior of a candidate obstacle?"""
    A, rhs, start, stop, lo, hi = planes
    out = np.zeros(points.shape[0], dtype=np.bool_)
    for i in range(points.shape[0]):
        p = points[i]
        for j in range(candidates.shape[0]):
            k = candidates[j]
            outside_box = False
            for ax in range(3):
                if p[ax] <= lo[k, ax] or p[ax] >= hi[k, ax]:
                    outside_box = True
                    break
            if outside_box:
                continue
            inside = True
            for f in range(start[k], stop[k]):
                if A[f, 0] * p[0] + A[f, 1] * p[1] + A[f, 2] * p[2] >= rhs[f]:
                    inside = False
                    break
            if inside:
                out[i] = True
                break
    return out


@compiled
def _emit_interval(
    p: np.ndarray,
    q: np.ndarray,
    t0: float,
    t1: float,
    length: float,
    spacing: float,
    max_samples: int,
    edge: int,
    points: np.ndarray,
    edges: np.ndarray,
    count: int,
) -> int:
    """Write the nodes of the free interval ``(t0, t1)`` of edge ``p -> q`` (its ends
    inside the edge, then evenly spaced samples) from row ``count``; return the new count."""
    n_samples = min(max_samples, int((t1 - t0) * length / spacing))
    for m in range(-2, n_samples):
        if m == -2:
            if not t0 > 0.0:
                continue
            t = t0
        elif m == -1:
            if not t1 < 1.0:
                continue
            t = t1
        else:
            t = t0 + (t1 - t0) * (m + 1) / (n_samples + 1)
        for i in range(3):
            points[count, i] = p[i] + t * (q[i] - p[i])
        edges[count] = edge
        count += 1
    return count


@compiled
def edge_nodes(
    vertices: np.ndarray,
    edge_ends: np.ndarray,
    lengths: np.ndarray,
    planes: ObstaclePlanes,
    candidates: np.ndarray,
    pad: float,
    spacing: float,
    max_samples: int,
    points: np.ndarray,
    edges: np.ndarray,
) -> int:
    """The nodes along the edges of one node polytope (``scene.Scene.nodes_of``): for each
    edge ``vertices[edge_ends[e]]`` of length ``lengths[e]`` [m], the parts outside the
    interiors of the ``candidates`` (each shrunk by ``pad`` [m] where it meets one), their
    ends inside the edge and ``min(max_samples, free length / spacing)`` samples between.
    Writes the points (rows of ``points``) and their edges (``edges``), returns how many;
    ``points`` needs ``len(edge_ends) * (len(candidates) + 1) * (max_samples + 2)`` rows."""
    n_candidates = candidates.shape[0]
    intervals = np.empty((n_candidates, 2))
    hit = np.empty(n_candidates, dtype=np.int64)
    spans = np.empty((n_candidates, 2))
    count = 0
    for e in range(edge_ends.shape[0]):
        p = vertices[edge_ends[e, 0]]
        q = vertices[edge_ends[e, 1]]
        length = lengths[e]
        if length <= 0.0:
            continue
        n = segment_hits_all(p, q, planes, candidates, intervals, hit)
        shrink = pad / length
        # The blocked spans clipped to [0, 1], sorted by start then end (insertion sort:
        # an edge meets a handful of obstacles).
        for s in range(n):
            a = intervals[s, 0] if intervals[s, 0] > 0.0 else 0.0
            b = intervals[s, 1] if intervals[s, 1] < 1.0 else 1.0
            j = s
            while j > 0 and (spans[j - 1, 0] > a or (spans[j - 1, 0] == a and spans[j - 1, 1] > b)):
                spans[j, 0] = spans[j - 1, 0]
                spans[j, 1] = spans[j - 1, 1]
                j -= 1
            spans[j, 0] = a
            spans[j, 1] = b
        # The free intervals between them, each shrunk where it touches a blocked one.
        cursor = 0.0
        touching = False
        for s in range(n):
            a = spans[s, 0]
            b = spans[s, 1]
            if a > cursor:
                low = cursor + shrink if touching else cursor
                high = a - shrink
                if high > low:
                    count = _emit_interval(
                        p, q, low, high, length, spacing, max_samples, e, points, edges, count
                    )
            if b > cursor:
                cursor = b
                touching = True
        if cursor < 1.0:
            low = cursor + shrink if touching else cursor
            if low < 1.0:
                count = _emit_interval(
                    p, q, low, 1.0, length, spacing, max_samples, e, points, edges, count
                )
    return count


# --- through the grid ---------------------------------------------------------------------


@compiled
def _grid_index(position: float, count: int) -> int:
    """The cell holding ``position`` (in cells from the origin), clamped to ``[0, count)``
    as the grid clamps the obstacles' spans (a NaN position to 0)."""
    if not position >= 0.0:
        return 0
    if position >= count - 1:
        return count - 1
    return int(position)


@compiled
def _traversal_pays(a: np.ndarray, b: np.ndarray, params: np.ndarray, n_candidates: int) -> bool:
    """Does ``a -> b`` cross fewer cells (about ``|du| + |dv| + 2``) than there are
    candidates to scan? False for non-finite coordinates."""
    du = abs(b[0] - a[0]) / params[2]
    dv = abs(b[1] - a[1]) / params[3]
    return du + dv + 2.0 <= n_candidates


@compiled
def _traverse(
    a: np.ndarray,
    b: np.ndarray,
    planes: ObstaclePlanes,
    member: np.ndarray,
    grid: GridArrays,
    out: np.ndarray,
    first_hit: bool,
) -> int:
    """The traversal of :func:`segment_cells`, from ``a``'s end towards ``b``'s. With
    ``first_hit`` it clips each obstacle as it is found and returns the first whose
    interior the segment enters (-1 if none); otherwise it writes them all to ``out`` and
    returns how many (the planes' rows are not read)."""
    params, starts, items, stamps = grid
    A, rhs, start, stop, lo, hi = planes
    x0, y0, cx, cy = params[0], params[1], params[2], params[3]
    nx, ny = int(params[4]), int(params[5])
    m = GRID_MARGIN
    ua = (a[0] - x0) / cx
    va = (a[1] - y0) / cy
    ub = (b[0] - x0) / cx
    vb = (b[1] - y0) / cy
    du = ub - ua
    dv = vb - va
    umin, umax = min(ua, ub), max(ua, ub)
    vmin, vmax = min(va, vb), max(va, vb)
    i_lo = _grid_index(umin - m, nx)
    i_hi = _grid_index(umax + m, nx)
    counter = stamps.shape[0] - 1
    stamps[counter] += 1
    mark = stamps[counter]
    count = 0
    for step in range(i_hi - i_lo + 1):
        i = i_lo + step if du >= 0.0 else i_hi - step
        # Column i's slab [i - m, i + 1 + m], unbounded beyond the grid's first and last
        # columns (what lies there is clamped onto them); the segment's rows over it.
        s0 = umin if i == i_lo else max(umin, i - m)
        s1 = umax if i == i_hi else min(umax, i + 1.0 + m)
        if du == 0.0 or (s0 <= umin and s1 >= umax):  # the whole segment (vertical ones)
            w0, w1 = vmin, vmax
        else:
            t0 = min(max((s0 - ua) / du, 0.0), 1.0)
            t1 = min(max((s1 - ua) / du, 0.0), 1.0)
            p = va + t0 * dv
            q = va + t1 * dv
            w0, w1 = min(p, q), max(p, q)
        j_lo = _grid_index(w0 - m, ny)
        j_hi = _grid_index(w1 + m, ny)
        for row in range(j_hi - j_lo + 1):
            j = j_lo + row if dv >= 0.0 else j_hi - row
            c = i * ny + j
            for e in range(starts[c], starts[c + 1]):
                k = items[e]
                if stamps[k] == mark:
                    continue
                stamps[k] = mark
                if not member[k] or _box_misses(a, b, lo, hi, k):
                    continue
                if first_hit:
                    if _meets(a[0], a[1], a[2], b[0], b[1], b[2], A, rhs, start[k], stop[k]):
                        return k
                else:
                    out[count] = k
                    count += 1
    return -1 if first_hit else count


@compiled
def segment_cells(
    a: np.ndarray,
    b: np.ndarray,
    planes: ObstaclePlanes,
    member: np.ndarray,
    grid: GridArrays,
    out: np.ndarray,
) -> int:
    """Write into ``out`` every obstacle ``k`` with ``member[k]`` that is listed in a cell
    within :data:`GRID_MARGIN` of the x-y projection of ``a -> b`` and whose box ``lo[k],
    hi[k]`` (of ``planes``) the segment's box meets (the scans' rejection), each once, cell
    by cell from ``a`` towards ``b``; return how many (the module docstring says why nothing
    is missed).

    ``grid``: the grid, whose ``stamps`` (n + 1,) are its scratch, the last entry the
    counter (shared with its queries: each call takes a fresh mark, nothing is cleared);
    ``out``: (n,) scratch.
    """
    return _traverse(a, b, planes, member, grid, out, False)


@compiled
def grid_segment_hit(a: np.ndarray, b: np.ndarray, arrays: SegmentArrays) -> int:
    """:func:`segment_hit` over ascending ``candidates`` (``member`` their mask), through
    the grid: the least candidate whose interior ``a -> b`` enters, or -1."""
    planes, candidates, member, grid, found = arrays
    if not _traversal_pays(a, b, grid.params, candidates.shape[0]):
        return segment_hit(a, b, planes, candidates)
    count = segment_cells(a, b, planes, member, grid, found)
    A, rhs, start, stop = planes.A, planes.rhs, planes.start, planes.stop
    best = -1
    for e in range(count):
        k = found[e]
        if best >= 0 and k > best:
            continue
        if _meets(a[0], a[1], a[2], b[0], b[1], b[2], A, rhs, start[k], stop[k]):
            best = k
    return best


@compiled
def _meets(
    ax: float,
    ay: float,
    az: float,
    bx: float,
    by: float,
    bz: float,
    A: np.ndarray,
    rhs: np.ndarray,
    start: int,
    stop: int,
) -> bool:
    """``t0 < t1`` of :func:`_clip` (does the segment enter the open polytope?), without
    its branches: the same quotients, their maximum and minimum taken by selection, so the
    same answer (:func:`_clip` stops once the interval is empty; it stays empty)."""
    d0 = bx - ax
    d1 = by - ay
    d2 = bz - az
    t0 = 0.0
    t1 = 1.0
    parallel_out = False
    for f in range(start, stop):
        num = rhs[f] - (A[f, 0] * ax + A[f, 1] * ay + A[f, 2] * az)
        den = A[f, 0] * d0 + A[f, 1] * d1 + A[f, 2] * d2
        r = num / (den if den != 0.0 else 1.0)
        t1 = r if den > 0.0 and r < t1 else t1
        t0 = r if den < 0.0 and r > t0 else t0
        parallel_out = parallel_out or (den == 0.0 and num <= 0.0)
    return t0 < t1 and not parallel_out


@compiled
def segment_enters(a: np.ndarray, b: np.ndarray, k: int, planes: ObstaclePlanes) -> bool:
    """Does the segment enter obstacle ``k``'s interior (the scans' two tests)?"""
    if _box_misses(a, b, planes.lo, planes.hi, k):
        return False
    return _meets(
        a[0], a[1], a[2], b[0], b[1], b[2], planes.A, planes.rhs, planes.start[k],
        planes.stop[k],
    )  # fmt: skip


@compiled
def grid_segment_blocker(a: np.ndarray, b: np.ndarray, arrays: SegmentArrays) -> int:
    """A candidate whose interior ``a -> b`` enters, or -1: the first the grid finds from
    ``a`` (or the scan, where the grid does not pay). Any hit answers "blocked"."""
    if not _traversal_pays(a, b, arrays.grid.params, arrays.candidates.shape[0]):
        return segment_hit(a, b, arrays.planes, arrays.candidates)
    return _traverse(a, b, arrays.planes, arrays.member, arrays.grid, arrays.found, True)


@compiled
def grid_segment_blocked(a: np.ndarray, b: np.ndarray, arrays: SegmentArrays) -> bool:
    """``grid_segment_hit(...) >= 0``: does ``a -> b`` enter a candidate's interior? It
    stops at the first hit found walking from ``a`` (any hit will do)."""
    return grid_segment_blocker(a, b, arrays) >= 0


@compiled
def grid_first_free(
    origin: np.ndarray, points: np.ndarray, rows: np.ndarray, arrays: SegmentArrays
) -> int:
    """:func:`first_free` with targets ``points[rows]``, through the grid: the position in
    ``rows`` of the first target ``origin`` sees, or -1. The obstacle that blocked the last
    target is tried first (segments from one origin are often blocked by the same one; any
    hit answers "blocked", so the answer is the scan's)."""
    planes = arrays.planes
    last = -1
    for r in range(rows.shape[0]):
        b = points[rows[r]]
        if last >= 0 and segment_enters(origin, b, last, planes):
            continue
        last = grid_segment_blocker(origin, b, arrays)
        if last < 0:
            return r
    return -1


@compiled
def grid_segment_hits_all(
    a: np.ndarray, b: np.ndarray, arrays: SegmentArrays, intervals: np.ndarray, hit: np.ndarray
) -> int:
    """:func:`segment_hits_all` over ascending ``candidates``, through the grid: the same
    hits, intervals and order."""
    planes, candidates, member, grid, found = arrays
    if not _traversal_pays(a, b, grid.params, candidates.shape[0]):
        return segment_hits_all(a, b, planes, candidates, intervals, hit)
    count = segment_cells(a, b, planes, member, grid, found)
    A, rhs, start, stop = planes.A, planes.rhs, planes.start, planes.stop
    near = np.sort(found[:count])
    n = 0
    for e in range(count):
        k = near[e]
        t0, t1 = _clip(a, b, A, rhs, start[k], stop[k])
        if t0 < t1:
            hit[n] = k
            intervals[n, 0] = t0
            intervals[n, 1] = t1
            n += 1
    return n


@compiled
def grid_points_inside(points: np.ndarray, arrays: SegmentArrays) -> np.ndarray:
    """:func:`points_inside` through the grid: a point visits its own cell (or the few
    within :data:`GRID_MARGIN` of it)."""
    planes, candidates, member, grid, found = arrays
    A, rhs, start, stop = planes.A, planes.rhs, planes.start, planes.stop
    params = grid.params
    out = np.zeros(points.shape[0], dtype=np.bool_)
    for i in range(points.shape[0]):
        p = points[i]
        if not _traversal_pays(p, p, params, candidates.shape[0]):
            out[i] = points_inside(points[i : i + 1], planes, candidates)[0]
            continue
        count = segment_cells(p, p, planes, member, grid, found)
        for e in range(count):
            k = found[e]
            inside = True
            for f in range(start[k], stop[k]):
                if A[f, 0] * p[0] + A[f, 1] * p[1] + A[f, 2] * p[2] >= rhs[f]:
                    inside = False
                    break
            if inside:
                out[i] = True
                break
    return out
