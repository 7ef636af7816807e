"""Compiled segment and point tests against many inflated obstacles at once (numba).

The planner asks "does this segment enter the interior of any inflated obstacle?" tens of
thousands of times per route; in numpy each question costs a dozen array calls, compiled it
costs a few hundred floating-point operations. Every function takes the obstacles as one
stacked H-form: rows ``A[start[k]:stop[k]]`` with right-hand sides ``rhs`` (already offset
by the radius) belong to obstacle ``k``, whose axis-aligned bounding box is ``lo[k], hi[k]``
(a cheap first rejection), and a list ``candidates`` of the obstacle indices to test.

:func:`edge_nodes` walks the edges of one obstacle's node polytope and writes the graph
nodes along them (``scene.Scene.nodes_of``; its reference is
``scene.Scene.edge_nodes_reference``).

The interior test is Cyrus-Beck clipping with strict inequalities: the segment meets the
open polytope iff the clipped parameter interval ``(t0, t1)`` is non-empty. A segment that
runs along a face, or touches an edge or a vertex, does not enter the interior. Arithmetic is
plain IEEE (no fastmath), so results are reproducible bit for bit.

``cache=True`` stores the machine code beside this file (``__pycache__``); it is invalidated
when this file changes, and nothing here calls code compiled elsewhere.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
import numpy as np

_F = TypeVar("_F", bound=Callable[..., Any])


def _compiled(function: _F) -> _F:
    return cast(_F, numba.njit(cache=True, nogil=True)(function))


@_compiled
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


@_compiled
def _box_misses(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray, k: int) -> bool:
    for i in range(3):  # noqa: SIM110 - numba compiles loops, not generators
        if max(a[i], b[i]) <= lo[k, i] or min(a[i], b[i]) >= hi[k, i]:
            return True
    return False


@_compiled
def segment_hit(
    a: np.ndarray,
    b: np.ndarray,
    A: np.ndarray,
    rhs: np.ndarray,
    start: np.ndarray,
    stop: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    candidates: np.ndarray,
) -> int:
    """First obstacle of ``candidates`` whose interior ``a -> b`` enters, or -1."""
    for j in range(candidates.shape[0]):
        k = candidates[j]
        if _box_misses(a, b, lo, hi, k):
            continue
        t0, t1 = _clip(a, b, A, rhs, start[k], stop[k])
        if t0 < t1:
            return k
    return -1


@_compiled
def segment_hits_all(
    a: np.ndarray,
    b: np.ndarray,
    A: np.ndarray,
    rhs: np.ndarray,
    start: np.ndarray,
    stop: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    candidates: np.ndarray,
    intervals: np.ndarray,
    hit: np.ndarray,
) -> int:
    """Every obstacle of ``candidates`` whose interior ``a -> b`` enters: writes the ids to
    ``hit`` and their (t0, t1) to ``intervals`` (rows), returns how many."""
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


@_compiled
def first_free(
    origin: np.ndarray,
    targets: np.ndarray,
    A: np.ndarray,
    rhs: np.ndarray,
    start: np.ndarray,
    stop: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    candidates: np.ndarray,
) -> int:
    """Index of the first row of ``targets`` (n, 3) that ``origin`` sees, or -1."""
    for i in range(targets.shape[0]):
        if segment_hit(origin, targets[i], A, rhs, start, stop, lo, hi, candidates) < 0:
            return i
    return -1


@_compiled
def points_inside(
    points: np.ndarray,
    A: np.ndarray,
    rhs: np.ndarray,
    start: np.ndarray,
    stop: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    candidates: np.ndarray,
) -> np.ndarray:
    """For each point (n, 3): does it lie in the interior of a candidate obstacle?"""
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


@_compiled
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


@_compiled
def edge_nodes(
    vertices: np.ndarray,
    edge_ends: np.ndarray,
    lengths: np.ndarray,
    A: np.ndarray,
    rhs: np.ndarray,
    start: np.ndarray,
    stop: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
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
        n = segment_hits_all(p, q, A, rhs, start, stop, lo, hi, candidates, intervals, hit)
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
